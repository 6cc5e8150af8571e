"""``survnet sweep``: a grid of scenarios x planners x config values x seeds, one run folder each.

A run is identified by a content hash of (resolved scenario after overrides, seed, steps, survnet
version); its folder ``<readable name>-<hash[:10]>`` appears under the sweep folder only once the
run is complete (written in a temporary sibling, then renamed). The tables (sweep.csv, sweep.md,
sweep.json, sweep.png) are always rebuilt from the complete folders, so they never claim more or
less than what is on disk. Executors (local processes, Dask) live in :mod:`bridge.sweep.pool` and
:mod:`bridge.sweep.dask_cluster`; statistics in :mod:`bridge.sweep.stats`; tables in :mod:`bridge.sweep.report`.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

import yaml

from bridge.config import ConfigError, Scenario, load_scenario, scenario_to_dict
from bridge.run.atomic import RunFileError
from bridge.run.outputs import package_version
from bridge.sweep.job import read_complete
from planner import import_problem

STAT_KEYS = (
    "frac_one_component", "frac_largest_gt_90pct", "frac_all_in_one_component",
    "frac_components_lt_20", "frac_largest_gt_70pct", "median_components", "mean_largest",
    "mean_coverage", "mean_uav_pair_distance_m",
)


class SweepError(Exception):
    """Bad sweep input or an unusable cluster: reported as ``survnet: error: ...``, exit 2."""


@dataclass(frozen=True)
class SweepJob:
    """One run of a sweep: the resolved scenario, the cell it belongs to, its folder name and id."""

    scenario: Scenario
    label: tuple[tuple[str, object], ...]  # the cell: scenario file stem, planner, grid values
    name: str  # folder name under the sweep folder: readable prefix + run_id[:10]
    run_id: str  # sha256 hex of run_identity(scenario)

    @property
    def seed(self) -> int:
        """The run's seed (the only thing that differs between runs of one cell)."""
        return self.scenario.seed


def run_identity(scenario: Scenario, version: str) -> dict:
    """What fixes a run's results: the resolved scenario (its seed included), steps and version.

    Hashed into the sweep's run ids (:func:`run_hash`), so it stays as it is; ``--resume`` of one
    run compares another identity (:func:`bridge.run.folder.resume_identity`: neutral keys dropped).
    """
    return {"scenario": scenario_to_dict(scenario), "seed": scenario.seed, "steps": scenario.steps,
            "survnet_version": version}


