"""Stage mission (Sec. 4.1.3): from a sequenced plan to a flyable mission: its types, its
building, the flown path kept clear (saferoute), .plan / WPL files and their check,
geofence zones, whether a map fits a mission, and the plan's figure.

May import geometry, route, vehicle and planner's top-level leaves; nothing is imported
here."""
