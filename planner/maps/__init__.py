"""Where a map comes from: the JSON map file (mapfile), seeded generators, the synthetic
Meadowbrook forest, ground targets for a generated map, and LiDAR -> proxy (lidar/).

May import geometry and planner's top-level leaves; nothing is imported here."""
