"""Stage route (Sec. 4.1.3): the open route through the viewpoints (route: sequencing and
yaw), lateral detours round obstacles (detour) and no-fly zones (nofly).

May import geometry and planner's top-level leaves; nothing is imported here."""
