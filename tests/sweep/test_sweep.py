"""`survnet sweep` on local processes: every combination, tables rebuilt from the run folders,
resume after an interruption, failures listed, bad input refused."""

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bridge import cli
from bridge.run.outputs import seal_summary
from planner.types import coverage_broadcast

ROOT = Path(__file__).resolve().parents[2]
BOIDS = str(ROOT / "scenarios" / "paper_boids.yaml")
SURVNET = [sys.executable, "-m", "bridge.cli"]


class Boom:
    """A planner that always fails: the sweep must list it and go on with the others."""

    def __init__(self, params, rng) -> None:
        pass

    def broadcast(self, view):
        return coverage_broadcast(view)

    def decide(self, obs):
        raise RuntimeError("boom: this planner always fails\nsecond line is not shown")


class Killer(Boom):
    """A planner whose process dies (as under the OOM killer): the pool breaks, the rest goes on."""

    def decide(self, obs):
        os.kill(os.getpid(), signal.SIGKILL)


@pytest.fixture(autouse=True)
def _in_repo_root(monkeypatch):
    monkeypatch.chdir(ROOT)  # user planners (Boom) are imported from the working directory


def _rows(out: Path) -> list[dict]:
    return list(csv.DictReader(open(out / "sweep.csv")))


def _run_folders(out: Path) -> set[str]:
    return {p.name for p in out.iterdir() if p.is_dir()}


def test_sweep_runs_every_combination_and_aggregates(tmp_path):
    out = tmp_path / "sw"
    rc = cli.main(["sweep", BOIDS, "--planners", "static,paper-ga", "--seeds", "1-2", "--steps", "30",
                   "--grid", "ground.neighbourhood=vision,global", "--out", str(out), "--jobs", "1", "--quiet"])
    assert rc == 0
    rows = _rows(out)
    assert len(rows) == 8
    assert {(r["planner.kind"], r["ground.neighbourhood"], r["seed"]) for r in rows} == {
        (p, n, s) for p in ("static", "paper-ga") for n in ("vision", "global") for s in ("1", "2")}
    doc = json.loads((out / "sweep.json").read_text())
    assert len(doc["cells"]) == 4 and all(c["n_seeds"] == 2 for c in doc["cells"])
    assert len({(d["context"][1][1], d["stat"]) for d in doc["paired_differences"]}) == 2 * 9
    md = (out / "sweep.md").read_text()
    assert md.startswith("# Sweep: 8 runs, 8 complete, 0 failed, 0 not run")
    assert "95% CI of mean" in md and "static − paper-ga" in md
    assert (out / "sweep.png").stat().st_size > 0
    # each run has its own folder, named by its content hash, with the usual outputs
    assert _run_folders(out) == {r["run_dir"] for r in rows}
    assert all(r["run_dir"].endswith(r["run_id"][:10]) for r in rows)
    assert all((out / r["run_dir"] / "metrics.csv").exists() for r in rows)


def test_numeric_grid_key_gets_a_parameter_plot(tmp_path):
    out = tmp_path / "sw"
    rc = cli.main(["sweep", BOIDS, "--planners", "static", "--seeds", "1", "--steps", "10",
                   "--grid", "uav.n_uavs=2,3", "--out", str(out), "--jobs", "1", "--quiet"])
    assert rc == 0
    assert (out / "sweep_uav.n_uavs.png").stat().st_size > 0


