"""Benchmark: the paper's 4-UAV boids scenario in lockstep against the bundled mocks.

Prints the sitl wall time and sim-time/wall-time ratio (target: >= 100x real time), the ratio of
sitl to in-process wall time (in-process with ``uav.mobility: multicopter``, the same vehicle and
observation path called directly), the share of sitl wall time spent in MAVLink encode/decode on
the bridge side (planners' three links, ground station; the mock's own codec is not counted), and
the machine's load average at start and end. Not a test: the machine (2 shared cores) is noisy;
read the figures with the load averages next to them.

    .venv/bin/python benchmarks/sitl_speed.py [--steps 22000] [--seed 1] [--skip-inprocess]
"""

from __future__ import annotations

import argparse
import os
import time

from bridge.config import load_scenario
from bridge.inprocess.engine import run_inprocess
from bridge.sitl.engine import run_sitl


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=22000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scenario", default="scenarios/paper_boids.yaml")
    ap.add_argument("--skip-inprocess", action="store_true", help="only the sitl run")
    args = ap.parse_args()
    load0 = _load()
    over = {"seed": args.seed, "steps": args.steps, "uav.mobility": "multicopter", "sitl.mock_base_port": 0,
            "output.plots": False}
    sc = load_scenario(args.scenario, {**over, "engine": "sitl"})
    t0 = time.perf_counter()
    sitl = run_sitl(sc)
    sitl_wall = time.perf_counter() - t0
    sim_s = args.steps * sc.dt_s
    codec_s = sitl.extra["codec_s"]
    print(f"cpus={os.cpu_count()} load average at start (1/5/15 min): {load0}")
    print(f"steps={args.steps} seed={args.seed} sim={sim_s:.0f} s")
    print(f"sitl lockstep wall={sitl_wall:.1f} s -> {sim_s / sitl_wall:.0f}x real time (target >= 100x)")
    print(f"MAVLink encode/decode (bridge side: planners' links + ground station) {codec_s:.1f} s "
          f"= {100 * codec_s / sitl_wall:.1f}% of sitl wall")
    if not args.skip_inprocess:
        t0 = time.perf_counter()
        inproc = run_inprocess(load_scenario(args.scenario, over))
        in_wall = time.perf_counter() - t0
        print(f"in-process multicopter wall={in_wall:.1f} s; sitl/in-process wall ratio={sitl_wall / in_wall:.2f}")
        same = (sitl.uav_xy == inproc.uav_xy).all()
        print(f"trajectories identical: {bool(same)}")
    print(f"load average at end (1/5/15 min): {_load()}")


if __name__ == "__main__":
    main()
