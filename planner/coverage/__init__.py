"""The visibility model and every coverage figure: Eq. 4.1, dense and surface coverage, checks.
May import geometry and planner's top-level leaves; importing it imports nothing."""
