"""Stages graph -> triangulation -> colouring (Sec. 3.1.2-3.1.3): the bottom-polygon graph
with cut and merge, the constrained Delaunay triangulation and its extension, the
three-colouring.

May import geometry and planner's top-level leaves; nothing is imported here."""
