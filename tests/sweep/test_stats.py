"""A sweep's statistics and run identity: bootstrap intervals, best/median seed, paired
differences, the content hash and the atomic run folder."""

import json
from pathlib import Path

import numpy as np
import pytest

from bridge.sweep import job as rundir
from bridge.sweep import plan as sweep
from bridge.sweep import stats

ROOT = Path(__file__).resolve().parents[2]
BOIDS = str(ROOT / "scenarios" / "paper_boids.yaml")


def test_bootstrap_interval_brackets_the_mean_and_is_reproducible():
    v = np.array([0.1, 0.4, 0.35, 0.8, 0.55, 0.2])
    lo, hi = stats.bootstrap_ci(v)
    assert v.min() < lo < v.mean() < hi < v.max()
    assert stats.bootstrap_ci(v) == (lo, hi)
    assert stats.bootstrap_ci(np.array([0.3])) == (0.3, 0.3)
    assert stats.bootstrap_ci(np.full(5, 2.0)) == (2.0, 2.0)


def test_best_and_median_seed_follow_the_statistics_direction():
    seeds, values = [3, 1, 2, 5, 4], [0.2, 0.9, 0.5, 0.1, 0.5]
    up = stats.summarize(seeds, values, +1)
    assert (up.best_seed, up.best) == (1, 0.9)
    assert up.median == 0.5 and up.median_seed == 2  # seeds 2 and 4 tie: the lower one
    assert stats.summarize(seeds, values, -1).best_seed == 5  # e.g. median_components: fewer is better
    assert stats.summarize(seeds, values, 0).best_seed is None
    # arrival order does not matter
    assert stats.summarize(seeds[::-1], values[::-1], +1) == up


def _row(planner, seed, value, n_uavs=4):
    return {"scenario": "s", "planner.kind": planner, "uav.n_uavs": n_uavs, "seed": seed, "frac_one_component": value}


def test_paired_differences_pair_the_same_seeds_within_a_context():
    rows = [_row("a", s, 0.5 + 0.1 * s) for s in (1, 2, 3)] + [_row("b", s, 0.5) for s in (1, 2, 4)]
    rows += [_row("a", 1, 0.0, n_uavs=2), _row("b", 1, 1.0, n_uavs=2)]
    diffs = stats.paired_differences(rows, ["scenario", "planner.kind", "uav.n_uavs"], ("frac_one_component",))
    assert len(diffs) == 2
    four, two = diffs
    assert four.context == (("scenario", "s"), ("uav.n_uavs", 4)) and (four.a, four.b) == ("a", "b")
    assert four.n == 2 and four.mean == pytest.approx(0.15) and four.a_better == 2  # seeds 1 and 2 only
    assert two.mean == -1.0 and two.ci == (-1.0, -1.0) and two.a_better == 0


def test_cell_table_groups_by_everything_but_the_seed():
    rows = [_row("a", s, 0.1 * s) for s in (1, 2, 3)] + [_row("b", 1, None)]
    table = stats.cell_table(rows, ["scenario", "planner.kind", "uav.n_uavs"], ("frac_one_component",))
    assert [(e["planner.kind"], e["n_seeds"]) for e in table] == [("a", 3), ("b", 1)]
    assert table[0]["frac_one_component"].mean == pytest.approx(0.2) and table[1]["frac_one_component"] is None


def test_run_id_is_a_content_hash_of_scenario_seed_steps_and_version():
    def job(**kw):
        args = {"planners": ["static"], "grid": [], "seeds": [1], "steps": 50} | kw
        return sweep.plan_jobs([BOIDS], args["planners"], args["grid"], args["seeds"], args["steps"])

    base = job()[0]
    assert job()[0].run_id == base.run_id and base.name.endswith(base.run_id[:10])
    assert job(seeds=[2])[0].run_id != base.run_id
    assert job(steps=51)[0].run_id != base.run_id
    assert job(grid=[("uav.radio_range_m", [250.0])])[0].run_id != base.run_id
    identity = sweep.run_identity(base.scenario, "0.0.0-other")
    assert sweep.run_hash(identity) != base.run_id
    assert sweep.run_hash(json.loads(json.dumps(identity))) == sweep.run_hash(identity)  # canonical


def test_duplicate_seeds_give_one_run_each():
    assert sweep.parse_seeds("1-3,2,3-4") == [1, 2, 3, 4]


def _job(steps=5):
    return sweep.plan_jobs([BOIDS], ["static"], [], [1], steps)[0]


def test_a_partial_or_failing_run_leaves_no_folder(tmp_path, monkeypatch):
    job = _job()
    real = rundir.run_one

    def partial(scenario, out_dir):
        summary = real(scenario, out_dir)
        return summary | {"partial": True}

    monkeypatch.setattr(rundir, "run_one", partial)
    assert rundir.execute_job(job, str(tmp_path))["status"] == "interrupted"
    assert list(tmp_path.iterdir()) == []

    def failing(scenario, out_dir):
        (out_dir / "metrics.csv").write_text("half")
        raise OSError("disk full\nmore")

    monkeypatch.setattr(rundir, "run_one", failing)
    outcome = rundir.execute_job(job, str(tmp_path))
    assert (outcome["status"], outcome["error"]) == ("failed", "OSError: disk full")
    assert list(tmp_path.iterdir()) == []


def test_publishing_replaces_a_half_folder_and_keeps_a_complete_one(tmp_path):
    job = _job()
    final = tmp_path / job.name
    final.mkdir()
    (final / "metrics.csv").write_text("half a run from an older survnet")
    assert rundir.execute_job(job, str(tmp_path))["status"] == "done"
    assert rundir.is_complete(final, job)
    good = (final / "metrics.csv").read_bytes()
    # a retried task starting after the first attempt published does not run again
    assert rundir.execute_job(job, str(tmp_path))["status"] == "done"
    assert (final / "metrics.csv").read_bytes() == good
    # two attempts racing: the one publishing second finds the complete copy and drops its own
    late = rundir._new_tmp(tmp_path)
    (late / "metrics.csv").write_text("the same run, written again")
    rundir.publish(late, final, job)
    assert (final / "metrics.csv").read_bytes() == good
    assert sorted(p.name for p in tmp_path.iterdir()) == [job.name]
    other = rundir.run_marker(job) | {"run_id": "another-run-id"}
    assert not rundir.is_complete(final, type("Job", (), other)())
