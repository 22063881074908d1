"""Learned viewpoints (the seed's Appendix A): the G1/G2 graph dataset, its shards, the GNN models and their training.
May import geometry, maps, construction, coverage, viewpoints and planner's top-level leaves; importing it imports nothing."""
