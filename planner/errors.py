"""The planner's error types, in a leaf every stage may import (planner.geometry.proxy re-exports them)."""
from __future__ import annotations


class ProxyError(ValueError):
    """A geometric proxy or planning constraint that cannot be used; the message names
    the polyhedron or parameter at fault."""


class PlanError(ProxyError):
    """A planner could not meet its own guarantee on a valid map (e.g. a triangle left
    without a covering vantage vertex); the message says which and how many."""
