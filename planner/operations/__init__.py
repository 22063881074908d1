"""One plan flown as several sorties (the seed's Appendix B): what a sortie costs (budget),
the VRP and SMT splits, planned separation between vehicles, and operation files.

May import every other stage and planner.pipeline; nothing is imported here."""
