"""Ground swarm of the paper (classic boids, random walk), its telemetry view and survivability metrics.

Imports numpy and numba only; no I/O.
"""
