"""Subcommands that the `planner` package adds to the `flighttest` console script:
`plan` (planner/plan_cli.py), `coverage` (planner/coverage_cli.py) and `proxy`
(planner/lidar/cli.py)."""
from __future__ import annotations

import argparse

from . import coverage_cli, plan_cli
from .lidar import cli as proxy_cli


def user_errors() -> tuple[type[BaseException], ...]:
    """Exceptions whose message is meant for the user: the console script prints them
    without a traceback and exits 2 (every LidarError and PlanError is a ProxyError)."""
    from .missionfile import MissionError
    from .proxy import ProxyError

    return ProxyError, MissionError


def register(sub: argparse._SubParsersAction) -> None:
    plan_cli.register(sub)
    coverage_cli.register(sub)
    proxy_cli.register(sub)
