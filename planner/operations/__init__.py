"""One plan flown as sorties: what a sortie costs, VRP and SMT splits, separation, operation files.
May import every other stage and planner.pipeline; importing it imports nothing."""
