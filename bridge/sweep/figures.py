"""A sweep's figures: box plots over seeds per statistic and planner, and statistic vs parameter."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

PLANNER_KEY = "planner.kind"


def _shown(stat_keys, has) -> list[str]:
    return [k for k in stat_keys if has(k)]


def write_box_plots(path: Path, rows: list[dict], cell_keys: list[str], stat_keys: tuple[str, ...]) -> str:
    """One panel per statistic; one box per cell over its seeds, coloured by planner."""
    cells: dict[tuple, list[dict]] = {}
    for r in rows:
        cells.setdefault(tuple(r[k] for k in cell_keys), []).append(r)
    keys = list(cells)
    planners = list(dict.fromkeys(r[PLANNER_KEY] for r in rows))
    colour = {p: f"C{i % 10}" for i, p in enumerate(planners)}
    others = [i for i, k in enumerate(cell_keys) if k != PLANNER_KEY]
    labels = [" | ".join(str(key[i]) for i in others) for key in keys]
    shown = _shown(stat_keys, lambda s: any(r[s] is not None for r in rows))
    fig, axes = plt.subplots(len(shown), 1, figsize=(max(6.0, 0.7 * len(keys) + 3), 2.3 * len(shown)), squeeze=False)
    for ax, stat in zip(axes[:, 0], shown):
        data = [[m[stat] for m in cells[k] if m[stat] is not None] for k in keys]
        box = ax.boxplot(data, patch_artist=True, widths=0.6, medianprops={"color": "black"})
        for patch, key in zip(box["boxes"], keys):
            patch.set_facecolor(colour[key[cell_keys.index(PLANNER_KEY)]])
            patch.set_alpha(0.6)
        ax.set_ylabel(stat.replace("_", " "), fontsize=8)
        ax.set_xticks(np.arange(1, len(keys) + 1), [] if ax is not axes[-1, 0] else labels, rotation=30, ha="right", fontsize=7)
    handles = [plt.Rectangle((0, 0), 1, 1, color=colour[p], alpha=0.6) for p in planners]
    axes[0, 0].legend(handles, planners, fontsize=7, loc="upper right")
    n = min(len(v) for v in cells.values())
    axes[0, 0].set_title(f"sweep: distribution over seeds (at least {n} per cell)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path.name


def write_parameter_plot(path: Path, table: list[dict], cell_keys: list[str], param: str,
                         stat_keys: tuple[str, ...]) -> str:
    """One panel per statistic against the numeric grid key ``param``: mean and 95% interval, a
    line per combination of the other cell keys (planner, scenario, other grid values)."""
    rest = [k for k in cell_keys if k != param]
    lines: dict[tuple, list[dict]] = {}
    for e in table:
        lines.setdefault(tuple(e[k] for k in rest), []).append(e)
    shown = _shown(stat_keys, lambda s: any(e[s] is not None for e in table))
    fig, axes = plt.subplots(len(shown), 1, figsize=(7, 2.3 * len(shown)), squeeze=False)
    for ax, stat in zip(axes[:, 0], shown):
        for i, (key, entries) in enumerate(lines.items()):
            pts = sorted((e[param], e[stat]) for e in entries if e[stat] is not None)
            if not pts:
                continue
            x = np.array([p for p, _ in pts], dtype=float)
            mean = np.array([s.mean for _, s in pts])
            err = np.array([[s.mean - s.ci[0] for _, s in pts], [s.ci[1] - s.mean for _, s in pts]])
            ax.errorbar(x, mean, yerr=err, marker="o", capsize=3, color=f"C{i % 10}", label=" | ".join(map(str, key)))
        ax.set_ylabel(stat.replace("_", " "), fontsize=8)
    axes[-1, 0].set_xlabel(param)
    axes[0, 0].legend(fontsize=7)
    axes[0, 0].set_title(f"statistics against {param}: mean over seeds, 95% bootstrap interval")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path.name
