"""Stage viewpoints: the VWSGA family, lawnmowers, optimal and repairs, planners by name, Fig. 3.3.
May import geometry, construction, coverage, route, top-level leaves; importing it imports nothing."""
