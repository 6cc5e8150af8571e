"""Benchmark: what an operation (issue 22: energy, relief from a base, wind) costs per step in process. Prints, never asserts.

    .venv/bin/python benchmarks/bench_operations.py [--steps 3000] [--only static,swarm-ga] [--repeat 1]

For each planner (static, swarm-ga), ground model (boids, random walk) and mobility (kinematic;
multicopter, whose operation runs in ``world.wind_m_s: 8``), the same run without and with the
operation issue 22's study flies (``uav.endurance_min 25``, ``uav.spares 4``, ``uav.turnaround_min
10``): ms per step of each (wall, and CPU beside it), the operation's own ms per step (with less
without) and the ratio with / without (issue 22 item 7's study is ~400 such runs of 22000 steps).

A short warm-up run of each composition comes first (numba kernels compile once per process), so
the figures are steady-state. The machine is shared: the load average is printed at start and end,
and the machine reference (bench_engines.machine_reference) first; read ratios from one run.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_engines import machine_reference  # noqa: E402

from bridge.config import load_scenario  # noqa: E402
from bridge.engines import run_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
GROUND = {"boids": ROOT / "scenarios" / "paper_boids.yaml", "random walk": ROOT / "scenarios" / "paper_random_walk.yaml"}
#: issue 22 item 7's operation (K = 4 of its 0, 2, 4, 6)
OPERATION = {"uav.endurance_min": 25, "uav.spares": 4, "uav.turnaround_min": 10}
MOBILITY = {"kinematic": ({}, {}), "multicopter": ({"uav.mobility": "multicopter"},
                                                  {"uav.mobility": "multicopter", "world.wind_m_s": 8})}


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def run_ms(path: Path, steps: int, overrides: dict) -> tuple[float, float]:
    """(wall ms, CPU ms) per step of one run (seed 101, no outputs written)."""
    sc = load_scenario(path, {"output.plots": False, "output.checkpoint_steps": 0, "seed": 101,
                              "steps": steps, **overrides})
    t, c = time.perf_counter(), time.process_time()
    r = run_scenario(sc)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    assert not r.partial, r.extra
    return 1000.0 * wall / steps, 1000.0 * cpu / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000, help="steps per run (default 3000)")
    ap.add_argument("--only", default="static,swarm-ga", help="planners, comma-separated")
    ap.add_argument("--ground", default="boids,random walk", help="ground models, comma-separated")
    ap.add_argument("--mobility", default="kinematic,multicopter", help="mobilities, comma-separated")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each, the best kept (default 1)")
    args = ap.parse_args()
    print(f"machine reference: {machine_reference()}; load {_load()}", flush=True)
    print(f"operation: {' '.join(f'{k}={v}' for k, v in OPERATION.items())} (multicopter: world.wind_m_s=8 too); "
          f"{args.steps} steps, seed 101", flush=True)
    print(f"{'planner':9s} {'ground':12s} {'mobility':12s} {'without ms/step':>16s} {'with ms/step':>14s} "
          f"{'op ms/step':>13s} {'ratio':>12s}  load", flush=True)
    for planner in args.only.split(","):
        for ground in args.ground.split(","):
            for mobility in args.mobility.split(","):
                plain, op = MOBILITY[mobility]
                base = {"planner.kind": planner, **plain}
                with_op = {"planner.kind": planner, **op, **OPERATION}
                run_ms(GROUND[ground], 30, base)            # warm-up: kernels compiled, caches filled
                run_ms(GROUND[ground], 30, with_op)
                best = {}
                for name, over in (("without", base), ("with", with_op)):
                    best[name] = min((run_ms(GROUND[ground], args.steps, over) for _ in range(args.repeat)),
                                     key=lambda x: x[0])
                (w0, c0), (w1, c1) = best["without"], best["with"]
                print(f"{planner:9s} {ground:12s} {mobility:12s} {w0:9.2f} ({c0:5.2f}) {w1:8.2f} ({c1:5.2f}) "
                      f"{w1 - w0:5.2f} ({c1 - c0:4.2f}) {w1 / w0:5.2f} ({c1 / c0:4.2f})  {_load()}", flush=True)
    print(f"(wall ms per step, CPU ms in brackets: on a busy machine CPU time is the steadier figure; "
          f"op = with - without; ratio = with / without) load {_load()}")


if __name__ == "__main__":
    main()
