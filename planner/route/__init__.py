"""Stage route: the viewpoints sequenced into an open route, lateral detours, no-fly zones.
May import geometry and planner's top-level leaves; importing it imports nothing."""
