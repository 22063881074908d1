"""Occlusion-aware coverage planning: geometric proxies, VWSGA / VWSGA+ viewpoints,
lawnmower baselines, route sequencing, coverage metric and mission export.

The pipeline mirrors the seed's Algorithm 3 as pure functions over immutable
dataclasses, one subpackage per stage: proxy (geometry, with maps: where a map comes
from) -> graph -> triangulation -> colouring (construction) -> viewpoints -> route ->
mission, with coverage (the visibility model and its figures) beside them, vehicle (the
aircraft) and operations (a plan flown as sorties) after them. A stage imports only the
stages before it (each subpackage's docstring names them); the stages run in this
order because `viewpoints` scores its candidates with `coverage` and orders them with
`route`, and `mission` builds on `route` and `vehicle`.

The top level holds what every stage shares: errors, constraints, jsontext and plan
(ViewpointPlan, what every viewpoint planner returns), and pipeline, the one call that
runs the stages (map + constraints + algorithm -> a checked mission), which only
operations imports. Command lines are parsed in the console-script layer
(flighttest/cli/), never here. This package imports none of flighttest, logs or
scenarios, and no subpackage imports anything when it is imported.
"""
