"""Turn a scenario's MapSource into a validated geometric proxy."""
from __future__ import annotations

import dataclasses

from planner.geometry.proxy import ProxyMap

from .definition import MapSource


def resolve_map(source: MapSource, trial: int = 0) -> ProxyMap:
    """The proxy of one trial: generators and the synthetic Meadowbrook forest use
    seed + trial, so trials of a campaign fly different maps; files and canopy
    models are the same every trial. Raises ProxyError (or OSError) with the
    planner's message when the map is unusable."""
    from planner.geometry.validation import validate_map

    options = dict(source.options)
    if source.kind == "file":
        from planner.maps.mapfile import load_map

        proxy = load_map(source.path)
    elif source.kind == "montecarlo":
        from planner.maps.generators import monte_carlo_map

        proxy = monte_carlo_map(source.seed + trial, **options)
    elif source.kind == "voronoi":
        from planner.maps.generators import voronoi_map

        proxy = voronoi_map(source.seed + trial, **options)
    elif source.kind == "canopy":
        from planner.maps.lidar.build import proxy_from_file

        proxy = proxy_from_file(source.path, **options).proxy
    else:
        from planner.maps.meadowbrook_forest import meadowbrook_map

        proxy = meadowbrook_map(source.seed + trial, **options)
    if source.epsilon is not None:
        proxy = dataclasses.replace(proxy, epsilon=source.epsilon)
    return validate_map(proxy)
