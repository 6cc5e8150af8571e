"""Issue 23, item 1: how much of a run is compiled work, and what that alone costs against paper-ga.
Prints, never asserts.

    .venv/bin/python benchmarks/bench_kernel_share.py [--steps 22000] [--rounds 2]

Runs the paper's boids scenario in process (kinematic, seed 1) with paper-ga, swarm-ga and swarm-ga
with ``sitl.radio.ground_relay``, each ``--rounds`` times alternating, and times every call from
Python into a numba kernel (every compiled function survnet's packages hold at module level,
wrapped in a timer after the kernels are loaded). Per planner it prints the run's wall seconds,
the share spent inside kernels (their calls' wall time, dispatch included) and the heaviest
kernels; then each swarm-ga run's kernels alone as a multiple of paper-ga's whole run in the same
round. Item 1's target (swarm-ga within 2x of paper-ga) cannot be met by removing Python alone
where that multiple is near 2 or above: the compiled work itself would have to shrink.

The wrappers add a few microseconds a call outside the kernels (the share is then a little low,
the run a little slow); the machine is shared, so the figures of one round are read together.
"""

from __future__ import annotations

import argparse
import collections
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_engines import count, timed  # noqa: E402
from bench_ratios import ITEM1_RUNS  # noqa: E402
from numba.core.registry import CPUDispatcher  # noqa: E402

RUNS = ITEM1_RUNS
SPENT: collections.Counter = collections.Counter()
CALLS: collections.Counter = collections.Counter()


def _timer(name: str, kernel):
    clock = time.perf_counter

    def call(*args, **kwargs):
        t = clock()
        try:
            return kernel(*args, **kwargs)
        finally:
            SPENT[name] += clock() - t
            CALLS[name] += 1
    return call


def wrap_kernels() -> int:
    """Replace every module-level numba kernel in survnet's packages by a timed call; returns how many."""
    wrapped: dict[int, object] = {}
    for name, module in list(sys.modules.items()):
        if name.split(".")[0] not in ("groundsim", "planner", "bridge"):
            continue
        for attr, value in list(vars(module).items()):
            if isinstance(value, CPUDispatcher):
                if id(value) not in wrapped:
                    wrapped[id(value)] = _timer(value.__name__, value)
                setattr(module, attr, wrapped[id(value)])
    return len(wrapped)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=count, default=22000)
    ap.add_argument("--rounds", type=count, default=2)
    a = ap.parse_args()
    base = {"steps": a.steps, "seed": 1}
    for overrides in RUNS.values():  # every planner's kernels loaded (and its modules imported) first
        timed({"steps": 30, "seed": 1, **overrides})
    print(f"{wrap_kernels()} kernels timed; {a.steps}-step paper boids runs in process, {a.rounds} rounds", flush=True)
    multiple: dict[str, list[float]] = {"swarm-ga": [], "ground relay": []}
    for r in range(a.rounds):
        wall: dict[str, float] = {}
        for name in (list(RUNS) if r % 2 == 0 else list(RUNS)[::-1]):
            SPENT.clear()
            CALLS.clear()
            wall[name] = timed({**base, **RUNS[name]}, name)
            inside = sum(SPENT.values())
            top = ", ".join(f"{k} {v:.2f} s ({CALLS[k]} calls)" for k, v in SPENT.most_common(4))
            print(f"   round {r + 1} {name:<13} {wall[name]:.1f} s; inside kernels {inside:.1f} s "
                  f"({100 * inside / wall[name]:.0f} %): {top}", flush=True)
            if name in multiple:
                multiple[name].append(inside)
        for name in multiple:
            multiple[name][-1] /= wall["paper-ga"]
    for name, xs in multiple.items():
        print(f"KERNELS {name}: its kernels alone = {statistics.median(xs):.2f} x paper-ga's whole run "
              f"(rounds {', '.join(f'{x:.2f}' for x in xs)}; item 1's target for the whole run: <= 2)")


if __name__ == "__main__":
    main()