def run_hash(identity: dict) -> str:
    """sha256 of the identity as canonical JSON (sorted keys), so equal runs get equal ids."""
    text = json.dumps(identity, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def parse_seeds(text: str) -> list[int]:
    """``"1-5"`` -> [1..5]; ``"1,4,9"`` -> [1, 4, 9]; ranges and lists may mix; duplicates dropped.

    Raises:
        SweepError: not integers, a descending range (``5-1``) or no seed at all.
    """
    seeds: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            first, last = (int(lo), int(hi)) if sep else (int(part), int(part))
        except ValueError:
            raise SweepError(f"--seeds {text!r}: {part!r} is not a seed or a range like 1-5") from None
        if last < first:
            raise SweepError(f"--seeds {text!r}: the range {part} is empty (write {last}-{first})")
        seeds.extend(s for s in range(first, last + 1) if s not in seeds)
    if not seeds:
        raise SweepError(f"--seeds {text!r}: no seeds; give e.g. 1-5 or 1,3,7")
    return seeds


def parse_grid(items: list[str]) -> list[tuple[str, list]]:
    """``["ground.neighbourhood=vision,global"]`` -> [("ground.neighbourhood", ["vision", "global"])]."""
    grid = []
    for item in items:
        key, eq, values = item.partition("=")
        if not eq or not key.strip() or not values.strip():
            raise ConfigError(f"--grid {item!r}: expected KEY=V1,V2,...")
        grid.append((key.strip(), [yaml.safe_load(v) for v in values.split(",")]))
    return grid


def plan_jobs(scenarios: list[str], planners: list[str], grid: list[tuple[str, list]], seeds: list[int],
              steps: int | None) -> list[SweepJob]:
    """Every combination, resolved and validated up front so a typo fails before any run starts.

    Raises:
        ConfigError: a bad key or value (naming file and key), or external autopilots in a sweep.
    """
    version = package_version()
    keys = [k for k, _ in grid]
    jobs: dict[str, SweepJob] = {}
    for scenario_path, planner in itertools.product(scenarios, planners):
        for values in itertools.product(*[v for _, v in grid]):
            for seed in seeds:
                overrides = {"planner.kind": planner, **dict(zip(keys, values)), "seed": seed, "output.plots": False}
                # a refusal names the flag the user typed (load_scenario's default is --set KEY=VALUE)
                flags = {"planner.kind": f"--planners {planner}", "seed": f"--seeds {seed}",
                         **{k: f"--grid {k}={v}" for k, v in zip(keys, values)}}
                if steps is not None:
                    overrides["steps"] = steps
                    flags["steps"] = f"--steps {steps}"
                resolved = load_scenario(scenario_path, overrides, flags)  # raises ConfigError naming file and key
                problem = import_problem(resolved.planner.kind)  # a user planner: importable before anything runs
                if problem:
                    raise ConfigError(f"--planners {planner}: planner.kind: {problem}")
                if resolved.sitl.ardupilot.binary:
                    raise ConfigError(f"{scenario_path}: sitl.ardupilot.binary: a sweep starts its own bundled mocks; "
                                      "fly ArduPilot with `survnet run`")
                if resolved.engine == "sitl":
                    if resolved.sitl.autopilots:
                        raise ConfigError(f"{scenario_path}: sitl.autopilots: a sweep starts its own bundled mocks; "
                                          "fly external autopilots with `survnet run`")
                    # Parallel runs must not share the bundled mocks' fixed ports.
                    resolved = load_scenario(scenario_path, overrides | {"sitl.mock_base_port": 0})
                stem = Path(scenario_path).stem
                label = (("scenario", stem), ("planner.kind", planner), *zip(keys, values))
                run_id = run_hash(run_identity(resolved, version))
                readable = "-".join([stem, planner, *[f"{k.split('.')[-1]}={v}" for k, v in zip(keys, values)],
                                     f"seed{seed}"])
                # Folder names stay portable whatever a grid value holds (paths, module:Class).
                name = f"{re.sub(r'[^A-Za-z0-9._=+-]', '_', readable)}-{run_id[:10]}"
                jobs.setdefault(name, SweepJob(resolved, label, name, run_id))
    return list(jobs.values())


def complete_summaries(jobs: list[SweepJob], out_root: Path) -> tuple[dict[str, dict], list[str]]:
    """The summaries of the jobs whose folder under ``out_root`` is complete (by name), and one
    line per folder that is there but corrupt (``FILE: why``): such a run counts as not done, and
    is done again, replacing the folder (a sweep does not die of one bad folder)."""
    done, corrupt = {}, []
    for job in jobs:
        try:
            summary = read_complete(out_root / job.name, job)
        except RunFileError as exc:
            corrupt.append(str(exc))
            continue
        problem = None if summary is None else _row_problem(summary)
        if problem:
            corrupt.append(f"{out_root / job.name / 'summary.json'}: corrupt: {problem}")
        elif summary is not None:
            done[job.name] = summary
    return done, corrupt


def _row_problem(summary: dict) -> str | None:
    """Why a summary cannot give a sweep.csv row (an older survnet's summary, unchecked, may be anything)."""
    if not isinstance(summary.get("statistics"), dict) or not isinstance(summary.get("diagnostics", {}), dict):
        return "no statistics"
    if not isinstance(summary.get("steps_done"), int):
        return "no steps_done"
    return None


def rows_from_folders(jobs: list[SweepJob], out_root: Path) -> list[dict]:
    """One sweep.csv row per complete run folder, in plan order, read from its summary.json.

    Only deterministic values (no wall times, no absolute paths), so the same sweep gives the same
    sweep.csv whatever executed it.
    """
    summaries, _ = complete_summaries(jobs, out_root)
    rows = []
    for job in jobs:
        summary = summaries.get(job.name)
        if summary is None:
            continue
        stats, diag = summary["statistics"], summary.get("diagnostics", {})
        rows.append({**dict(job.label), "seed": job.seed, "steps": summary["steps_done"],
                     **{k: stats.get(k, diag.get(k)) for k in STAT_KEYS}, "run_dir": job.name, "run_id": job.run_id})
    return rows


def default_workers() -> int:
    """One worker per available core."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
