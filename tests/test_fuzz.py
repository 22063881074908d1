"""The exit-code contract under fuzz (issue 11, item 6): for every input kind, seeded
mutations of a good input run through the real console script (in this process;
bench/fuzz.py runs hundreds per kind as separate processes). Each must end in 0, 1
or 2 with no traceback, and certainly-bad input must not succeed (a mission: must be
refused, exit 2, not flown)."""
from __future__ import annotations

import functools
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fuzz_inputs import FLY_ARGS, GOOD_SCENARIO, KINDS, PLAN_ARGS, Case, run_in_process, seeds, small_las

# Examples per kind: bounded so the whole file runs in a few minutes on 2 cores; the
# flying kinds (a valid mission or option set flies a short mission) get fewer.
EXAMPLES = {"map": 40, "plan options": 40, "mission": 30, "fly options": 12, "scenario": 20, "mcap": 40,
            "las": 25}


@functools.cache
def _base() -> dict:
    """The good inputs (made once; not a hypothesis argument, whose failure report
    would print them)."""
    folder = Path(tempfile.mkdtemp(prefix="fuzz-seeds-"))
    return seeds(small_las(folder / "seed.las"))


@pytest.fixture(scope="module")
def base():
    return _base()


def _check(kind: str, seed: int, base: dict) -> None:
    case = KINDS[kind](seed, base)
    with tempfile.TemporaryDirectory() as folder:
        result = run_in_process(case, Path(folder))
    described = f"{kind} seed {seed} ({case.what}): exit {result.code}\n{result.stderr[-2000:]}"
    assert not result.traceback, described
    assert result.code in (0, 1, 2), described
    assert not result.wrong_success, "certainly bad input accepted: " + described


def _fuzz(kind: str):
    @settings(max_examples=EXAMPLES[kind], derandomize=True, deadline=None, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(seed=st.integers(min_value=0, max_value=2**32 - 1))
    def test(seed):
        _check(kind, seed, _base())
    test.__name__ = f"test_fuzz_{kind.replace(' ', '_')}"
    return test


test_fuzz_map = _fuzz("map")
test_fuzz_plan_options = _fuzz("plan options")
test_fuzz_mission = _fuzz("mission")
test_fuzz_fly_options = _fuzz("fly options")
test_fuzz_scenario = _fuzz("scenario")
test_fuzz_mcap = _fuzz("mcap")
test_fuzz_las = _fuzz("las")


GOOD = {
    "map": lambda d, b: (["plan", f"{d}/map.json", *PLAN_ARGS, "--out", f"{d}/m.plan"], {"map.json": b["map"].encode()}),
    "mission": lambda d, b: (["fly", f"{d}/m.plan", *FLY_ARGS, "--out", f"{d}/f.mcap"],
                             {"m.plan": b["mission"][0].encode()}),
    "wpl": lambda d, b: (["fly", f"{d}/m.waypoints", *FLY_ARGS, "--out", f"{d}/f.mcap"],
                         {"m.waypoints": b["mission"][1].encode()}),
    "scenario": lambda d, b: (["run", f"{d}/s.toml", "--out", f"{d}/runs"], {"s.toml": GOOD_SCENARIO.encode()}),
    "mcap": lambda d, b: (["report", f"{d}/f.mcap", "--out", f"{d}/report"], {"f.mcap": b["mcap"]}),
    "las": lambda d, b: (["proxy", f"{d}/c.las", "--out", f"{d}/m.json", "--origin", "47.48,-121.82"],
                         {"c.las": b["las"]}),
}


@pytest.mark.parametrize("kind", sorted(GOOD))
def test_the_unmutated_inputs_succeed(kind, base):
    """The seeds are good input (exit 0), so each mutation breaks something that works."""
    with tempfile.TemporaryDirectory() as folder:
        argv, files = GOOD[kind](folder, base)
        result = run_in_process(Case(kind, 0, tuple(argv), files), Path(folder))
    assert result.code == 0, result.stderr[-2000:]


# The adversarial kinds of issue 23 (tests/fuzz_adversarial.py), a bounded share: each
# case is real processes (a flight, a plan) at a bad moment or place; bench/fuzz.py runs
# hundreds.
ADVERSARIAL_SEEDS = range(3)


@pytest.fixture(scope="module")
def adversarial_work(tmp_path_factory):
    from fuzz_adversarial import prepare
    return prepare(tmp_path_factory.mktemp("adversarial"))


@pytest.mark.slow
@pytest.mark.parametrize("seed", ADVERSARIAL_SEEDS)
@pytest.mark.parametrize("kind", ["signal", "full disk", "special file", "concurrent"])
def test_fuzz_adversarial(kind, seed, adversarial_work):
    from fuzz_adversarial import ADVERSARIAL
    result = ADVERSARIAL[kind](seed, adversarial_work)
    described = f"{kind} seed {seed} ({result.case.what}): exit {result.code}\n{result.stderr[-2000:]}"
    assert result.code is not None, "hung: " + described
    assert result.clean, described
