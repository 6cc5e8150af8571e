"""A run's output folder: metrics.csv, summary.json, trajectories.npz and the paper's figures.

Outputs cannot lie: :func:`write_outputs` first removes ``summary.json`` (the marker of a complete
folder), writes every other file to a temporary name and renames it into place
(:mod:`bridge.run.atomic`), and writes ``summary.json`` last. A folder with a ``summary.json`` holds
one run's files only; a write cut short (SIGKILL, full disk) leaves no ``summary.json`` and the
old version or nothing under every other name, never half a file. ``summary.json`` is strict
JSON: a value that is not finite (NaN, inf) is written as ``null``.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import platform
import shutil
import tempfile
from importlib import metadata
from pathlib import Path

import numpy as np

from bridge.config import Scenario, scenario_to_dict
from bridge.models.operations import base_xy_m
from bridge.run import metrics as declared
from bridge.run.atomic import RunFileError, atomic_file, file_sha256, read_json, sha256_hex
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


def metrics_header(n_uavs: int, names: tuple[str, ...]) -> list[str]:
    """Column names of metrics.csv: ``step``, each metric the run has (bridge/run/metrics.py), each UAV's gene."""
    return ["step", *names] + [f"speed_gene_uav{i}" for i in range(n_uavs)]


def write_metrics_csv(path: Path, result: RunResult) -> None:
    """One row per step: step, each declared metric (integers), each UAV's active speed gene (m/s)."""
    n_uavs = result.uav_speed_gene.shape[1] if result.uav_speed_gene.ndim == 2 else 0
    names = tuple(k for k in declared.names(operation=True) if k in result.metrics)
    cols = [result.metrics[k] for k in names]
    with atomic_file(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(metrics_header(n_uavs, names))
        for t in range(result.steps_done):
            w.writerow([t + 1, *(int(c[t]) for c in cols)] + [f"{s:.6f}" for s in result.uav_speed_gene[t]])


def claims_report(stats: dict, model: str) -> list[dict]:
    """Each of the paper's claims for this ground model, with this run's value and whether it is met."""
    return [
        {"claim": text, "statistic": key, "threshold": thr, "value": stats.get(key), "met": bool(stats.get(key, 0) > thr)}
        for key, thr, text in PAPER_CLAIMS.get(model, [])
    ]


def diagnostics(result: RunResult, radio_range_m: float) -> dict[str, float]:
    """Why a planner scores what it scores: the metrics' own statistics (``mean_coverage``,
    bridge/run/metrics.py), UAV spread, airborne connectivity.

    ``mean_uav_pair_distance_m`` is over recorded frames; stacked UAVs (small spread) cover about
    one circle's area. ``frac_uav_network_connected``: frames whose UAV-UAV graph is connected.
    """
    out = declared.summary_statistics(result.metrics, result.steps_done)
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


#: Files derived from a run's outputs by other commands: stale once the outputs are rewritten.
DERIVED = ("view.html",)
#: The figures' file names (bridge.run.figures draws them; tests/run/test_owned_files.py checks the two agree).
FIGURES = ("components.png", "components_histogram.png", "top3_sizes.png", "largest_histogram.png",
           "field_snapshot.png", "fleet.png")  # fleet.png: only when the run flies an operation


def strict_json(obj):
    """``obj`` with every non-finite float (NaN, inf; numpy's too) replaced by None (JSON ``null``)."""
    if isinstance(obj, dict):
        return {k: strict_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict_json(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def dump_summary(summary: dict) -> str:
    """summary.json's text: strict JSON (``allow_nan=False`` after :func:`strict_json`)."""
    return json.dumps(strict_json(summary), indent=2, sort_keys=False, allow_nan=False) + "\n"


def _unmark(out_dir: Path) -> list[str]:
    """Remove summary.json (the folder is incomplete from now) and what was derived from the old
    outputs; returns the figures the old summary listed, so figures not redrawn do not linger
    (only names survnet draws: a summary.json is never a list of files to delete)."""
    old_figures: list[str] = []
    with contextlib.suppress(OSError, ValueError, AttributeError, TypeError):
        old_figures = [str(f) for f in json.loads((out_dir / "summary.json").read_text()).get("figures", [])
                       if f in FIGURES]
    (out_dir / "summary.json").unlink(missing_ok=True)
    for name in DERIVED + tuple(old_figures):
        (out_dir / name).unlink(missing_ok=True)
    return old_figures


def _write_trajectories(path: Path, scenario: Scenario, result: RunResult) -> None:
    """trajectories.npz: the recorded frames; an operation's also each UAV's relief phase and
    battery per frame and the base (``uav_phase``, ``uav_battery_pct``, ``base_xy_m``: what
    ``survnet view`` draws), a run without one exactly the arrays it always had."""
    fleet = {}
    if result.uav_phase is not None:
        fleet = {"uav_phase": result.uav_phase.astype(np.int8),
                 "uav_battery_pct": result.uav_battery_pct.astype(np.float32),
                 "base_xy_m": np.asarray(base_xy_m(scenario), dtype=np.float64)}
    with atomic_file(path, "wb") as fh:
        np.savez_compressed(
            fh,
            ground_xy=result.ground_xy.astype(np.float32),
            uav_xy=result.uav_xy.astype(np.float32),
            step=result.record_steps.astype(np.int64),
            record_stride=np.int64(scenario.output.record_stride),
            radio_range_m=np.float64(scenario.uav.radio_range_m),
            ground_link_range_m=np.float64(scenario.network.ground_link_range_m),
            field_size_m=np.float64(scenario.field_size_m),
            **fleet,
        )


def _write_figures(out_dir: Path, scenario: Scenario, result: RunResult) -> list[str]:
    """The figures, drawn in a temporary folder and renamed into place one by one."""
    from bridge.run import figures as plots  # noqa: PLC0415 - matplotlib (about 0.4 s) only when figures are wanted

    tmp = Path(tempfile.mkdtemp(prefix=".figures.tmp-", dir=out_dir))
    try:
        names = plots.write_figures(tmp, scenario, result)
        for name in names:
            os.replace(tmp / name, out_dir / name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return names


def write_outputs(out_dir: Path, scenario: Scenario, result: RunResult, steps_requested: int,
                  extra: dict | None = None) -> dict:
    """Write every output file of a run into ``out_dir`` (created if needed). Returns the summary.

    Order (see the module doc): summary.json removed, each file written atomically, summary.json
    last. Raises OSError when a file cannot be written; the files not yet replaced keep their
    old contents and there is no summary.json.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    _unmark(out_dir)
    write_metrics_csv(out_dir / "metrics.csv", result)
    _write_trajectories(out_dir / "trajectories.npz", scenario, result)
    summary = build_summary(scenario, result, steps_requested, extra)
    if result.checkpoint:
        summary["checkpoint"] = result.checkpoint
    figures: list[str] = []
    if scenario.output.plots and result.steps_done > 0:
        figures = _write_figures(out_dir, scenario, result)
    summary["figures"] = figures
    summary["files"] = {name: file_sha256(out_dir / name) for name in SEALED}
    text = seal_summary(summary)
    with atomic_file(out_dir / "summary.json", "w") as fh:
        fh.write(text)
    return json.loads(text)


#: The files whose sha256 summary.json records (``files``): what `survnet view` reads.
SEALED = ("metrics.csv", "trajectories.npz")


def seal_summary(summary: dict) -> str:
    """summary.json's text with its own digest as the last key, ``sha256``: the sha256 of the text
    the summary has without that key (:func:`dump_summary`), so an altered summary is told from one
    survnet wrote."""
    body = {k: v for k, v in strict_json(summary).items() if k != "sha256"}
    return dump_summary({**body, "sha256": sha256_hex(dump_summary(body).encode())})


def read_summary(path: Path) -> dict | None:
    """A run's summary.json, checked against its own digest; None if there is none.

    A summary.json of a survnet before digests (no ``sha256`` and no ``files`` key) is read as it
    is. Raises :class:`~bridge.run.atomic.RunFileError` (naming the file) if it is unreadable,
    truncated or altered.
    """
    try:
        data = read_json(path)
    except FileNotFoundError:
        return None
    if not isinstance(data, dict):
        raise RunFileError(f"{path}: corrupt: not the JSON object survnet writes")
    if "sha256" not in data and "files" not in data:
        return data  # an older survnet's
    body = {k: v for k, v in data.items() if k != "sha256"}
    if data.get("sha256") != sha256_hex(dump_summary(body).encode()):
        raise RunFileError(f"{path}: corrupt: its contents do not match its sha256 (truncated or altered since "
                           "the run wrote it)")
    if not isinstance(data.get("files"), dict):
        raise RunFileError(f"{path}: corrupt: no 'files' digests")
    return data
