"""The in-process engine: planners, ground swarm and vehicle models called directly (no MAVLink)."""
