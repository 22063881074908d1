"""Stage mission: mission types and building, the clear flown path, .plan / WPL files, the figure.
May import geometry, route, vehicle and planner's top-level leaves; importing it imports nothing."""
