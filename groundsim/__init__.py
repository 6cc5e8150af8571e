"""Ground swarm of the paper (classic boids, random walk), its telemetry view and survivability metrics.

Imports numpy and numba only; no run I/O (at import it reads its own package sources, a few ms,
for the digest that names numba's cache folder: groundsim/_numba_cache.py).
"""

from groundsim import _numba_cache  # noqa: F401 - before any kernel: numba's cache folder per source digest
