"""Benchmark: the paper's 4-UAV boids scenario in lockstep against the bundled mocks.

Prints the sim-time/wall-time ratio of the sitl run (target: >= 100x real time), the ratio of sitl
to in-process (multicopter path) wall time, and the share of sitl wall time spent in MAVLink
encode/decode on the planner side and in the ground station. Not a test: the machine (2 shared
cores) is noisy; run it alone.

    .venv/bin/python benchmarks/sitl_speed.py [--steps 22000] [--seed 1]
"""

from __future__ import annotations

import argparse
import time

from bridge.config import load_scenario
from bridge.inprocess import run_inprocess
from bridge.sitl.engine import run_sitl


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=22000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scenario", default="scenarios/paper_boids.yaml")
    args = ap.parse_args()
    over = {"seed": args.seed, "steps": args.steps, "uav.mobility": "multicopter", "sitl.mock_base_port": 0,
            "output.plots": False}
    sc = load_scenario(args.scenario, {**over, "engine": "sitl"})
    t0 = time.perf_counter()
    sitl = run_sitl(sc)
    sitl_wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    inproc = run_inprocess(load_scenario(args.scenario, over))
    in_wall = time.perf_counter() - t0
    sim_s = args.steps * sc.dt_s
    codec_s = sitl.extra["codec_s"]
    print(f"steps={args.steps} seed={args.seed} sim={sim_s:.0f} s")
    print(f"sitl lockstep wall={sitl_wall:.1f} s  -> {sim_s / sitl_wall:.0f}x real time (target >= 100x)")
    print(f"in-process multicopter wall={in_wall:.1f} s; sitl/in-process wall ratio={sitl_wall / in_wall:.2f}")
    print(f"MAVLink encode/decode (planners + ground station) {codec_s:.1f} s = {100 * codec_s / sitl_wall:.1f}% of sitl wall")
    same = (sitl.uav_xy == inproc.uav_xy).all()
    print(f"trajectories identical: {bool(same)}")


if __name__ == "__main__":
    main()
