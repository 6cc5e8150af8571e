"""Example user planners (see README, "Bring your own planner")."""
