"""Benchmark: the three engine compositions on the paper's run, and how they scale. Prints, never asserts.

    .venv/bin/python benchmarks/bench_engines.py [--steps 22000] [--scaling-steps 200] [--skip-full]

1. The 22000-step, 4-UAV paper boids run (paper-ga) in process (kinematic), in process
   (multicopter: the mock's dynamics and the sitl link models called directly) and over MAVLink
   (sitl, lockstep against the bundled mocks), with the same-run ratios and sitl's speed as a
   multiple of real time (issue targets: <= 5 s, <= 10 s, >= 300x and <= 2.5x multicopter).
2. Scaling: wall time per 1000 steps against ground agents (100, 1,000, 10,000; 4 UAVs) and UAVs
   (4, 16, 64, 256; 100 agents; sitl refuses 256), in process (kinematic) and sitl, from ``--scaling-steps`` steps each.

The machine is shared (2 cores): the load average is printed at start and end, and each full run's
CPU seconds beside its wall seconds (CPU time is what a busy machine inflates least); read ratios
from one run, and repeat to see the spread. Machines also differ between sessions (up to 2x seen):
a machine reference (a fixed pure-Python loop and a fixed small-array numpy workload) is printed
first, so figures from two machines can be compared.
"""

from __future__ import annotations

import argparse
import gc
import os
import time
from pathlib import Path

from bridge.config import load_scenario
from bridge.engines import run_scenario
from bridge.run.loop import NO_HOOKS, RunHooks

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "paper_boids.yaml"


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


CPU: dict[str, float] = {}


def timed(overrides: dict, label: str = "", hooks: RunHooks = NO_HOOKS) -> float:
    """Wall seconds of one run with these overrides (no outputs written); its CPU seconds (this
    process, every thread: the bundled mocks run in it) go to ``CPU[label]``."""
    sc = load_scenario(SCENARIO, {"output.plots": False, "sitl.mock_base_port": 0, **overrides})
    # the earlier runs' garbage collected first, not inside this one: after item 1's three
    # 22000-step runs a 250-step 4-UAV window read 0.15 ms per UAV-step against 0.085 alone
    gc.collect()
    t, c = time.perf_counter(), time.process_time()
    r = run_scenario(sc, hooks)
    wall = time.perf_counter() - t
    CPU[label] = time.process_time() - c
    assert not r.partial, r.extra
    return wall


def count(text: str) -> int:
    """argparse type: a whole number >= 1 (a bad value is argparse's one-line error, exit 2)."""
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return n


def machine_reference() -> str:
    """A fixed pure-Python loop and a fixed numpy workload (ms, best of 5), printed beside the figures:
    the issue's targets are seconds on whatever machine runs this, and machines here differ by up
    to 2x from one session to the next, so a figure is read against these two."""
    import numpy as np

    def py_loop() -> None:
        sum(range(1_000_000))

    rng = np.random.default_rng(0)
    a = rng.random((200, 2))

    def small_numpy() -> None:  # the run's kind of numpy: many calls on a few hundred values
        for _ in range(2000):
            d = a[:, None, :] - a[None, :4, :]
            np.hypot(d[..., 0], d[..., 1]).min(axis=1)

    out = []
    for fn in (py_loop, small_numpy):
        best = float("inf")
        for _ in range(5):
            t = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - t)
        out.append(best * 1000.0)
    return f"pure-Python loop {out[0]:.1f} ms, small-array numpy {out[1]:.1f} ms"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=count, default=22000)
    ap.add_argument("--scaling-steps", type=count, default=200)
    ap.add_argument("--skip-full", action="store_true")
    ap.add_argument("--skip-scaling", action="store_true")
    args = ap.parse_args()
    print(f"cpus={os.cpu_count()} load average at start: {_load()}")
    print(f"machine reference (best of 5): {machine_reference()}")
    timed({"steps": 30})  # compile the numba kernels
    if not args.skip_full:
        base = {"steps": args.steps, "planner.kind": "paper-ga", "seed": 1}
        kin = timed(base, "kin")
        multi = timed({**base, "uav.mobility": "multicopter"}, "multi")
        sitl = timed({**base, "uav.mobility": "multicopter", "engine": "sitl"}, "sitl")
        cpu = CPU
        print(f"\n{args.steps}-step paper run (paper-ga, 4 UAVs, 100 agents), wall s (CPU s of this process):")
        print(f"  in-process kinematic   {kin:7.1f} s ({cpu['kin']:.1f})   (target <= 5 s)")
        print(f"  in-process multicopter {multi:7.1f} s ({cpu['multi']:.1f})   (target <= 10 s); "
              f"multicopter/kinematic = {multi / kin:.2f}")
        print(f"  sitl (lockstep mocks)  {sitl:7.1f} s ({cpu['sitl']:.1f})   = {args.steps / sitl:.0f}x real time "
              f"(target >= 300x); sitl/multicopter = {sitl / multi:.2f} (target <= 2.5)")
    if not args.skip_scaling:
        n = args.scaling_steps
        print(f"\nscaling, wall s per 1000 steps (from {n}-step runs, paper-ga):")
        print("| ground agents | UAVs | in-process (kinematic) | sitl |")
        print("|---|---|---|---|")
        for agents, uavs in ((100, 4), (1000, 4), (10000, 4), (100, 16), (100, 64), (100, 256)):
            o = {"steps": n, "ground.n_agents": agents, "uav.n_uavs": uavs, "planner.kind": "paper-ga"}
            kin = f"{timed(o) * 1000 / n:.2f}"
            try:
                sitl = f"{timed({**o, 'uav.mobility': 'multicopter', 'engine': 'sitl'}) * 1000 / n:.2f}"
            except ValueError:  # beyond the sitl engine's MAVLink system ids (bridge.config.SITL_MAX_UAVS)
                sitl = "refused (at most 250 UAVs)"
            print(f"| {agents} | {uavs} | {kin} | {sitl} |", flush=True)
    print(f"\nload average at end: {_load()}")


if __name__ == "__main__":
    main()
