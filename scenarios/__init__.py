"""Async scenarios that tie planner, flighttest and logs into the jobs users run:
the Meadowbrook rehearsal, the Monte Carlo campaign of Table 4.1, fault drills.

A scenario in Python (the same can be written as TOML, see scenarios.scenariofile):

    import asyncio
    from scenarios import Completed, CoverageAtLeast, FlightSpec, MapSource, Scenario, SitlSpec

    quick = Scenario(
        name="quick", description="VWSGA+ vs LAWN70 on a generated map",
        map=MapSource("montecarlo", seed=3),
        flights=(FlightSpec("vwsga+", "vwsga+", alpha_deg=60, z_min=30, z_max=40,
                            criteria=(CoverageAtLeast(100.0),)),
                 FlightSpec("lawn70", "lawn70", alpha_deg=60, z_min=30, z_max=40)),
        sitl=SitlSpec("embedded", speedup=40),
        criteria=(Completed(),))
    result = asyncio.run(quick.run(out="runs"))   # RunResult: .passed, .run_dir, .files
"""
from importlib import import_module

# Imported on first use, so that `import scenarios.commands` (the console script's start)
# stays light.
_HOME = {**dict.fromkeys(("BatteryUsedAtMost", "Completed", "CoverageAtLeast", "EventsSeen", "Exceeds",
                          "FailsafeSeen", "Landed", "LandedNearHome", "RecordingAfter", "StatusTextSeen",
                          "TargetsAtLeast"), "criteria"),
         **dict.fromkeys(("FlightSpec", "GroundTarget", "MapSource", "Scenario", "ScenarioError", "SitlSpec"),
                         "definition")}
__all__ = sorted(_HOME)


def __getattr__(name: str):
    if name not in _HOME:
        raise AttributeError(f"module 'scenarios' has no attribute {name!r}")
    value = getattr(import_module(f".{_HOME[name]}", __name__), name)
    globals()[name] = value
    return value
