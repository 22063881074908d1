"""The scenarios `flighttest scenarios` lists and `flighttest run NAME` finds: the
Python ones (meadowbrook, table41) and every TOML file in scenarios/builtin/."""
from __future__ import annotations

from pathlib import Path

from .definition import Scenario, ScenarioError
from .scenariofile import SampleDataMissing, load_scenario

BUILTIN_DIR = Path(__file__).with_name("builtin")


def builtin_scenarios() -> dict[str, Scenario]:
    """Name -> scenario, Python definitions first, then builtin/*.toml by name (those
    whose LiDAR sample is not on this machine left out: see unavailable_builtins)."""
    return _builtins()[0]


def unavailable_builtins() -> dict[str, SampleDataMissing]:
    """File stem -> why: the built-in scenarios whose map data is not on this machine."""
    return _builtins()[1]


def _builtins() -> tuple[dict[str, Scenario], dict[str, SampleDataMissing]]:
    from .meadowbrook import MEADOWBROOK
    from .table41 import TABLE41

    found, missing = {s.name: s for s in (MEADOWBROOK, TABLE41)}, {}
    for path in sorted(BUILTIN_DIR.glob("*.toml")):
        try:
            scenario = load_scenario(path)
        except SampleDataMissing as exc:   # one scenario's absent data must not hide the others
            missing[path.stem] = exc
            continue
        found.setdefault(scenario.name, scenario)
    return found, missing


def find_scenario(name_or_path: str) -> Scenario:
    """A built-in scenario by name, or a scenario file by path."""
    if name_or_path.endswith(".toml") or Path(name_or_path).is_file():
        return load_scenario(name_or_path)
    scenarios, missing = _builtins()
    if name_or_path in missing:
        raise missing[name_or_path]
    if name_or_path not in scenarios:
        raise ScenarioError(f"no scenario {name_or_path!r}: built-in ones are {', '.join(scenarios)} "
                            "(or give a .toml file)")
    return scenarios[name_or_path]


def listing() -> list[str]:
    """One line per built-in scenario: name, flights x trials, description; and the
    ones whose data is not here, saying so."""
    scenarios, missing = _builtins()
    width = max(len(n) for n in [*scenarios, *missing]) + 2
    return [f"{name.ljust(width)}{len(s.flights)} flight(s) x {s.trial_count} trial(s)  {s.description}"
            for name, s in scenarios.items()] + \
        [f"{name.ljust(width)}(not available here: its LiDAR sample folder is not there)" for name in missing]
