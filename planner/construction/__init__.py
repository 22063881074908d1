"""Stages graph -> triangulation -> colouring: cut and merge, the CDT and its extension, 3-colouring.
May import geometry and planner's top-level leaves; importing it imports nothing."""
