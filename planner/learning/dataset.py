"""The G1 / G2 training graphs of the seed's Appendix A ("Dataset Generation"), and
their shards on disk.

One instance is a Voronoi pyramidal-frustum map (planner.maps.generators.voronoi_map:
3-15 polyhedra of 3-5 sides, random width, height and placement, unused Voronoi
regions setting the density) run through the planner's own VWSGA stages: bottom-polygon
and boundary graph with cut and merge (hole removal), constrained Delaunay
triangulation, extension with the top vertices, three-colouring (Algorithm 2). Nothing
of those stages is done again here.

Nodes are the colouring's vertex *copies*: a vertex on a cut-and-merge bridge is split
into one copy per wedge of triangles, as the seed's duplicated vertices are (Sec.
3.1.2), and copies of one vertex may carry different colours. On copies the graph is a
triangulated simple polygon, whose proper three-colouring is unique up to a permutation
of the three colours; `vertex` maps each node back to its physical vertex.

Per node (features, Appendix A): x, y, z shifted to the boundary's lower-left corner
and divided by the side of its bounding square (one scale on all three axes, so
distance ratios and angles survive), and the node degree standardised over the graph
(mean 0, unit variance). Per edge: COO connectivity with both directions of every
undirected edge, and the 3D and xy distances in the same scale (the xy distance is
what Eq. 3.1 uses).

Labels. G1 (Eqs. A.2, A.4): the colour class, made canonical so that per-node cross
entropy is meaningful: classes are ranked by how many distinct physical vertices they
hold (the duplicate merge of Sec. 3.1.3), fewest first, ties broken by where the class
first appears in node order. So label 0 is the minimum colour class: the vantage
vertices G1 is asked for. Any permutation of a colouring gives the same labels.
G2 (Appendix A, "G2: From 2D to 3D"): the four altitude cases of Eq. 3.1 /
Algorithm 3 for the label-0 vantage set: 0 not a waypoint, 1 a corner (boundary)
vertex, 2 a polyhedron vertex whose top face is observed by another vantage vertex,
3 the polyhedron vertex that takes its top face (P*, planner.viewpoints.altitude);
with top_faces off no vertex takes a top face and case 3 does not occur. `z` holds the
Eq. 3.1 altitude of each waypoint node (0 for the others).

A shard is one compressed .npz of up to `shard_size` graphs, their arrays concatenated
with offsets (node_ptr, edge_ptr); it is written whole under a temporary name and
renamed, so a folder holds complete shards only and a rerun skips them.
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np

from ..constraints import Constraints
from ..construction.colouring import three_colouring
from ..construction.graph import BOTTOM, BOUNDARY, TOP, proxy_graph
from ..construction.triangulation import constrained_delaunay, extend_with_tops
from ..geometry.proxy import ProxyError, ProxyMap
from ..maps.generators import voronoi_map
from ..outfile import OutputError, claimed, written
from ..viewpoints.altitude import altitudes, top_face_vertices

FORMAT = "gnn-dataset/1"
MANIFEST = "dataset.json"
SHARD_SIZE = 1000
ATTEMPTS = 20   # draws per instance before giving up (a map the construction refuses is drawn again)
N_CLASSES = 3
N_CASES = 4
CASE_NAMES = ("not a waypoint", "corner vertex", "polyhedron vertex, top face observed",
              "polyhedron vertex, takes its top face")
ARRAYS = ("x", "edge_index", "edge_attr", "y_colour", "y_altitude", "vertex", "kind", "z")


@dataclass(frozen=True)
class DatasetSpec:
    """What a dataset is made of; stored in its manifest, and a rerun must match it.
    The map parameters are voronoi_map's Appendix A defaults; the constraints only set
    the Eq. 3.1 altitudes `z` (alpha and z_sm; z_min floors them)."""

    count: int
    seed: int = 0
    shard_size: int = SHARD_SIZE
    n_poly: tuple[int, int] = (3, 15)
    sides: tuple[int, int] = (3, 5)
    height: tuple[float, float] = (10.0, 25.0)
    unused_regions: int = 4
    top_faces: bool = True
    alpha_deg: float = 60.0
    z_min: float = 25.0
    z_sm: float = 0.5
    format: str = FORMAT

    @property
    def n_shards(self) -> int:
        return -(-self.count // self.shard_size)

    def shard_range(self, k: int) -> range:
        return range(k * self.shard_size, min(self.count, (k + 1) * self.shard_size))

    def as_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> DatasetSpec:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


@dataclass(frozen=True, eq=False)
class GraphSample:
    """One training graph (see the module docstring): x (n, 4) float32 normalised x, y,
    z and standardised degree; edge_index (2, e) int64 COO, both directions; edge_attr
    (e, 2) float32 3D and xy distance; y_colour (n,) G1 label 0..2; y_altitude (n,) G2
    label 0..3; vertex (n,) physical vertex of each node; kind (n,) BOUNDARY, BOTTOM,
    TOP (planner.construction.graph); z (n,) Eq. 3.1 altitude of waypoint nodes, m."""

    x: np.ndarray
    edge_index: np.ndarray
    edge_attr: np.ndarray
    y_colour: np.ndarray
    y_altitude: np.ndarray
    vertex: np.ndarray
    kind: np.ndarray
    z: np.ndarray
    seed: int = 0
    meta: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.x)


def instance_seed(base: int, index: int, attempt: int = 0) -> int:
    """The map seed of instance `index` (its `attempt`-th draw): independent of every
    other instance, of the shard size and of the process that draws it."""
    return int(np.random.SeedSequence([base, index, attempt]).generate_state(1, np.uint32)[0])


def copy_edges(copies: np.ndarray) -> np.ndarray:
    """(e, 2) unique undirected edges between copies of the triangles' corners, lower first."""
    e = np.concatenate([copies[:, [0, 1]], copies[:, [1, 2]], copies[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


def coo(edges: np.ndarray) -> np.ndarray:
    """(2, 2e) COO connectivity with both directions of every undirected edge (Sec. A.1.3)."""
    return np.concatenate([edges, edges[:, ::-1]]).T.astype(np.int64)


def normalised_xyz(xyz: np.ndarray, boundary: np.ndarray) -> tuple[np.ndarray, float]:
    """xyz shifted to the boundary's lower-left corner and divided by the side of its
    bounding square (the same scale on x, y and z); and that scale, m."""
    b = np.asarray(boundary, float)[:, :2]
    lo = b.min(axis=0)
    scale = float((b.max(axis=0) - lo).max())
    return (np.asarray(xyz, float) - [lo[0], lo[1], 0.0]) / scale, scale


def standardised(v: np.ndarray) -> np.ndarray:
    """(v - mean) / std over the graph; 0 where every value is the same."""
    v = np.asarray(v, float)
    sd = v.std()
    return (v - v.mean()) / sd if sd > 0 else np.zeros_like(v)


def canonical_classes(colour: np.ndarray, vertex: np.ndarray) -> np.ndarray:
    """G1 labels: colour classes ranked by their number of distinct physical vertices
    (fewest first: label 0 is the minimum colour class), ties by first appearance in
    node order. Invariant under any permutation of the colours."""
    colour = np.asarray(colour)
    key = []
    for c in range(N_CLASSES):
        on = colour == c
        key.append((len(np.unique(vertex[on])), int(np.argmax(on)) if on.any() else len(colour), c))
    rank = np.empty(N_CLASSES, dtype=np.int8)
    rank[[c for _, _, c in sorted(key)]] = np.arange(N_CLASSES)
    return rank[colour]


def altitude_cases(labels: np.ndarray, vertex: np.ndarray, kind: np.ndarray, star: np.ndarray) -> np.ndarray:
    """G2 labels of Appendix A's four cases for the label-0 vantage set: 0 not a
    waypoint, 1 corner vertex, 2 polyhedron vertex whose top face another vertex takes,
    3 a P* vertex (`star`, physical ids) which takes its top face (Eq. 3.1)."""
    on_poly = np.isin(kind[vertex], (BOTTOM, TOP))
    case = np.where(on_poly, np.where(np.isin(vertex, star), 3, 2), 1)
    return np.where(labels == 0, case, 0).astype(np.int8)


def sample_from_proxy(proxy: ProxyMap, spec: DatasetSpec, seed: int = 0) -> GraphSample:
    """The VWSGA stages on `proxy` (no Steiner points) turned into one GraphSample.
    ProxyError when the construction refuses the map or the colouring is not proper."""
    graph = proxy_graph(proxy)
    tri = extend_with_tops(constrained_delaunay(graph, proxy), proxy)
    col = three_colouring(tri)
    if not col.proper:
        raise ProxyError(f"{proxy.name}: three-colouring not proper ({col.conflicts} conflicts)")
    vertex = col.vertex.astype(np.int64)
    edges = copy_edges(col.copies)
    xyz_n, scale = normalised_xyz(tri.xyz[vertex], proxy.boundary)
    degree = np.bincount(edges.ravel(), minlength=len(vertex))
    x = np.column_stack([xyz_n, standardised(degree)])
    d = xyz_n[edges[:, 0]] - xyz_n[edges[:, 1]]
    dist = np.column_stack([np.linalg.norm(d, axis=1), np.linalg.norm(d[:, :2], axis=1)])
    labels = canonical_classes(col.colour, vertex)
    chosen = np.unique(vertex[labels == 0])
    star = top_face_vertices(tri, chosen) if spec.top_faces else np.zeros(0, np.int64)
    c = Constraints(alpha_deg=spec.alpha_deg, z_min=spec.z_min, z_max=np.inf, z_sm=spec.z_sm)
    z_of = dict(zip(chosen.tolist(), altitudes(proxy, tri, chosen, c, top_faces=spec.top_faces).tolist()))
    z = np.array([z_of.get(int(v), 0.0) if lab == 0 else 0.0 for v, lab in zip(vertex, labels)])
    return GraphSample(
        x=x.astype(np.float32), edge_index=coo(edges), edge_attr=np.concatenate([dist, dist]).astype(np.float32),
        y_colour=labels.astype(np.int8), y_altitude=altitude_cases(labels, vertex, tri.kind, star),
        vertex=vertex.astype(np.int32), kind=tri.kind[vertex].astype(np.int8), z=z.astype(np.float32),
        seed=seed, meta={"n_poly": len(proxy.polyhedra), "scale_m": scale, "n_vertices": int(tri.n),
                         "colouring": col.algorithm})


def make_instance(spec: DatasetSpec, index: int) -> GraphSample:
    """Instance `index` of the dataset: its map drawn from instance_seed (drawn again,
    deterministically, when the generator places no polyhedron or the construction
    refuses the map)."""
    last = None
    for attempt in range(ATTEMPTS):
        seed = instance_seed(spec.seed, index, attempt)
        proxy = voronoi_map(seed, n_poly=spec.n_poly, sides=spec.sides, height=spec.height,
                            unused_regions=spec.unused_regions)
        if not proxy.polyhedra:
            continue
        try:
            return sample_from_proxy(proxy, spec, seed)
        except ProxyError as exc:
            last = exc
    raise ProxyError(f"gnn dataset: instance {index}: no usable map in {ATTEMPTS} draws ({last})")


def _instance_job(job: tuple[dict, int]) -> GraphSample:
    spec, index = job
    return make_instance(DatasetSpec.from_dict(spec), index)


# -- shards -----------------------------------------------------------------------------

def shard_name(k: int) -> str:
    return f"shard-{k:05d}.npz"


def pack(samples: Sequence[GraphSample], meta: dict) -> dict[str, np.ndarray]:
    """The arrays of one shard: every sample's arrays concatenated (edge_index along its
    columns, with node indices local to each graph) and node_ptr / edge_ptr offsets."""
    node_ptr = np.concatenate([[0], np.cumsum([s.n for s in samples])]).astype(np.int64)
    edge_ptr = np.concatenate([[0], np.cumsum([s.edge_index.shape[1] for s in samples])]).astype(np.int64)
    out = {name: np.concatenate([getattr(s, name) for s in samples], axis=1 if name == "edge_index" else 0)
           for name in ARRAYS}
    out.update(node_ptr=node_ptr, edge_ptr=edge_ptr, seeds=np.array([s.seed for s in samples], np.int64),
               n_poly=np.array([s.meta.get("n_poly", 0) for s in samples], np.int16),
               meta=np.array(json.dumps(meta)))
    return out


def unpack(arrays) -> list[GraphSample]:
    """The samples of one shard's arrays (pack's inverse)."""
    node_ptr, edge_ptr = arrays["node_ptr"], arrays["edge_ptr"]
    loaded = {name: arrays[name] for name in ARRAYS}
    out = []
    for g in range(len(node_ptr) - 1):
        a, b = node_ptr[g], node_ptr[g + 1]
        c, d = edge_ptr[g], edge_ptr[g + 1]
        out.append(GraphSample(
            x=loaded["x"][a:b], edge_index=loaded["edge_index"][:, c:d], edge_attr=loaded["edge_attr"][c:d],
            y_colour=loaded["y_colour"][a:b], y_altitude=loaded["y_altitude"][a:b], vertex=loaded["vertex"][a:b],
            kind=loaded["kind"][a:b], z=loaded["z"][a:b], seed=int(arrays["seeds"][g]),
            meta={"n_poly": int(arrays["n_poly"][g])}))
    return out


def read_shard(path: str | Path) -> tuple[list[GraphSample], dict]:
    with np.load(path, allow_pickle=False) as f:
        return unpack(f), json.loads(str(f["meta"]))


def shard_complete(path: Path, spec: DatasetSpec, k: int) -> bool:
    """A shard file that exists was written whole (renamed into place); it counts as
    done when its header says it is shard k of this spec with all its graphs."""
    if not path.exists():
        return False
    try:
        with np.load(path, allow_pickle=False) as f:
            meta = json.loads(str(f["meta"]))
    except (OSError, ValueError, KeyError):
        return False
    return meta.get("shard") == k and meta.get("graphs") == len(spec.shard_range(k)) \
        and meta.get("spec") == spec.as_dict()


def load_dataset(folder: str | Path) -> tuple[list[GraphSample], DatasetSpec]:
    """Every graph of a dataset folder, in instance order, and its spec."""
    folder = Path(folder)
    try:
        spec = DatasetSpec.from_dict(json.loads((folder / MANIFEST).read_text())["spec"])
    except FileNotFoundError:
        raise OutputError(f"{folder}: not a gnn dataset (no {MANIFEST}); make one with `flighttest gnn dataset`") \
            from None
    samples = []
    for k in range(spec.n_shards):
        path = folder / shard_name(k)
        if not path.exists():
            raise OutputError(f"{folder}: shard {path.name} is missing; rerun `flighttest gnn dataset` to finish it")
        samples += read_shard(path)[0]
    return samples, spec


@dataclass(frozen=True)
class DatasetRun:
    """What generate_dataset did: shards written and skipped, graphs made, seconds."""

    written: tuple[int, ...]
    skipped: tuple[int, ...]
    graphs: int
    seconds: float

    @property
    def rate(self) -> float:
        return self.graphs / self.seconds if self.seconds > 0 else float("nan")


def generate_dataset(folder: str | Path, spec: DatasetSpec, *, map_fn: Callable = map,
                     progress: Callable[[int, int], None] | None = None, chunksize: int = 8) -> DatasetRun:
    """Write the shards of `spec` into `folder` (claimed while this runs), skipping
    those already complete; instances through `map_fn` (builtins.map, or an executor's
    map: a process pool, Dask's). `progress(done, total)` after every graph, counted
    over the whole dataset (skipped shards count as done). A folder made for another
    spec is refused (OutputError)."""
    folder = Path(folder)
    t0 = time.perf_counter()
    with claimed(folder, "--out"):
        folder.mkdir(parents=True, exist_ok=True)
        manifest = folder / MANIFEST
        if manifest.exists():
            old = json.loads(manifest.read_text()).get("spec")
            if old != spec.as_dict():
                raise OutputError(f"--out {folder}: holds a dataset of another spec ({_difference(old, spec)}); "
                                  "give another --out or the same parameters")
        else:
            with written(manifest, text=True) as f:
                json.dump({"format": FORMAT, "spec": spec.as_dict(), "arrays": list(ARRAYS),
                           "g2_cases": list(CASE_NAMES)}, f, indent=1)
        todo = [k for k in range(spec.n_shards) if not shard_complete(folder / shard_name(k), spec, k)]
        skipped = tuple(k for k in range(spec.n_shards) if k not in todo)
        done = sum(len(spec.shard_range(k)) for k in skipped)
        if progress:
            progress(done, spec.count)
        made = 0
        for k in todo:
            samples = []
            jobs = [(spec.as_dict(), i) for i in spec.shard_range(k)]
            mapped = map_fn(_instance_job, jobs, chunksize=chunksize) if map_fn is not map else map(_instance_job, jobs)
            for s in mapped:
                samples.append(s)
                done += 1
                if progress:
                    progress(done, spec.count)
            meta = {"format": FORMAT, "shard": k, "graphs": len(samples), "spec": spec.as_dict()}
            with written(folder / shard_name(k)) as f:
                np.savez_compressed(f, **pack(samples, meta))
            made += len(samples)
        return DatasetRun(tuple(todo), skipped, made, time.perf_counter() - t0)


def _difference(old, spec: DatasetSpec) -> str:
    new = spec.as_dict()
    if not isinstance(old, dict):
        return "no readable spec"
    diff = [f"{k} {old.get(k)!r} here, {v!r} asked" for k, v in new.items() if old.get(k) != v]
    return "; ".join(diff) or "unknown"


def iter_shards(folder: str | Path) -> Iterator[Path]:
    return iter(sorted(Path(folder).glob("shard-*.npz")))
