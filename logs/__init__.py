"""Post-flight review: read flighttest's MCAP recordings (see docs/mcap-format.md),
compute Table 5.3 / Table 4.1 metrics and DRI pixels-on-target, write reports, plots
and Rerun recordings. Imports only `planner` (map and camera types, line of sight).

The names below are imported on first use, so that `import logs.commands` (the console
script's start) does not pull in Rerun, matplotlib and numba."""
from importlib import import_module

_HOME = {
    "DriThresholds": "dri", "TargetResult": "dri", "dri_table": "dri", "mesnik_thresholds": "dri",
    "LogError": "errors", "FlightLog": "flightlog", "read_flight": "flightlog",
    "FlightMetrics": "metrics", "flight_metrics": "metrics",
    "TABLE_5_3": "report", "FlightSummary": "report", "summarize": "report", "write_report": "report",
    "write_rerun": "review", "Target": "targets", "load_targets": "targets",
}
__all__ = sorted(_HOME)


def __getattr__(name: str):
    if name not in _HOME:
        raise AttributeError(f"module 'logs' has no attribute {name!r}")
    value = getattr(import_module(f".{_HOME[name]}", __name__), name)
    globals()[name] = value
    return value
