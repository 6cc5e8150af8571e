"""PNG figures mirroring the paper's (matplotlib, headless Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bridge.config import Scenario  # noqa: E402
from bridge.run.result import RunResult  # noqa: E402


def _title(scenario: Scenario) -> str:
    return f"{scenario.name} | {scenario.planner.kind} | {scenario.engine} | seed {scenario.seed}"


def _save(fig, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def write_figures(out_dir: Path, scenario: Scenario, result: RunResult) -> list[str]:
    """Write the figures; returns their file names."""
    steps = np.arange(1, result.steps_done + 1)
    n = scenario.ground.n_agents
    names = []

    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(steps, result.components, lw=0.6)
    ax.set(xlabel="time step", ylabel="connected components", title=f"Connectivity over time\n{_title(scenario)}")
    ax.set_ylim(bottom=0)
    names.append(_save(fig, out_dir / "components.png"))

    fig, ax = plt.subplots(figsize=(7, 3.5))
    values, counts = np.unique(result.components, return_counts=True)
    ax.bar(values, 100.0 * counts / result.steps_done, width=0.8)
    ax.set(xlabel="connected components", ylabel="% of time steps",
           title=f"Frequency of connected components\n{_title(scenario)}")
    names.append(_save(fig, out_dir / "components_histogram.png"))

    fig, ax = plt.subplots(figsize=(9, 3.5))
    for series, label in ((result.largest, "largest"), (result.second, "2nd"), (result.third, "3rd")):
        ax.plot(steps, series, lw=0.6, label=label)
    ax.set(xlabel="time step", ylabel="ground agents in component", title=f"Top-3 component sizes\n{_title(scenario)}")
    ax.set_ylim(0, n * 1.02)
    ax.legend(loc="lower right")
    names.append(_save(fig, out_dir / "top3_sizes.png"))

    fig, ax = plt.subplots(figsize=(7, 3.5))
    values, counts = np.unique(result.largest, return_counts=True)
    ax.bar(values, 100.0 * counts / result.steps_done, width=0.8)
    ax.set(xlabel="ground agents in the largest component", ylabel="% of time steps",
           title=f"Size of the largest component\n{_title(scenario)}")
    names.append(_save(fig, out_dir / "largest_histogram.png"))

    if len(result.ground_xy):
        fig, ax = plt.subplots(figsize=(6, 6))
        g = result.ground_xy[-1]
        u = result.uav_xy[-1]
        size = scenario.field_size_m
        ax.scatter(g[:, 1], g[:, 0], s=8, c="tab:blue", label="ground agents")
        for k, (x, y) in enumerate(u):
            ax.add_patch(plt.Circle((y, x), scenario.uav.radio_range_m, fill=False, color="tab:red", lw=0.8))
            ax.plot(y, x, "^", color="tab:red", ms=9, label="UAVs" if k == 0 else None)
        ax.set(xlim=(0, size), ylim=(0, size), xlabel="east (m)", ylabel="north (m)", aspect="equal",
               title=f"Field at step {int(result.record_steps[-1])}, R = {scenario.uav.radio_range_m:g} m\n{_title(scenario)}")
        ax.legend(loc="upper right", fontsize=8)
        names.append(_save(fig, out_dir / "field_snapshot.png"))
    return names


def write_sweep_figure(path: Path, table: list[dict], stat_keys: tuple[str, ...]) -> str:
    """One bar chart per statistic: each sweep cell's mean over seeds, with ±1 sd error bars."""
    labels = [" | ".join(str(v) for k, v in cell.items() if k not in stat_keys and k != "n_seeds") for cell in table]
    shown = [k for k in stat_keys if any(cell.get(k) is not None for cell in table)]
    fig, axes = plt.subplots(len(shown), 1, figsize=(max(6.0, 0.9 * len(table) + 3), 2.2 * len(shown)), squeeze=False)
    x = np.arange(len(table))
    for ax, key in zip(axes[:, 0], shown):
        mean = [cell[key][0] for cell in table]
        sd = [cell[key][1] for cell in table]
        ax.bar(x, mean, yerr=sd, capsize=3, color="tab:blue", alpha=0.8)
        ax.set_ylabel(key.replace("_", " "), fontsize=8)
        ax.set_xticks(x, [] if ax is not axes[-1, 0] else labels, rotation=30, ha="right", fontsize=7)
    axes[0, 0].set_title(f"sweep: mean ± sd over seeds ({table[0]['n_seeds']} per cell)")
    return _save(fig, path)
