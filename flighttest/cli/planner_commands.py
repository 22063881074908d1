"""The planner's subcommands of the `flighttest` console script: `plan`
(flighttest/cli/plan.py), `coverage` (flighttest/cli/coverage.py), `proxy`
(flighttest/cli/proxy.py) and `gnn` (flighttest/cli/gnn.py). They live in the console-script layer, which alone parses
command lines; the planner package itself imports none of them."""
from __future__ import annotations

import argparse

from . import coverage as coverage_cli, gnn as gnn_cli, plan as plan_cli, proxy as proxy_cli


def user_errors() -> tuple[type[BaseException], ...]:
    """Exceptions whose message is meant for the user: the console script prints them
    without a traceback and exits 2 (every LidarError and PlanError is a ProxyError;
    OutputError, an output that cannot be written or is another process's, is every
    command's)."""
    from planner.geometry.proxy import ProxyError
    from planner.mission.missionfile import MissionError
    from planner.outfile import OutputError

    return (ProxyError, MissionError, OutputError) + gnn_cli.user_errors()


def register(sub: argparse._SubParsersAction) -> None:
    plan_cli.register(sub)
    coverage_cli.register(sub)
    proxy_cli.register(sub)
    gnn_cli.register(sub)
