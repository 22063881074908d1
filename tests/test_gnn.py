"""Appendix A's GNN (planner.learning): the training graphs are deterministic per seed,
resumable shard by shard, labelled canonically (any permutation of a colouring gives
the same G1 labels) with the stated feature normalisation; G2 labels follow Eq. 3.1's
cases; a tiny G1 training run lowers its loss where the optional `gnn` extra is
installed, and G2's (skipped, saying so, where it is not)."""
from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from planner.construction.colouring import three_colouring
from planner.construction.graph import BOTTOM, BOUNDARY, TOP, proxy_graph
from planner.construction.triangulation import constrained_delaunay, extend_with_tops
from planner.learning import extra
from planner.learning.dataset import (DatasetSpec, canonical_classes, generate_dataset, instance_seed,
                                      load_dataset, make_instance, read_shard, shard_name)
from planner.maps.generators import voronoi_map
from planner.outfile import OutputError

ROOT = Path(__file__).resolve().parents[1]
SPEC = DatasetSpec(count=5, seed=7, shard_size=2)


def _same(a, b) -> None:
    for name in ("x", "edge_index", "edge_attr", "y_colour", "y_altitude", "vertex", "kind", "z"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.seed == b.seed


def test_an_instance_is_the_same_whoever_draws_it_and_instances_differ():
    a, b = make_instance(SPEC, 3), make_instance(SPEC, 3)
    _same(a, b)
    assert make_instance(SPEC, 4).seed != a.seed
    assert instance_seed(7, 3) == instance_seed(7, 3) != instance_seed(8, 3)


def test_voronoi_maps_have_appendix_a_polyhedra():
    for i in range(12):
        proxy = voronoi_map(instance_seed(0, i))
        assert 1 <= len(proxy.polyhedra) <= 15
        for p in proxy.polyhedra:
            assert 3 <= p.n <= 5
            assert 10.0 <= float(np.asarray(p.top)[:, 2].max()) <= 25.0


def test_features_have_the_stated_normalisation():
    s = make_instance(SPEC, 0)
    xyz, deg = s.x[:, :3], s.x[:, 3]
    assert xyz[:, :2].min() >= 0 and xyz[:, :2].max() <= 1 + 1e-6          # x, y / side of the area
    assert np.isclose(xyz[:, :2].max(), 1.0) and np.isclose(xyz[:, :2].min(), 0.0)
    assert abs(deg.mean()) < 1e-5 and abs(deg.std() - 1) < 1e-4            # standardised degree
    src, dst = s.edge_index
    # both directions of every edge, distances in the coordinates' own scale
    assert set(zip(src.tolist(), dst.tolist())) == set(zip(dst.tolist(), src.tolist()))
    np.testing.assert_allclose(s.edge_attr[:, 0], np.linalg.norm(xyz[src] - xyz[dst], axis=1), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(s.edge_attr[:, 1], np.linalg.norm(xyz[src, :2] - xyz[dst, :2], axis=1),
                               rtol=1e-5, atol=1e-6)
    counted = np.bincount(src, minlength=s.n)
    np.testing.assert_allclose(deg, (counted - counted.mean()) / counted.std(), atol=1e-5)
    # top vertices sit at their height over the same scale, the ground at 0
    assert np.all(xyz[s.kind == TOP, 2] > 0) and np.all(xyz[s.kind != TOP, 2] == 0)


def test_labels_are_a_proper_colouring_with_class_0_the_smallest():
    s = make_instance(SPEC, 1)
    src, dst = s.edge_index
    assert np.all(s.y_colour[src] != s.y_colour[dst])
    sizes = [len(np.unique(s.vertex[s.y_colour == c])) for c in range(3)]
    assert sizes == sorted(sizes)


def test_permuting_a_colouring_gives_the_same_labels():
    proxy = voronoi_map(instance_seed(0, 2))
    col = three_colouring(extend_with_tops(constrained_delaunay(proxy_graph(proxy), proxy), proxy))
    want = canonical_classes(col.colour, col.vertex)
    for perm in itertools.permutations(range(3)):
        np.testing.assert_array_equal(canonical_classes(np.array(perm)[col.colour], col.vertex), want)


def test_ties_between_class_sizes_are_broken_by_first_appearance():
    vertex = np.arange(6)
    for colour in ([0, 1, 2, 0, 1, 2], [2, 0, 1, 2, 0, 1], [1, 2, 0, 1, 2, 0]):
        np.testing.assert_array_equal(canonical_classes(np.array(colour), vertex), [0, 1, 2, 0, 1, 2])


def test_g2_cases_follow_eq_3_1():
    s = make_instance(SPEC, 2)
    waypoint = s.y_colour == 0
    assert np.all((s.y_altitude > 0) == waypoint)
    assert np.all(s.y_altitude[waypoint & (s.kind == BOUNDARY)] == 1)
    assert np.all(np.isin(s.y_altitude[waypoint & np.isin(s.kind, (BOTTOM, TOP))], (2, 3)))
    assert np.all(s.z[waypoint] >= SPEC.z_min) and np.all(s.z[~waypoint] == 0)
    # top faces on: the vantage set's highest vertex of each polyhedron it touches takes the top face
    star = np.unique(s.vertex[s.y_altitude == 3])
    assert len(star) >= 1
    no_tops = make_instance(DatasetSpec(count=5, seed=7, shard_size=2, top_faces=False), 2)
    assert not np.any(no_tops.y_altitude == 3)


def test_the_dataset_is_deterministic_and_resumable(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    run = generate_dataset(a, SPEC)
    assert run.written == (0, 1, 2) and run.graphs == 5
    assert sorted(p.name for p in a.iterdir()) == ["dataset.json", shard_name(0), shard_name(1), shard_name(2)]
    # a run killed after its first shard, then run again: only the missing shards are made
    generate_dataset(b, SPEC)
    (b / shard_name(1)).unlink()
    (b / shard_name(2)).write_bytes(b"not a shard: a partial file left by hand")
    calls = []
    again = generate_dataset(b, SPEC, progress=lambda done, total: calls.append(done))
    assert again.written == (1, 2) and again.skipped == (0,) and again.graphs == 3
    assert calls[0] == 2 and calls[-1] == 5
    for (x, _), (y, _) in zip(map(read_shard, sorted(a.glob("shard-*"))), map(read_shard, sorted(b.glob("shard-*")))):
        for s, t in zip(x, y):
            _same(s, t)
    assert generate_dataset(b, SPEC).written == ()
    samples, spec = load_dataset(b)
    assert spec == SPEC and len(samples) == 5
    _same(samples[3], make_instance(SPEC, 3))


def test_a_folder_of_another_spec_is_refused(tmp_path):
    generate_dataset(tmp_path, DatasetSpec(count=2, seed=1, shard_size=2))
    with pytest.raises(OutputError, match="another spec.*seed"):
        generate_dataset(tmp_path, DatasetSpec(count=2, seed=2, shard_size=2))


def test_dataset_command_in_parallel_matches_the_serial_one(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "flighttest.cli", "gnn", "dataset", "--count", "4", "--shard-size", "2",
           "--seed", "3"]
    one = subprocess.run(cmd + ["--out", str(tmp_path / "one")], capture_output=True, text=True, env=env, timeout=300)
    two = subprocess.run(cmd + ["--out", str(tmp_path / "two"), "--jobs", "2"], capture_output=True, text=True,
                         env=env, timeout=300)
    assert one.returncode == 0 and two.returncode == 0, (one.stderr, two.stderr)
    assert "4 graphs in 2 shards" in two.stdout and "gnn dataset: 4/4" in two.stderr
    for k in range(2):
        (x, mx), (y, my) = read_shard(tmp_path / "one" / shard_name(k)), read_shard(tmp_path / "two" / shard_name(k))
        assert mx == my
        for s, t in zip(x, y):
            _same(s, t)
    assert json.loads((tmp_path / "two" / "dataset.json").read_text())["spec"]["count"] == 4


def test_the_numpy_forward_pass_is_eq_a3(tmp_path):
    from planner.learning.inference import SageWeights, forward, load_weights, neighbour_mean, save_weights

    rng = np.random.default_rng(0)
    x = rng.normal(size=(4, 3)).astype(np.float32)
    ei = np.array([[0, 1, 1, 2, 0, 3], [1, 0, 2, 1, 3, 0]])   # edges 0-1, 1-2, 0-3 both ways
    np.testing.assert_allclose(neighbour_mean(x, ei)[0], (x[1] + x[3]) / 2, rtol=1e-6)
    w = SageWeights(((rng.normal(size=(2, 3)), rng.normal(size=(2, 3)), rng.normal(size=2)),),
                    rng.normal(size=(3, 2)), rng.normal(size=3))
    w_root, w_neigh, bias = w.layers[0]
    h = np.maximum(x[1] @ w_root.T + ((x[0] + x[2]) / 2) @ w_neigh.T + bias, 0)   # Eq. A.3 at node 1, ReLU
    save_weights(tmp_path / "w.npz", w)
    np.testing.assert_allclose(forward(load_weights(tmp_path / "w.npz"), x, ei)[1], h @ w.out_w.T + w.out_b,
                               rtol=1e-5)


def test_evaluate_runs_exported_weights_without_torch(tmp_path, capsys):
    from flighttest.cli import main
    from planner.learning.inference import SageWeights, save_weights

    rng = np.random.default_rng(1)
    generate_dataset(tmp_path / "d", SPEC)
    w = SageWeights(((rng.normal(size=(8, 4)), rng.normal(size=(8, 4)), rng.normal(size=8)),),
                    rng.normal(size=(3, 8)), rng.normal(size=3))
    (tmp_path / "m").mkdir()
    save_weights(tmp_path / "m" / "g1.npz", w)
    (tmp_path / "m" / "summary.json").write_text(json.dumps({"model": "g1", "dataset": SPEC.as_dict(),
                                                             "held_out_first_instance": 4}))
    assert main(["gnn", "evaluate", str(tmp_path / "d"), "--model", str(tmp_path / "m")]) == 0
    out = capsys.readouterr().out
    assert "G1" in out and "on 1 graphs, held out in training" in out and "up to a colour permutation" in out
    assert main(["gnn", "evaluate", str(tmp_path / "d"), "--model", str(tmp_path / "nothing")]) == 2


def test_train_without_the_extra_names_the_install(tmp_path, monkeypatch):
    from flighttest.cli import main

    monkeypatch.setattr(extra, "missing", lambda: ["torch"])
    generate_dataset(tmp_path / "d", DatasetSpec(count=2, shard_size=2))
    assert main(["gnn", "train", str(tmp_path / "d"), "--steps", "1", "--out", str(tmp_path / "m")]) == 2


@pytest.mark.skipif(not extra.available(), reason="the optional gnn extra (torch, torch-geometric) is not "
                    "installed: pip install -e '.[gnn]' to test G1 training")
def test_tiny_g1_and_g2_training_runs_lower_the_loss(tmp_path, capsys):
    import csv

    from planner.learning.train import TrainConfig, load_g1, train_g1

    generate_dataset(tmp_path / "d", DatasetSpec(count=60, seed=11, shard_size=30))
    summary = train_g1(tmp_path / "d", tmp_path / "m", TrainConfig(lam=0.5, steps=60, batch=8, eval_every=20))
    rows = list(csv.DictReader((tmp_path / "m" / "log.csv").open()))
    assert len(rows) == 60 and summary["held_out_graphs"] == 6
    first = np.mean([float(r["loss"]) for r in rows[:10]])
    last = np.mean([float(r["loss"]) for r in rows[-10:]])
    assert last < first, (first, last)
    assert 0 <= summary["held_out_accuracy"] <= 1
    model = load_g1(tmp_path / "m" / "g1.pt")
    assert model.config["hidden"] == 128 and model.config["n_classes"] == 3
    # G2: the same stack on the four altitude cases, the waypoint flag a fifth input
    g2 = train_g1(tmp_path / "d", tmp_path / "m2", TrainConfig(model="g2", steps=40, batch=8, eval_every=20))
    rows = list(csv.DictReader((tmp_path / "m2" / "log.csv").open()))
    assert np.mean([float(r["loss"]) for r in rows[-10:]]) < np.mean([float(r["loss"]) for r in rows[:10]])
    assert np.asarray(g2["held_out_confusion"]).shape == (4, 4) and 0 <= g2["held_out_waypoint_accuracy"] <= 1
    assert load_g1(tmp_path / "m2" / "g2.pt").config == {**model.config, "in_channels": 5, "n_classes": 4}
    # the numpy forward pass of the exported weights is the torch model's
    import torch

    from planner.learning.inference import forward, load_weights
    from planner.learning.train import collate

    samples, _ = load_dataset(tmp_path / "d")
    b = collate(samples[:5])
    with torch.no_grad():
        want = model(b.x, b.edge_index).numpy()
    got = forward(load_weights(tmp_path / "m" / "g1.npz"), b.x.numpy(), b.edge_index.numpy())
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)
    # `gnn evaluate` (numpy only) finds the held-out accuracy training reported
    from flighttest.cli import main

    capsys.readouterr()
    assert main(["gnn", "evaluate", str(tmp_path / "d"), "--model", str(tmp_path / "m"), "--model",
                 str(tmp_path / "m2"), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["graphs"] for r in rows] == [6, 6]
    assert np.isclose(rows[0]["accuracy"], summary["held_out_accuracy"], atol=1e-6)
    assert np.isclose(rows[0]["accuracy_up_to_permutation"], summary["held_out_perm_accuracy"], atol=1e-6)
    assert np.isclose(rows[1]["waypoint_accuracy"], g2["held_out_waypoint_accuracy"], atol=1e-6)


@pytest.mark.skipif(not extra.available(), reason="the optional gnn extra is not installed")
def test_the_cosine_penalty_is_eq_a5():
    import torch

    from planner.learning.g1 import g1_loss, neighbour_cosine

    prob = torch.tensor([[1.0, 0, 0], [0, 1.0, 0], [1.0, 0, 0]])
    ei = torch.tensor([[0, 1, 0, 2], [1, 0, 2, 0]])   # 0-1 and 0-2, both directions
    np.testing.assert_allclose(neighbour_cosine(prob, ei).numpy(), [0.5, 0.0, 1.0])
    logits = torch.zeros(3, 3)
    total, ce, cs = g1_loss(logits, torch.tensor([0, 1, 2]), ei, 0.5)
    assert np.isclose(float(cs), 1.0) and np.isclose(float(total), float(ce) + 0.5)
