"""Stage proxy: the search area as every planner sees it: the geometric proxy, its terrain,
geodesy, ring predicates and validation, and exact queries against its solids (line of
sight: occlusion, ray_kernel; clearance).

May import planner's top-level errors and constraints only; nothing is imported here."""
