"""Compile every numba kernel once, at set-up, so a user's first run does not wait for it.

    python -m bridge.warmup        # what `make setup` (and so `make run` / `make test`) calls

The kernels are ``@njit(cache=True)``: compiled on their first call and stored in ``__pycache__``
beside their source (an editable install keeps the source in the checkout), then loaded from there
by every later process (about 0.1 s each instead of seconds). numba keys a cached kernel by its
source file's modification time and size and by the argument types of the call, so the warm-up
flies short runs through the same code a user's run takes (each engine, mobility, planner and the
ground relay, outputs written as ``survnet run`` writes them) rather than calling kernels with
made-up arguments whose types could differ. It also builds matplotlib's font cache (the figures)
and byte-compiles survnet's own modules (an editable install does not, and a set-up run with
PYTHONDONTWRITEBYTECODE would leave every later start compiling ~100 modules, about 0.5 s).

A file edited later only recompiles its own kernels, on its next call. Runs as whoever runs the
set-up; a later run by the same user loads what it wrote.
"""

from __future__ import annotations

import compileall
import sys
import tempfile
import time
from pathlib import Path

from bridge.config import load_scenario
from bridge.sweep.job import run_one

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


def main() -> int:
    print("survnet: compiling the numeric kernels once (numba cache beside the source) ...", flush=True)
    wall = warm()
    print(f"survnet: kernels compiled and cached in {wall:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
