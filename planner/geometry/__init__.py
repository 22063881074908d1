"""Stage proxy: the geometric proxy, its terrain, geodesy and validation; line of sight and clearance.
May import planner's top-level errors and constraints only; importing it imports nothing."""
