"""Compile every numba kernel once, at set-up, so a user's first run does not wait for it.

    python -m bridge.warmup        # what `make setup` (and so `make run` / `make test`) calls

The kernels are ``@njit(cache=True)``: compiled on their first call and stored in
``.numba_cache/survnet-<digest>/`` in the checkout (groundsim/_numba_cache.py; an install outside a
checkout uses ``~/.cache/survnet/numba``), then loaded from there by every later process (about
0.1 s each instead of seconds). The digest is of every file holding a kernel and of the survnet
modules those import from, so an edit to any of them gives every kernel a fresh, empty folder:
numba alone keys a kernel by its own file, and would load a caller whose compiled code still holds
the old version of a kernel it calls in another file. Within a folder numba keys a kernel by the
argument types of the call, so the warm-up flies short runs through the same code a user's run
takes (each engine, mobility, planner and the ground relay, outputs written as ``survnet run``
writes them) rather than calling kernels with made-up arguments whose types could differ. It also
builds matplotlib's font cache (the figures) and byte-compiles survnet's own modules (an editable
install does not, and a set-up run with PYTHONDONTWRITEBYTECODE would leave every later start
compiling ~100 modules, about 0.5 s).

After an edit of a kernel file (or a module one imports from) the next run compiles every kernel
it calls (seconds to minutes); running this again compiles them all, and removes the checkout's
older ``survnet-<digest>`` folders (each is what an earlier version of the source compiled).
Editing any other file keeps the cache. Runs as whoever runs the set-up; a later run by the same
user loads what it wrote.
"""

from __future__ import annotations

import compileall
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

from bridge.config import load_scenario
from bridge.sweep.job import run_one
from groundsim import _numba_cache

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
PACKAGES = ("groundsim", "planner", "bridge", "mock_autopilot")

# (scenario file, overrides): together they call every kernel with the types a run gives it.
RUNS: tuple[tuple[str, dict], ...] = (
    ("paper_boids.yaml", {"planner.kind": "paper-ga"}),
    ("paper_boids.yaml", {"planner.kind": "static"}),
    ("paper_boids.yaml", {"planner.kind": "relay"}),
    ("paper_boids.yaml", {"planner.kind": "swarm-ga"}),
    ("paper_boids.yaml", {"planner.kind": "oracle"}),
    ("paper_boids.yaml", {"planner.kind": "paper-ga", "ground.neighbourhood": "global"}),
    ("paper_random_walk.yaml", {"planner.kind": "paper-ga"}),
    ("paper_boids.yaml", {"planner.kind": "paper-ga", "uav.mobility": "multicopter"}),
    ("paper_boids.yaml", {"planner.kind": "swarm-ga", "uav.mobility": "multicopter"}),
    ("paper_boids.yaml", {"planner.kind": "swarm-ga", "uav.mobility": "multicopter",
                          "sitl.radio.ground_relay": True}),
    ("paper_boids.yaml", {"planner.kind": "paper-ga", "engine": "sitl", "sitl.mock_base_port": 0}),
    ("paper_boids.yaml", {"planner.kind": "swarm-ga", "engine": "sitl", "sitl.mock_base_port": 0}),
)
STEPS = 60  # past the GA windows' ends (10 steps) and the re-plans, with neighbours in range


def warm(steps: int = STEPS, quiet: bool = False) -> float:
    """Fly every run of :data:`RUNS` for ``steps`` steps into a temporary folder; returns wall s."""
    started = time.perf_counter()
    for package in PACKAGES:
        compileall.compile_dir(ROOT / package, quiet=1)
    with tempfile.TemporaryDirectory(prefix="survnet-warmup-") as tmp:
        for i, (name, overrides) in enumerate(RUNS):
            scenario = load_scenario(SCENARIOS / name, {"steps": steps, **overrides})
            t = time.perf_counter()
            run_one(scenario, Path(tmp) / str(i))
            if not quiet:
                settings = " ".join(f"{k}={v}" for k, v in overrides.items() if k != "sitl.mock_base_port")
                print(f"  {name} {settings}: {time.perf_counter() - t:.1f} s", flush=True)
    return time.perf_counter() - started


def prune_old_caches() -> list[Path]:
    """Remove the checkout's kernel caches of earlier source versions; returns the folders removed.

    Only in the checkout's own ``.numba_cache`` (a user-wide folder may hold another install's
    cache, still in use) and only folders named ``survnet-<16 hex digits>``, which survnet wrote.
    """
    current = Path(_numba_cache.CACHE_DIR)
    base = current.parent
    if base != ROOT / ".numba_cache" or not base.is_dir():
        return []
    old = [p for p in base.iterdir() if p != current and p.is_dir() and re.fullmatch(r"survnet-[0-9a-f]{16}", p.name)]
    for path in old:
        shutil.rmtree(path)
    return old


def main() -> int:
    print(f"survnet: compiling the numeric kernels once (numba cache in {_numba_cache.CACHE_DIR}) ...", flush=True)
    wall = warm()
    removed = prune_old_caches()
    note = f"; removed {len(removed)} cache(s) of earlier source" if removed else ""
    print(f"survnet: kernels compiled and cached in {wall:.0f} s{note}", flush=True)
    return 0

if __name__ == "__main__":
    sys.exit(main())
