"""Stage viewpoints: VWSGA, VWSGA-capped and VWSGA+ (altitudes, Steiner points, vantage
vertices), the lawnmower baselines, `optimal` by set cover and the repairs, the planners
by name (algorithms) and Fig. 3.3 (figures).

May import geometry, construction, coverage, route and planner's top-level leaves;
nothing is imported here."""
