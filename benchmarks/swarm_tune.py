"""swarm-ga tuning on the tuning seeds (1-20 only): one run at a time, one CSV row per run (resumes).

    python benchmarks/swarm_tune.py --out tune2.csv --seeds 1-8 --steps 8000 --scenario boids --link 30 \
        --tag split --set planner.swarm.search.w_split=5

Besides the study's statistics it records ``frac_uav_split``: the share of recorded frames (every
10th step) in which the UAVs form more than one radio component (UAV-UAV links within R), i.e. the
groups that cannot share a picture.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bridge.config import load_scenario, parse_value  # noqa: E402
from bridge.inprocess.engine import run_inprocess  # noqa: E402
from groundsim.layout_eval import uav_components  # noqa: E402

sys.path.insert(0, str(ROOT / "benchmarks"))
from planner_study import SCENARIOS, results_csv  # noqa: E402
from planner_study import _seeds as study_seeds  # noqa: E402

FIELDS = ["tag", "scenario", "link_m", "planner", "seed", "steps", "mean_largest", "frac_largest_gt_90",
          "frac_uav_split", "wall_s", "sets"]


def _seeds(text: str) -> list[int]:
    out = study_seeds(text)
    if max(out) >= 100:
        raise SystemExit("seeds >= 100 are held out: tune on 1-20 only")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--seeds", default="1-5")
    ap.add_argument("--steps", type=int, default=8000)
    ap.add_argument("--scenario", default="boids")
    ap.add_argument("--link", type=float, default=30.0)
    ap.add_argument("--planner", default="swarm-ga")
    ap.add_argument("--tag", default="base")
    ap.add_argument("--set", action="append", default=[])
    a = ap.parse_args()
    key_of = lambda r: (r["tag"], r["scenario"], float(r["link_m"]), r["planner"], int(r["seed"]),  # noqa: E731
                        int(r["steps"]))
    with results_csv(Path(a.out), FIELDS, key_of) as (done, w, f):
        for seed in _seeds(a.seeds):
            if (a.tag, a.scenario, a.link, a.planner, seed, a.steps) in done:
                continue
            over = {"planner.kind": a.planner, "seed": seed, "steps": a.steps, "network.ground_link_range_m": a.link,
                    "output.plots": False, "output.record_stride": 10}
            for kv in a.set:
                k, _, v = kv.partition("=")
                over[k] = parse_value(v)  # as `survnet run --set` reads it
            sc = load_scenario(ROOT / SCENARIOS[a.scenario], over)
            t0 = time.perf_counter()
            r = run_inprocess(sc)
            wall = time.perf_counter() - t0
            u = r.uav_xy.astype(np.float64)
            split = uav_components(u, float(sc.uav.radio_range_m), np.arange(u.shape[1], dtype=np.int64)) > 1
            n = sc.ground.n_agents
            row = {"tag": a.tag, "scenario": a.scenario, "link_m": a.link, "planner": a.planner, "seed": seed,
                   "steps": a.steps, "mean_largest": f"{np.mean(r.largest):.4f}",
                   "frac_largest_gt_90": f"{np.mean(r.largest > 0.9 * n):.4f}", "frac_uav_split": f"{split.mean():.3f}",
                   "wall_s": f"{wall:.1f}", "sets": ";".join(a.set)}
            w.writerow(row)
            f.flush()
            print(a.tag, a.scenario, a.link, seed, row["mean_largest"], row["frac_largest_gt_90"], row["frac_uav_split"],
                  row["wall_s"], flush=True)


if __name__ == "__main__":
    main()
