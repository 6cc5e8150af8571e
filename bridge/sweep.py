"""``survnet sweep``: a grid of scenarios x planners x config values x seeds, one run folder each.

Writes ``sweep.csv`` (one row per run, the paper's statistics), ``sweep.md`` (mean and standard
deviation per cell over seeds), so a table in docs/RESULTS.md is a copy of a file, not a retyping,
and ``sweep.png`` (the same as bar charts).
"""

from __future__ import annotations

import csv
import itertools
import json
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bridge.config import ConfigError, load_scenario

STAT_KEYS = (
    "frac_one_component", "frac_largest_gt_90pct", "frac_all_in_one_component",
    "frac_components_lt_20", "frac_largest_gt_70pct", "median_components", "mean_largest",
    "mean_coverage", "mean_uav_pair_distance_m",
)


@dataclass(frozen=True)
class SweepJob:
    """One run of a sweep: scenario file, overrides (including seed) and its output folder."""

    scenario_path: str
    overrides: tuple[tuple[str, object], ...]
    out_dir: str

    @property
    def label(self) -> dict:
        """The cell this job belongs to (everything but the seed)."""
        details = {"seed", "steps", "output.plots", "sitl.mock_base_port"}
        return {"scenario": Path(self.scenario_path).stem} | {k: v for k, v in self.overrides if k not in details}


def parse_seeds(text: str) -> list[int]:
    """``"1-5"`` -> [1..5]; ``"1,4,9"`` -> [1, 4, 9]; ranges and lists may mix."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if "-" in part:
            lo, hi = part.split("-", 1)
            seeds.extend(range(int(lo), int(hi) + 1))
        elif part:
            seeds.append(int(part))
    return seeds


def parse_grid(items: list[str]) -> list[tuple[str, list]]:
    """``["ground.neighbourhood=vision,global"]`` -> [("ground.neighbourhood", ["vision", "global"])]."""
    import yaml

    grid = []
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--grid {item!r}: expected KEY=V1,V2,...")
        key, _, values = item.partition("=")
        grid.append((key.strip(), [yaml.safe_load(v) for v in values.split(",")]))
    return grid


def plan_jobs(scenarios: list[str], planners: list[str], grid: list[tuple[str, list]], seeds: list[int],
              steps: int | None, out_root: Path) -> list[SweepJob]:
    """Every combination, validated up front so a typo fails before any run starts."""
    jobs = []
    keys = [k for k, _ in grid]
    for scenario in scenarios:
        for planner in planners:
            for values in itertools.product(*[v for _, v in grid]):
                for seed in seeds:
                    overrides = [("planner.kind", planner), *zip(keys, values), ("seed", seed)]
                    if steps is not None:
                        overrides.append(("steps", steps))
                    overrides.append(("output.plots", False))
                    resolved = load_scenario(scenario, dict(overrides))  # raises ConfigError naming file and key
                    if resolved.engine == "sitl":
                        if resolved.sitl.autopilots:
                            raise ConfigError(f"{scenario}: sitl.autopilots: a sweep starts its own bundled mocks; "
                                              "fly external autopilots with `survnet run`")
                        # Parallel runs must not share the bundled mocks' fixed ports.
                        overrides.insert(-1, ("sitl.mock_base_port", 0))
                    name = "-".join([Path(scenario).stem, planner, *[f"{k.split('.')[-1]}={v}" for k, v in zip(keys, values)], f"seed{seed}"])
                    jobs.append(SweepJob(scenario, tuple(overrides), str(out_root / name)))
    return jobs


def run_job(job: SweepJob) -> dict:
    """Run one job in this process (either engine) and write its folder; returns its summary row."""
    from bridge.engines import run_scenario
    from bridge.outputs import write_outputs

    scenario = load_scenario(job.scenario_path, dict(job.overrides))
    result = run_scenario(scenario, out_dir=Path(job.out_dir))
    extra = {"sitl": result.extra} if scenario.engine == "sitl" else (result.extra or None)
    summary = write_outputs(Path(job.out_dir), scenario, result, scenario.steps, extra)
    return {**job.label, "seed": scenario.seed, "steps": result.steps_done, "partial": result.partial,
            "wall_time_s": round(result.wall_time_s, 2),
            **{k: summary["statistics"].get(k, summary["diagnostics"].get(k)) for k in STAT_KEYS},
            "out_dir": job.out_dir}


def aggregate(rows: list[dict]) -> list[dict]:
    """Mean and standard deviation of each statistic per cell (all keys but seed and run details)."""
    skip = {"seed", "steps", "partial", "wall_time_s", "out_dir", *STAT_KEYS}
    cells: dict[tuple, list[dict]] = {}
    for row in rows:
        cells.setdefault(tuple((k, row[k]) for k in row if k not in skip), []).append(row)
    table = []
    for cell, members in cells.items():
        entry = dict(cell) | {"n_seeds": len(members)}
        for k in STAT_KEYS:
            vals = np.array([m[k] for m in members if m[k] is not None], dtype=float)
            entry[k] = (float(vals.mean()), float(vals.std(ddof=1)) if len(vals) > 1 else 0.0)
        table.append(entry)
    return table


def markdown_table(table: list[dict]) -> str:
    """The aggregate as a Markdown table: mean ± sd over seeds."""
    if not table:
        return ""
    cell_keys = [k for k in table[0] if k not in STAT_KEYS and k != "n_seeds"]
    head = cell_keys + ["seeds"] + list(STAT_KEYS)
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in table:
        stats = [f"{e[k][0]:.3f} ± {e[k][1]:.3f}" for k in STAT_KEYS]
        lines.append("| " + " | ".join([str(e[k]) for k in cell_keys] + [str(e["n_seeds"])] + stats) + " |")
    return "\n".join(lines) + "\n"


def run_sweep(jobs: list[SweepJob], out_root: Path, workers: int, quiet: bool = False) -> list[dict]:
    """Run jobs (``workers`` processes), showing progress; write sweep.csv, sweep.json and sweep.md."""
    from tqdm import tqdm

    out_root.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    bar = tqdm(total=len(jobs), unit="run", desc="sweep", disable=quiet)
    try:
        if workers <= 1:
            for job in jobs:
                rows.append(run_job(job))
                bar.update(1)
        else:
            with ProcessPoolExecutor(max_workers=workers) as pool:
                futures = [pool.submit(run_job, j) for j in jobs]
                for fut in as_completed(futures):
                    rows.append(fut.result())
                    bar.update(1)
    finally:
        bar.close()
        _write_tables(out_root, rows)
    return rows


def _write_tables(out_root: Path, rows: list[dict]) -> None:
    rows = sorted(rows, key=lambda r: r["out_dir"])
    if rows:
        with open(out_root / "sweep.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]), lineterminator="\n")
            w.writeheader()
            w.writerows(rows)
    table = aggregate(rows)
    (out_root / "sweep.json").write_text(json.dumps(table, indent=2) + "\n")
    (out_root / "sweep.md").write_text(markdown_table(table))
    if table:
        from bridge import plots

        plots.write_sweep_figure(out_root / "sweep.png", table, STAT_KEYS)


def default_workers() -> int:
    """One worker per available core."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
