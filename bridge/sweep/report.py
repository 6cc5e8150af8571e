"""A sweep's tables, rebuilt from its complete run folders: sweep.csv, sweep.json, sweep.md, figures.

sweep.csv and the statistics are functions of the runs' results only (no wall times, no absolute
paths), so the same sweep gives the same files however many workers ran it. Failed and not-run
runs are listed in sweep.md and sweep.json.
"""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

from bridge.sweep.plan import STAT_KEYS, SweepJob
from bridge.sweep.stats import DIRECTION, CellStat, cell_table, paired_differences


def _fmt(x: float | None) -> str:
    return "—" if x is None else f"{x:.3f}"


def _cells_md(table: list[dict], cell_keys: list[str]) -> list[str]:
    head = cell_keys + ["seeds"] + list(STAT_KEYS)
    lines = ["## Mean ± sd over seeds", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in table:
        stats = [f"{e[k].mean:.3f} ± {e[k].sd:.3f}" if e[k] else "—" for k in STAT_KEYS]
        lines.append("| " + " | ".join([str(e[k]) for k in cell_keys] + [str(e["n_seeds"])] + stats) + " |")
    return lines


def _stat_md(table: list[dict], cell_keys: list[str], stat: str) -> list[str]:
    head = cell_keys + ["seeds", "mean", "median", "95% CI of mean", "best (seed)", "median seed"]
    lines = [f"### {stat}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in table:
        s: CellStat | None = e[stat]
        if s is None:
            continue
        best = "—" if s.best_seed is None else f"{s.best:.3f} ({s.best_seed})"
        lines.append("| " + " | ".join([str(e[k]) for k in cell_keys] + [
            str(s.n), _fmt(s.mean), _fmt(s.median), f"[{s.ci[0]:.3f}, {s.ci[1]:.3f}]", best, str(s.median_seed)]) + " |")
    return lines + [""]


def _paired_md(diffs) -> list[str]:
    if not diffs:
        return []
    ctx_keys = [k for k, _ in diffs[0].context]
    head = ctx_keys + ["a − b", "statistic", "pairs", "mean difference", "95% CI", "a better on"]
    lines = ["## Paired differences between planners (same seeds)", "",
             "Difference of each statistic seed by seed; the interval is a 95% bootstrap of the mean difference. "
             "An interval excluding 0 says the planners differ on these seeds.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for d in diffs:
        better = f"{d.a_better}/{d.n}" if DIRECTION.get(d.stat) else "—"
        lines.append("| " + " | ".join([str(v) for _, v in d.context] + [
            f"{d.a} − {d.b}", d.stat, str(d.n), _fmt(d.mean), f"[{d.ci[0]:.3f}, {d.ci[1]:.3f}]", better]) + " |")
    return lines + [""]


def markdown(jobs: list[SweepJob], result, table: list[dict], diffs, cell_keys: list[str]) -> str:
    """The whole sweep.md."""
    lines = [f"# Sweep: {len(jobs)} runs, {len(result.rows)} complete, {len(result.failed)} failed, "
             f"{len(result.missing)} not run", ""]
    if table:
        lines += _cells_md(table, cell_keys) + ["", "## Per statistic over seeds", "",
                                                "Best: the seed a paper reporting only its best run would show; "
                                                "median seed: the run closest to the median.", ""]
        for stat in STAT_KEYS:
            lines += _stat_md(table, cell_keys, stat)
    lines += _paired_md(diffs)
    if result.failed:
        lines += ["## Failed runs", ""] + [f"- `{f['run_dir']}` (seed {f['seed']}): {f['error']}" for f in result.failed] + [""]
    if result.missing:
        lines += ["## Not run", "", f"{len(result.missing)} runs were not run (interrupted); "
                  "the same command again runs only these.", ""]
    return "\n".join(lines).rstrip("\n") + "\n"


def _plain(x):
    if dataclasses.is_dataclass(x):
        return {k: _plain(v) for k, v in dataclasses.asdict(x).items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    return x


def write_tables(out_root: Path, jobs: list[SweepJob], result) -> None:
    """Write sweep.csv, sweep.json, sweep.md and the figures from ``result`` (a SweepResult)."""
    cell_keys = [k for k, _ in jobs[0].label] if jobs else []
    fields = cell_keys + ["seed", "steps", *STAT_KEYS, "run_dir", "run_id"]
    with open(out_root / "sweep.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, lineterminator="\n")
        w.writeheader()
        w.writerows(result.rows)
    table = cell_table(result.rows, cell_keys, STAT_KEYS)
    diffs = paired_differences(result.rows, cell_keys, STAT_KEYS)
    doc = {"cells": table, "paired_differences": diffs,
           "failed": result.failed, "not_run": result.missing}
    (out_root / "sweep.json").write_text(json.dumps(_plain(doc), indent=2) + "\n")
    (out_root / "sweep.md").write_text(markdown(jobs, result, table, diffs, cell_keys))
    if result.rows:
        from bridge.sweep import figures as sweep_plots  # noqa: PLC0415 - matplotlib (about 0.4 s) only when there is a plot

        sweep_plots.write_box_plots(out_root / "sweep.png", result.rows, cell_keys, STAT_KEYS)
        grid_keys = cell_keys[2:]  # after scenario and planner.kind
        for key in grid_keys:
            if all(isinstance(r[key], (int, float)) and not isinstance(r[key], bool) for r in result.rows):
                sweep_plots.write_parameter_plot(out_root / f"sweep_{key}.png", table, cell_keys, key, STAT_KEYS)
