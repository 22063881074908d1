"""Where a map comes from: map files, seeded generators, the Meadowbrook forest, LiDAR (lidar/).
May import geometry and planner's top-level leaves; importing it imports nothing."""
