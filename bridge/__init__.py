"""bridge package."""

import groundsim  # noqa: F401 - before any bridge kernel: numba's cache folder (groundsim/_numba_cache.py)
