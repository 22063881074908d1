"""Occlusion-aware coverage planning: geometric proxies, VWSGA / VWSGA+ viewpoints,
lawnmower baselines, route sequencing, coverage metric and mission export.

The pipeline mirrors the seed's Algorithm 3 as pure functions over immutable
dataclasses: proxy -> graph -> triangulation -> colouring -> viewpoints -> route -> mission.
One subpackage holds each stage; each imports only subpackages above it in this list
(its own docstring names which), and none imports anything when it is imported:

    geometry      the proxy: terrain, geodesy, validation, line of sight, clearance
    maps          where a proxy comes from: map files, generators, LiDAR (maps.lidar)
    construction  graph with cut and merge, triangulation, three-colouring
    coverage      the visibility model and every coverage figure (Eq. 4.1, dense)
    route         sequencing through the viewpoints, detours, no-fly zones
    viewpoints    VWSGA family, lawnmowers, optimal and repairs; the planners by name
    learning      Appendix A's GNN: the G1/G2 graph dataset (numpy), models (optional extra)
    vehicle       vehicle profiles, energy model, cameras, autopilot parameter files
    mission       mission types and building, the clear flown path, mission files
    operations    one plan flown as sorties under a battery budget

The top level holds the leaves that every stage may import: errors, constraints,
jsontext (user files read bounded) and outfile (outputs claimed and written whole),
which import nothing of the planner, and plan (ViewpointPlan, what every viewpoint
planner returns; it names geometry's ProxyMap); beside them pipeline, the one call that
runs the stages (map + constraints + algorithm -> a checked mission), which of the
stages only operations imports. Command lines are parsed in the console-script layer
(flighttest/cli/), not here. This package imports none of flighttest, logs or
scenarios.
"""
