"""Issue 22's item 7: does the network survive an operation that could be flown? (docs/RESULTS.md)

4 UAVs to keep on station, 25-minute endurance, a 10-minute turnaround, K spares at the base, both
paper scenarios at L = 30, 22000 steps in process, seeds that played no part in tuning (101-110;
tuning used 1-20). Each cell is one (scenario, condition, planner, seed) run; conditions:

* ``free``: no endurance (the paper's fleet), swarm-ga's own unconstrained score;
* ``K0``, ``K2``, ``K4``, ``K6``: the operation in still air with K spares;
* ``K<k>-wind-loss``: the same at K = k, multicopter mobility (the wind needs it), 8 m/s from the
  north (ArduPilot SITL's SIM_WIND_* model with its height profile, see docs/MODEL.md) and one UAV
  lost at step 11000; ``K<k>-multicopter``: the same K and mobility in still air, its baseline.

Planners: ``static`` (with relief), ``swarm-ga`` (no ground relay), ``swarm-ga+mesh`` (the costed
ground relay, bridge/models/mesh.py) and ``oracle`` (the labelled centralized upper bound; in the
wind conditions it plans on the truth as ever and the mock's physics flies it).

Run (one CSV row per run, appended; rows already present are skipped, so it resumes; two processes
on disjoint seeds use two cores):

    python benchmarks/operations_study.py run --out docs/results/operations_study.csv --seeds 101-110 \
        --conditions free,K4,K6,K2,K0

Report (markdown tables: means over the seeds):

    python benchmarks/operations_study.py report docs/results/operations_study*.csv
"""

from __future__ import annotations

import csv
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import planner_study  # noqa: E402

from bridge.config import load_scenario  # noqa: E402
from bridge.engines import run_scenario  # noqa: E402

LINK_M = 30.0
STEPS = 22000
LOSS_STEP = 11000
OPERATION = {"uav.endurance_min": 25, "uav.turnaround_min": 10}
PLANNERS = {"static": {"planner.kind": "static"}, "swarm-ga": {"planner.kind": "swarm-ga"},
            "swarm-ga+mesh": {"planner.kind": "swarm-ga", "sitl.radio.ground_relay": True},
            "oracle": {"planner.kind": "oracle"}}
FIELDS = ["scenario", "condition", "planner", "seed", "steps", "mean_largest", "frac_largest_gt_90",
          "frac_on_station_ge4", "mean_on_station", "handovers", "landings", "uavs_lost", "energy_wh",
          "min_landing_battery_pct", "wall_s"]


def condition_sets(cond: str) -> dict:
    """The scenario keys of a condition name (module doc)."""
    if cond == "free":
        return {}
    k, _, rest = cond[1:].partition("-")
    sets = {**OPERATION, "uav.spares": int(k)}
    if rest in ("wind-loss", "multicopter"):
        sets["uav.mobility"] = "multicopter"
    if rest == "wind-loss":
        sets.update({"world.wind_m_s": 8.0, "world.wind_dir_deg": 0.0, "faults.uav_loss": [LOSS_STEP]})
    elif rest not in ("", "multicopter"):
        raise SystemExit(f"operations_study: unknown condition {cond!r}")
    return sets


def run_one(scenario: str, cond: str, planner: str, seed: int, steps: int) -> dict:
    """One run's row: connectivity (largest > 90 means > 0.9 N) and the operation's figures."""
    over = {"seed": seed, "steps": steps, "network.ground_link_range_m": LINK_M,
            "output.plots": False, "output.record_stride": steps,
            **PLANNERS[planner], **condition_sets(cond)}
    sc = load_scenario(planner_study.ROOT / planner_study.SCENARIOS[scenario], over)
    t0 = time.perf_counter()
    r = run_scenario(sc)
    if r.partial:
        raise SystemExit(f"operations_study: {scenario} {cond} {planner} seed {seed}: partial run: {r.extra}")
    n = sc.ground.n_agents
    row = {"mean_largest": float(np.mean(r.largest)), "frac_largest_gt_90": float(np.mean(r.largest > 0.9 * n))}
    on = r.metrics.get("on_station")
    ops = r.extra.get("operations", {})
    row["frac_on_station_ge4"] = float(np.mean(on >= sc.uav.n_uavs)) if on is not None else 1.0
    row["mean_on_station"] = float(np.mean(on)) if on is not None else float(sc.uav.n_uavs)
    for k in ("handovers", "landings", "uavs_lost", "energy_wh", "min_landing_battery_pct"):
        row[k] = ops.get(k, "")
    row["wall_s"] = time.perf_counter() - t0
    return row


def cmd_run(a) -> None:
    key_of = lambda r: (r["scenario"], r["condition"], r["planner"], int(r["seed"]), int(r["steps"]))  # noqa: E731
    with planner_study.results_csv(Path(a.out), FIELDS, key_of) as (done, w, f):
        for seed in planner_study._seeds(a.seeds):
            for scen in a.scenarios.split(","):
                for cond in a.conditions.split(","):
                    for pl in a.planners.split(","):
                        if (scen, cond, pl, seed, a.steps) in done:
                            continue
                        row = run_one(scen, cond, pl, seed, a.steps)
                        w.writerow({"scenario": scen, "condition": cond, "planner": pl, "seed": seed, "steps": a.steps,
                                    **{k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()}})
                        f.flush()
                        print(scen, cond, pl, seed, f"{row['mean_largest']:.2f}",
                              f"on>=4 {row['frac_on_station_ge4']:.3f}", f"{row['wall_s']:.1f}s", flush=True)


def _num(v: str) -> float:
    return float(v) if v not in ("", None) else float("nan")


def cmd_report(a) -> None:
    rows = []
    for p in a.csv:
        with open(p) as f:
            rows += list(csv.DictReader(f))
    cells: dict = {}
    for r in rows:
        cells.setdefault((r["scenario"], r["condition"], r["planner"]), []).append(r)
    free = {(s, p): np.mean([_num(r["mean_largest"]) for r in rs]) for (s, c, p), rs in cells.items() if c == "free"}
    print("| scenario | condition | planner | seeds | mean largest | P(largest > 90) | on station >= 4 | "
          "mean on station | handovers | lowest landing % | energy Wh | of own free |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    order = {c: i for i, c in enumerate(["free", "K0", "K2", "K4", "K6"])}
    for (s, c, p), rs in sorted(cells.items(), key=lambda kv: (kv[0][0], order.get(kv[0][1], 9), kv[0][1],
                                                               list(PLANNERS).index(kv[0][2]))):
        def m(k, rs=rs):
            return np.mean([_num(r[k]) for r in rs])
        low = np.nanmin([_num(r["min_landing_battery_pct"]) for r in rs]) if c != "free" else float("nan")
        own = m("mean_largest") / free[(s, p)] if (s, p) in free and c != "free" else float("nan")
        print(f"| {s} | {c} | {p} | {len(rs)} | {m('mean_largest'):.1f} | {m('frac_largest_gt_90'):.3f} | "
              f"{m('frac_on_station_ge4'):.3f} | {m('mean_on_station'):.2f} | {m('handovers'):.1f} | {low:.1f} | "
              f"{m('energy_wh'):.0f} | {own:.3f} |".replace("nan", "-"))


def main() -> None:
    planner_study.run_report_cli(__doc__, cmd_run, cmd_report, {
        "seeds": "101-110", "scenarios": "boids,random_walk", "conditions": "free,K4,K6,K2,K0",
        "planners": ",".join(PLANNERS), "steps": STEPS})


if __name__ == "__main__":
    main()
