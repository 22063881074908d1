"""The visibility model and every coverage figure: Eq. 4.1's elements, which viewpoint sees
what under each rule (visibility, ray_grid), the Eq. 4.1 metric, dense and surface
coverage, and what a set of camera positions covers (coverage_check).

May import geometry and planner's top-level leaves; nothing is imported here."""
