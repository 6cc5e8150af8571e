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


def _histogram(values: np.ndarray, steps_done: int, xlabel: str, title: str, path: Path) -> str:
    """A bar per distinct value of the per-step ``values``: the % of the ``steps_done`` steps at it."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    distinct, counts = np.unique(values, return_counts=True)
    ax.bar(distinct, 100.0 * counts / steps_done, width=0.8)
    ax.set(xlabel=xlabel, ylabel="% of time steps", title=title)
    return _save(fig, path)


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

    names.append(_histogram(result.components, result.steps_done, "connected components",
                            f"Frequency of connected components\n{_title(scenario)}", out_dir / "components_histogram.png"))

    fig, ax = plt.subplots(figsize=(9, 3.5))
    for series, label in ((result.largest, "largest"), (result.second, "2nd"), (result.third, "3rd")):
        ax.plot(steps, series, lw=0.6, label=label)
    ax.set(xlabel="time step", ylabel="ground agents in component", title=f"Top-3 component sizes\n{_title(scenario)}")
    ax.set_ylim(0, n * 1.02)
    ax.legend(loc="lower right")
    names.append(_save(fig, out_dir / "top3_sizes.png"))

    names.append(_histogram(result.largest, result.steps_done, "ground agents in the largest component",
                            f"Size of the largest component\n{_title(scenario)}", out_dir / "largest_histogram.png"))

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
    if "on_station" in result.metrics:  # an operation (issue 22): the fleet beside the connectivity
        names.append(_fleet(steps, result, scenario, out_dir / "fleet.png"))
    return names


def _fleet(steps: np.ndarray, result: RunResult, scenario: Scenario, path: Path) -> str:
    """UAVs on station, in transit and on the ground per step, over the largest component."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 5), sharex=True, height_ratios=(1, 1))
    top.stackplot(steps, result.on_station, result.in_transit, result.on_ground,
                  labels=("on station", "in transit", "on the ground"),
                  colors=("tab:green", "tab:orange", "tab:gray"), alpha=0.8)
    top.set(ylabel="UAVs", title=f"The fleet over time (uav.n_uavs = {scenario.uav.n_uavs} to keep on station)\n"
                                f"{_title(scenario)}")
    top.legend(loc="upper right", fontsize=8)
    bottom.plot(steps, result.largest, lw=0.6, color="tab:blue")
    bottom.set(xlabel="time step", ylabel="largest component", ylim=(0, scenario.ground.n_agents * 1.02))
    return _save(fig, path)
