"""A run's output folder: metrics.csv, summary.json, trajectories.npz and the paper's figures."""

from __future__ import annotations

import csv
import json
import os
import platform
from importlib import metadata
from pathlib import Path

import numpy as np

from bridge.config import Scenario, scenario_to_dict
from bridge.run.result import RunResult
from groundsim.metrics import paper_statistics

#: The paper's claims (Leu & Tang, "Discussion of Results"), as (statistic, threshold, scenario model).
PAPER_CLAIMS = {
    "boids": [
        ("frac_one_component", 0.5, "1 component on more than 50% of steps"),
        ("frac_largest_gt_90pct", 0.5, "largest component > 90 most of the time"),
        ("frac_all_in_one_component", 0.4, "all ground agents in one component on more than 40% of steps"),
    ],
    "random_walk": [
        ("frac_components_lt_20", 0.5, "fewer than 20 components on more than 50% of steps"),
        ("frac_largest_gt_70pct", 0.5, "largest component > 70 on more than 50% of steps"),
    ],
}


def package_version() -> str:
    """Installed survnet version (or 'unknown' when run from a bare checkout)."""
    try:
        return metadata.version("survnet")
    except metadata.PackageNotFoundError:
        return "unknown"


def metrics_header(n_uavs: int) -> list[str]:
    """Column names of metrics.csv."""
    return ["step", "components", "largest", "second", "third", "coverage"] + [
        f"speed_gene_uav{i}" for i in range(n_uavs)
    ]


def write_metrics_csv(path: Path, result: RunResult) -> None:
    """One row per step: step, components, top-3 sizes, coverage, each UAV's active speed gene (m/s)."""
    n_uavs = result.uav_speed_gene.shape[1] if result.uav_speed_gene.ndim == 2 else 0
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(metrics_header(n_uavs))
        for t in range(result.steps_done):
            w.writerow(
                [t + 1, int(result.components[t]), int(result.largest[t]), int(result.second[t]),
                 int(result.third[t]), int(result.coverage[t])]
                + [f"{s:.6f}" for s in result.uav_speed_gene[t]]
            )


def claims_report(stats: dict, model: str) -> list[dict]:
    """Each of the paper's claims for this ground model, with this run's value and whether it is met."""
    return [
        {"claim": text, "statistic": key, "threshold": thr, "value": stats.get(key), "met": bool(stats.get(key, 0) > thr)}
        for key, thr, text in PAPER_CLAIMS.get(model, [])
    ]


def diagnostics(result: RunResult, radio_range_m: float) -> dict[str, float]:
    """Why a planner scores what it scores: mean coverage, UAV spread, airborne connectivity.

    ``mean_uav_pair_distance_m`` is over recorded frames; stacked UAVs (small spread) cover about
    one circle's area. ``frac_uav_network_connected``: frames whose UAV-UAV graph is connected.
    """
    out = {"mean_coverage": float(np.mean(result.coverage)) if result.steps_done else 0.0}
    u = result.uav_xy.astype(np.float64)
    if u.ndim == 3 and u.shape[0] and u.shape[1] >= 2:
        d = np.linalg.norm(u[:, :, None, :] - u[:, None, :, :], axis=3)
        iu = np.triu_indices(u.shape[1], 1)
        out["mean_uav_pair_distance_m"] = float(d[:, iu[0], iu[1]].mean())
        linked = d <= radio_range_m
        # Connected iff the transitive closure from UAV 0 reaches everyone (U is small).
        reach = linked[:, 0, :].copy()
        for _ in range(u.shape[1]):
            reach = (reach[:, :, None] & linked).any(axis=1) | reach
        out["frac_uav_network_connected"] = float(reach.all(axis=1).mean())
    return out


def build_summary(scenario: Scenario, result: RunResult, steps_requested: int, extra: dict | None = None) -> dict:
    """The contents of summary.json."""
    stats = paper_statistics(result.components, result.largest, scenario.ground.n_agents)
    return {
        "survnet_version": package_version(),
        "python": platform.python_version(),
        "seed": scenario.seed,
        "engine": scenario.engine,
        "planner": scenario.planner.kind,
        "steps_requested": steps_requested,
        "steps_done": result.steps_done,
        "partial": bool(result.partial),
        "wall_time_s": round(result.wall_time_s, 3),
        "steps_per_s": round(result.steps_done / result.wall_time_s, 1) if result.wall_time_s > 0 else None,
        "statistics": stats,
        "paper_claims": claims_report(stats, scenario.ground.model),
        "diagnostics": diagnostics(result, scenario.uav.radio_range_m),
        "scenario": scenario_to_dict(scenario),
        **(extra or {}),
    }


def write_outputs(out_dir: Path, scenario: Scenario, result: RunResult, steps_requested: int,
                  extra: dict | None = None) -> dict:
    """Write every output file of a run into ``out_dir`` (created if needed). Returns the summary."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_metrics_csv(out_dir / "metrics.csv", result)
    np.savez_compressed(
        out_dir / "trajectories.npz",
        ground_xy=result.ground_xy.astype(np.float32),
        uav_xy=result.uav_xy.astype(np.float32),
        step=result.record_steps.astype(np.int64),
        record_stride=np.int64(scenario.output.record_stride),
        radio_range_m=np.float64(scenario.uav.radio_range_m),
        ground_link_range_m=np.float64(scenario.network.ground_link_range_m),
        field_size_m=np.float64(scenario.field_size_m),
    )
    summary = build_summary(scenario, result, steps_requested, extra)
    figures: list[str] = []
    if scenario.output.plots and result.steps_done > 0:
        from bridge import plots  # matplotlib import is slow: only when figures are wanted

        figures = plots.write_figures(out_dir, scenario, result)
    summary["figures"] = figures
    tmp = out_dir / "summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2, sort_keys=False) + "\n")
    os.replace(tmp, out_dir / "summary.json")
    return summary
