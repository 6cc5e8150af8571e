"""Benchmark of the numeric core: prints wall times, never asserts.

    .venv/bin/python benchmarks/bench_core.py [--full-steps 22000] [--repeat 3]

Figures (best of --repeat, after a warm-up that compiles the numba kernels):
* ground sim: ms per 1000 steps, 100 agents (vision and global readings), and steps/s at 10,000;
* GA: ms per 1000 steps for one UAV's real-time GA (population 50) in a 100-agent world;
* metrics: ms per 1000 steps (components + top-3 + coverage, 100 agents, 4 UAVs);
* a whole run: the 22000-step, 4-UAV, GA-on paper boids scenario, metrics every step, with a
  breakdown of where the time goes (cProfile of a shorter run, by component).
Machines here are shared: run it twice and read the spread, or compare ratios.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_engines import count  # noqa: E402

from bridge.config import load_scenario  # noqa: E402
from bridge.inprocess.engine import run_inprocess  # noqa: E402
from bridge.run.geometry import initial_uav_positions  # noqa: E402
from groundsim import boids  # noqa: E402
from groundsim.metrics import step_metrics  # noqa: E402
from groundsim.telemetry import agents_in_range  # noqa: E402
from planner import GAParams, RealTimeGA  # noqa: E402
from planner.types import make_local_view, make_observation  # noqa: E402

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "paper_boids.yaml"


def best_of(fn, repeat: int) -> float:
    """Best wall time of ``repeat`` calls, seconds."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def bench_ground(n: int, steps: int, neighbourhood: str, repeat: int) -> float:
    params = boids.GroundParams(n_agents=n, neighbourhood=neighbourhood)

    def go():
        rng = np.random.default_rng(0)
        s = boids.initial_state(params, rng)
        for _ in range(steps):
            s = boids.step(s, params, rng)

    go()
    return best_of(go, repeat)


def bench_ga(steps: int, repeat: int) -> float:
    gp = boids.GroundParams()
    rng = np.random.default_rng(0)
    ground = boids.initial_state(gp, rng)
    frames = []
    for _ in range(steps):
        ground = boids.step(ground, gp, rng)
        frames.append(ground)
    uav = initial_uav_positions(4, 300.0, 1000.0)

    def go():
        planner = RealTimeGA(GAParams(), np.random.default_rng(1))
        for t, g in enumerate(frames):
            heard = agents_in_range(g.position_m, uav[0], 300.0)
            view = make_local_view(0, t, t, uav[0], np.zeros(2), g.position_m[heard], g.velocity_m_s[heard],
                                   heard, 300.0, 1000.0, 1.0)
            planner.decide(make_observation(view, []))

    go()
    return best_of(go, repeat)


def bench_metrics(steps: int, repeat: int) -> float:
    rng = np.random.default_rng(0)
    g = rng.uniform(0, 1000, size=(100, 2))
    u = initial_uav_positions(4, 300.0, 1000.0)

    def go():
        for _ in range(steps):
            step_metrics(g, u, 30.0, 300.0)

    go()
    return best_of(go, repeat)


def profile_breakdown(steps: int) -> list[tuple[str, float]]:
    """Share of a run's time per component, from cProfile cumulative times."""
    scenario = load_scenario(SCENARIO, {"steps": steps})
    prof = cProfile.Profile()
    prof.enable()
    run_inprocess(scenario)
    prof.disable()
    stats = pstats.Stats(prof)
    total = sum(v[2] for v in stats.stats.values())  # total internal time
    groups = {
        "planner GA (decide)": ("realtime_ga.py", "decide"),
        "ground sim (boids.step)": ("boids.py", "step"),
        "metrics (step_metrics)": ("metrics.py", "step_metrics"),
        "observations (make_observation)": ("types.py", "make_observation"),
        "local views (make_local_views)": ("types.py", "make_local_views"),
        "radio (PayloadRadio.exchange)": ("picture_radio.py", "exchange"),
        "range filter (hearing)": ("telemetry.py", "hearing"),
    }
    out = []
    for label, (file, func) in groups.items():
        cum = sum(v[3] for k, v in stats.stats.items() if k[0].endswith(file) and k[2] == func)
        out.append((label, cum / total if total else 0.0))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--full-steps", type=count, default=22000)
    ap.add_argument("--repeat", type=count, default=3)
    args = ap.parse_args()
    print(f"# survnet core benchmark  (python {sys.version.split()[0]}, numpy {np.__version__}, "
          f"cores {os.cpu_count()}, load {os.getloadavg()[0]:.2f})")
    for nb in ("vision", "global"):
        t = bench_ground(100, 1000, nb, args.repeat)
        print(f"ground sim, 100 agents, {nb:6s}: {1000 * t:8.1f} ms / 1000 steps")
    t = bench_ground(10_000, 20, "vision", args.repeat)
    print(f"ground sim, 10,000 agents, vision: {20 / t:8.1f} steps/s   (target >= 20)")
    t = bench_ga(1000, args.repeat)
    print(f"real-time GA, one UAV, pop 50:   {1000 * t:8.1f} ms / 1000 steps")
    t = bench_metrics(1000, args.repeat)
    print(f"metrics, 100 agents, 4 UAVs:     {1000 * t:8.1f} ms / 1000 steps")
    scenario = load_scenario(SCENARIO, {"steps": args.full_steps})
    run_inprocess(load_scenario(SCENARIO, {"steps": 50}))  # warm-up
    t = time.perf_counter()
    result = run_inprocess(scenario)
    wall = time.perf_counter() - t
    print(f"whole run, {args.full_steps} steps, 4 UAVs, paper-ga, metrics every step: {wall:6.1f} s "
          f"({result.steps_done / wall:.0f} steps/s; target <= 20 s for 22000)")
    print("where the time goes (cProfile of a 2000-step run; profiling inflates Python overhead):")
    for label, share in profile_breakdown(2000):
        print(f"  {label:32s} {100 * share:5.1f} %")


if __name__ == "__main__":
    main()