def test_sweep_refuses_a_bad_key_before_running(tmp_path, capsys):
    out = tmp_path / "sw"
    rc = cli.main(["sweep", BOIDS, "--grid", "ground.vision=1,2", "--out", str(out), "--quiet"])
    assert rc == 2
    assert "ground.vision: unknown key" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("argv, said", [
    (["--planners", "static,not a ref"], "--planners not a ref: planner.kind: 'not a ref' is not allowed"),
    (["--planners", "static,examples.nope:P"], "--planners examples.nope:P: planner.kind: 'examples.nope:P': cannot import"),
    (["--steps", "0"], "--steps 0: steps: 0 is below the minimum 1"),
    (["--grid", "ground.n_agents=5,0"], "--grid ground.n_agents=0: ground.n_agents: 0 is below the minimum 1"),
])
def test_a_refused_value_names_the_sweep_flag_the_user_typed(argv, said, tmp_path, capsys):
    out = tmp_path / "sw"
    rc = cli.main(["sweep", BOIDS, "--seeds", "1", *argv, "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith(f"survnet: error: {said}") and "--set" not in err
    assert not out.exists()


@pytest.mark.parametrize("seeds", ["5-1", "", "a-b", "1-x"])
def test_empty_or_malformed_seed_ranges_are_an_error(tmp_path, capsys, seeds):
    out = tmp_path / "sw"
    rc = cli.main(["sweep", BOIDS, "--seeds", seeds, "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("survnet: error: --seeds")
    assert not out.exists()


def test_resume_refuses_when_nothing_of_this_sweep_is_there(tmp_path, capsys):
    out = tmp_path / "sw"
    rc = cli.main(["sweep", BOIDS, "--planners", "static", "--seeds", "1", "--steps", "5", "--out", str(out),
                   "--resume", "--quiet"])
    assert rc == 2 and "--resume: none of the 1 runs" in capsys.readouterr().err
    assert not out.exists()


def test_a_failing_run_is_listed_and_the_others_complete(tmp_path, capsys):
    out = tmp_path / "sw"
    rc = cli.main(["sweep", BOIDS, "--planners", "static,tests.sweep.test_sweep:Boom", "--seeds", "1-2", "--steps", "20",
                   "--out", str(out), "--jobs", "2", "--quiet"])
    captured = capsys.readouterr()
    assert rc == 1
    assert "Traceback" not in captured.err
    assert captured.err.count("RuntimeError: boom: this planner always fails\n") == 2
    rows = _rows(out)
    assert [(r["planner.kind"], r["seed"]) for r in rows] == [("static", "1"), ("static", "2")]
    md = (out / "sweep.md").read_text()
    assert "2 complete, 2 failed" in md and md.count("RuntimeError: boom: this planner always fails\n") == 2
    assert "second line" not in md
    assert _run_folders(out) == {r["run_dir"] for r in rows}  # no folder, not even a temporary one, for a failure


def test_a_rerun_skips_complete_runs_and_redoes_partial_ones(tmp_path):
    args = ["sweep", BOIDS, "--planners", "static", "--seeds", "1-3", "--steps", "20", "--out", str(tmp_path / "sw"),
            "--jobs", "1", "--quiet"]
    assert cli.main(args) == 0
    out = tmp_path / "sw"
    rows = _rows(out)
    first, second, third = (out / name for name in sorted(_complete(out)))
    before = (first / "metrics.csv").stat().st_mtime_ns
    metrics = (second / "metrics.csv").read_bytes()
    # an interrupted older copy: marked partial, and a folder of another survnet without run.json
    summary = json.loads((second / "summary.json").read_text())
    (second / "summary.json").write_text(seal_summary(summary | {"partial": True}))  # as survnet writes one
    (third / "run.json").unlink(missing_ok=True)
    assert cli.main(args) == 0
    assert (first / "metrics.csv").stat().st_mtime_ns == before  # skipped
    assert json.loads((second / "summary.json").read_text())["partial"] is False
    assert (second / "metrics.csv").read_bytes() == metrics and (third / "run.json").exists()
    assert _rows(out) == rows
    assert cli.main(args + ["--resume"]) == 0


def _complete(out: Path) -> set[str]:
    return {p.parent.name for p in out.glob("*/summary.json") if not p.parent.name.startswith(".tmp-")}


@pytest.mark.slow
def test_sigterm_stops_the_sweep_and_the_tables_list_exactly_the_complete_runs(tmp_path):
    out = tmp_path / "sw"
    args = [*SURVNET, "sweep", BOIDS, "--planners", "paper-ga", "--seeds", "1-6", "--steps", "1500",
            "--out", str(out), "--jobs", "2", "--quiet"]
    proc = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not _complete(out) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    complete = _complete(out)
    assert 1 <= len(complete) < 6
    assert {r["run_dir"] for r in _rows(out)} == complete
    assert f"interrupted: {len(complete)} of 6 runs complete" in err
    time.sleep(3)  # the workers were stopped: nothing appears after the sweep returned
    assert _complete(out) == complete and _run_folders(out) == complete
    done_before = {name: (out / name / "metrics.csv").stat().st_mtime_ns for name in complete}
    rerun = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert len(_rows(out)) == 6
    assert all((out / n / "metrics.csv").stat().st_mtime_ns == t for n, t in done_before.items())


def test_sweep_can_fly_the_sitl_engine_on_free_ports(tmp_path):
    out = tmp_path / "sw"
    rc = cli.main(["sweep", BOIDS, "--planners", "static", "--seeds", "1-2", "--steps", "15",
                   "--grid", "engine=sitl", "--out", str(out), "--jobs", "2", "--quiet"])
    assert rc == 0
    rows = _rows(out)
    assert len(rows) == 2 and all(r["engine"] == "sitl" for r in rows)
    assert all((out / r["run_dir"] / "tlogs" / "uav0.tlog").stat().st_size > 0 for r in rows)


def test_an_abandoned_tmp_folder_is_removed_by_the_next_sweep(tmp_path):
    """A .tmp-* folder whose writer died is never a run and is removed by the next sweep."""
    out = tmp_path / "sw"
    stale = out / ".tmp-abandoned"
    stale.mkdir(parents=True)
    (stale / "summary.json").write_text("{}")
    (stale / ".owner").write_text(json.dumps({"host": socket.gethostname(), "pid": 2**22 + 12345}))
    rc = cli.main(["sweep", BOIDS, "--planners", "static", "--seeds", "1", "--steps", "5", "--out", str(out),
                   "--jobs", "1", "--quiet"])
    assert rc == 0 and not stale.exists() and len(_rows(out)) == 1


class _DiesAfterOneRun:
    """An executor that loses its cluster after the first run (as when a Dask scheduler goes away)."""

    def describe(self):
        return "a cluster that dies"

    def prepare(self, out_root):
        pass

    def run(self, jobs, out_root, progress):
        from bridge.sweep.job import execute_job

        progress.outcome(execute_job(jobs[0], str(out_root)))
        raise OSError("Timed out trying to connect to tcp://10.0.0.1:8786\nafter 30 s")


def test_a_lost_cluster_still_leaves_true_tables(tmp_path):
    from bridge.sweep import plan as sweep
    from bridge.sweep.pool import run_sweep

    jobs = sweep.plan_jobs([BOIDS], ["static"], [], [1, 2], 5)
    result = run_sweep(jobs, tmp_path / "sw", _DiesAfterOneRun(), quiet=True)
    assert result.aborted == "OSError: Timed out trying to connect to tcp://10.0.0.1:8786"
    assert [r["run_dir"] for r in _rows(tmp_path / "sw")] == [jobs[0].name]
    assert result.missing == [jobs[1].name]
    assert "1 not run" in (tmp_path / "sw" / "sweep.md").read_text()


def test_a_dying_worker_process_breaks_the_pool_but_not_the_sweep(tmp_path, capsys):
    out = tmp_path / "sw"
    rc = cli.main(["sweep", BOIDS, "--planners", "static,tests.sweep.test_sweep:Killer", "--seeds", "1-2", "--steps", "20",
                   "--out", str(out), "--jobs", "2", "--quiet"])
    assert rc == 1
    assert [(r["planner.kind"], r["seed"]) for r in _rows(out)] == [("static", "1"), ("static", "2")]
    assert capsys.readouterr().err.count("BrokenProcessPool: the process running it died") == 2
    assert _run_folders(out) == {r["run_dir"] for r in _rows(out)}  # the killed runs' .tmp-* folders are gone


@pytest.mark.parametrize("again", [[], ["--resume"]])
def test_rerunning_a_complete_sweep_prints_its_tables_again_and_exits_0(tmp_path, capsys, again):
    """Issue 25 item 4: the pool was asked for 0 workers (ValueError: max_workers must be greater than 0)."""
    args = ["sweep", BOIDS, "--planners", "static", "--seeds", "1-2", "--steps", "10", "--out", str(tmp_path / "sw"),
            "--jobs", "2"]
    assert cli.main(args) == 0
    first = capsys.readouterr()
    table = first.out.split("2 of 2 runs complete")[0]
    assert "| static |" in table
    assert cli.main(args + again) == 0
    second = capsys.readouterr()
    assert "Traceback" not in second.err and "error" not in second.err
    assert second.out.split("2 of 2 runs complete")[0] == table
    assert "2 of 2 runs complete (2 already complete), 0 failed" in second.out
