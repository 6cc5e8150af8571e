"""Statistics over seeds for a sweep: per-cell summaries and paired planner differences.

Every interval is a 95% percentile bootstrap of the mean over seeds, drawn from a fixed random
stream, so the same runs give the same sweep.md byte for byte.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 20240  # fixed: intervals are a function of the values alone
CONFIDENCE = 0.95

#: +1: larger is better, -1: smaller is better, 0: neither (a diagnostic). Picks each cell's best seed.
DIRECTION = {
    "frac_one_component": 1, "frac_largest_gt_90pct": 1, "frac_all_in_one_component": 1,
    "frac_components_lt_20": 1, "frac_largest_gt_70pct": 1, "median_components": -1,
    "mean_largest": 1, "mean_coverage": 1, "mean_uav_pair_distance_m": 0,
}


def bootstrap_ci(values: np.ndarray) -> tuple[float, float]:
    """95% percentile bootstrap interval of the mean of ``values`` (one value: a zero-width interval)."""
    values = np.asarray(values, dtype=float)
    if len(values) == 1:
        return float(values[0]), float(values[0])
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    means = values[rng.integers(0, len(values), size=(BOOTSTRAP_RESAMPLES, len(values)))].mean(axis=1)
    tail = 100 * (1 - CONFIDENCE) / 2
    lo, hi = np.percentile(means, [tail, 100 - tail])
    return float(lo), float(hi)


@dataclass(frozen=True)
class CellStat:
    """One statistic of one cell over its seeds."""

    n: int
    mean: float
    sd: float  # sample standard deviation (ddof 1; 0 for one seed)
    median: float
    ci: tuple[float, float]  # 95% bootstrap interval of the mean
    best_seed: int | None  # the seed a paper reporting only its best run would show (None: no direction)
    best: float | None
    median_seed: int  # the seed whose value is closest to the median (lower seed on ties)


def summarize(seeds: list[int], values: list[float], direction: int) -> CellStat:
    """Summary of one statistic over seeds; ``direction`` as in :data:`DIRECTION`."""
    v = np.asarray(values, dtype=float)
    s = np.asarray(seeds)
    order = np.argsort(s, kind="stable")  # ties and resamples depend on seeds, not on arrival order
    v, s = v[order], s[order]
    median = float(np.median(v))
    median_seed = int(s[np.lexsort((s, np.abs(v - median)))[0]])
    best_seed = best = None
    if direction:
        k = np.lexsort((s, -direction * v))[0]
        best_seed, best = int(s[k]), float(v[k])
    return CellStat(len(v), float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0, median,
                    bootstrap_ci(v), best_seed, best, median_seed)


def cell_key(row: dict, cell_keys: list[str]) -> tuple:
    """The cell a sweep.csv row belongs to."""
    return tuple(row[k] for k in cell_keys)


def cell_table(rows: list[dict], cell_keys: list[str], stat_keys: tuple[str, ...]) -> list[dict]:
    """Per cell (in first-seen order): its key values, ``n_seeds`` and a :class:`CellStat` per statistic."""
    cells: dict[tuple, list[dict]] = {}
    for row in rows:
        cells.setdefault(cell_key(row, cell_keys), []).append(row)
    table = []
    for key, members in cells.items():
        entry = dict(zip(cell_keys, key)) | {"n_seeds": len(members)}
        for stat in stat_keys:
            have = [m for m in members if m[stat] is not None]
            entry[stat] = summarize([m["seed"] for m in have], [m[stat] for m in have], DIRECTION.get(stat, 0)) if have else None
        table.append(entry)
    return table


@dataclass(frozen=True)
class PairedDiff:
    """Planner a minus planner b on the seeds both ran, in one context (scenario and grid values)."""

    context: tuple[tuple[str, object], ...]
    a: str
    b: str
    stat: str
    n: int
    mean: float
    ci: tuple[float, float]  # 95% bootstrap interval of the mean difference
    a_better: int  # seeds on which a beats b (by the statistic's direction; 0 if it has none)


def paired_differences(rows: list[dict], cell_keys: list[str], stat_keys: tuple[str, ...],
                       planner_key: str = "planner.kind") -> list[PairedDiff]:
    """Every pair of planners (in sweep order) compared seed by seed within each context."""
    context_keys = [k for k in cell_keys if k != planner_key]
    by_context: dict[tuple, dict[str, dict[int, dict]]] = {}
    for row in rows:
        ctx = tuple((k, row[k]) for k in context_keys)
        by_context.setdefault(ctx, {}).setdefault(row[planner_key], {})[row["seed"]] = row
    out = []
    for ctx, planners in by_context.items():
        for a, b in itertools.combinations(list(planners), 2):
            for stat in stat_keys:
                seeds = sorted(s for s in planners[a] if s in planners[b]
                               and planners[a][s][stat] is not None and planners[b][s][stat] is not None)
                if not seeds:
                    continue
                d = np.array([planners[a][s][stat] - planners[b][s][stat] for s in seeds], dtype=float)
                better = int(np.sum(DIRECTION.get(stat, 0) * d > 0))
                out.append(PairedDiff(ctx, a, b, stat, len(d), float(d.mean()), bootstrap_ci(d), better))
    return out
