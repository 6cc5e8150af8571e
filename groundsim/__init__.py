"""Ground swarm of the paper (classic boids, random walk), its telemetry view and survivability metrics.

Imports numpy and numba only; no I/O.
"""

from groundsim import _numba_cache  # noqa: F401 - before any kernel: numba's cache folder per source digest
