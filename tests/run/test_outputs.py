"""The output folder cannot lie (issue 9): --out checked before the run and never reused silently,
every file atomic with summary.json last, strict JSON, interrupts while writing held, planner
failures named."""

import json
import os
import signal
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from bridge import cli
from bridge.config import load_scenario
from bridge.inprocess.engine import run_inprocess
from bridge.run.outputs import write_outputs
from planner.types import Decision, coverage_broadcast

ROOT = Path(__file__).resolve().parents[2]
BOIDS = str(ROOT / "scenarios" / "paper_boids.yaml")


def _main(out, *extra) -> int:
    return cli.main(["run", BOIDS, "--steps", "60", "--quiet", "--no-plots", "--out", str(out), *extra])


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _no_run(*args, **kwargs):
    raise AssertionError("the run started although --out was unusable")


# -- --out checked before the run ------------------------------------------------------------------------


def test_an_existing_non_empty_out_is_refused_and_left_alone(tmp_path, capsys):
    assert _main(tmp_path / "r") == 0
    (tmp_path / "r" / "notes.txt").write_text("mine")
    before = _snapshot(tmp_path / "r")
    assert _main(tmp_path / "r", "--seed", "3") == 2
    err = capsys.readouterr().err
    assert err.startswith("survnet: error: --out") and "not empty" in err and "--force" in err and "--resume" in err
    assert _snapshot(tmp_path / "r") == before


def test_force_empties_the_folder_before_the_run(tmp_path):
    out = tmp_path / "r"
    assert cli.main(["run", BOIDS, "--steps", "30", "--quiet", "--out", str(out)]) == 0  # with figures
    (out / "tlogs").mkdir()
    (out / "tlogs" / "uav0.tlog").write_bytes(b"old flight")
    assert _main(out, "--force", "--seed", "3") == 0
    assert sorted(p.name for p in out.iterdir()) == [".survnet-run", "metrics.csv", "summary.json", "trajectories.npz"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed"] == 3 and summary["figures"] == []


def test_force_and_resume_together_are_refused(tmp_path):
    with pytest.raises(SystemExit) as exc:
        _main(tmp_path / "r", "--force", "--resume")
    assert exc.value.code == 2


def test_out_that_is_a_file_is_refused_before_the_run(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cli, "make_engine", _no_run)
    (tmp_path / "f").write_text("a file")
    assert _main(tmp_path / "f") == 2
    err = capsys.readouterr().err
    assert err.startswith("survnet: error: --out") and "not a folder" in err
    assert (tmp_path / "f").read_text() == "a file"


def test_out_below_a_file_is_refused_before_the_run_writing_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cli, "make_engine", _no_run)
    (tmp_path / "f").write_text("a file")
    assert _main(tmp_path / "f" / "sub" / "run") == 2
    err = capsys.readouterr().err
    assert err.startswith("survnet: error: --out") and "is a file" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only-mode folder")
def test_out_in_an_unwritable_folder_is_refused_before_the_run(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cli, "make_engine", _no_run)
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        assert _main(locked / "run") == 2
        assert "cannot write there" in capsys.readouterr().err
    finally:
        locked.chmod(0o700)


def test_an_unwritable_out_found_by_a_real_write_is_refused_before_the_run(tmp_path, capsys, monkeypatch):
    """As root (CI containers) a mode cannot deny writing: the probe's write failing stands in."""
    monkeypatch.setattr(cli, "make_engine", _no_run)

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr("bridge.run.folder.tempfile.mkdtemp", denied)
    assert _main(tmp_path / "run") == 2
    err = capsys.readouterr().err
    assert err.startswith("survnet: error: --out") and "cannot write there (Permission denied)" in err
    assert not (tmp_path / "run").exists()


def test_outputs_have_the_mode_a_plain_open_gives(tmp_path):
    assert _main(tmp_path / "r") == 0
    mask = os.umask(0)
    os.umask(mask)
    for p in (tmp_path / "r").iterdir():
        assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask, p.name


# -- atomic files, summary.json last ------------------------------------------------------------------


def _python(code: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT, capture_output=True, text=True,
                          timeout=300, **kw)


def test_sigkill_while_writing_trajectories_leaves_no_half_file_and_resume_completes(tmp_path):
    """The issue's 0-byte trajectories.npz: the process dies inside the write of that file."""
    out = tmp_path / "r"
    proc = _python(f"""
        import os, signal
        import numpy as np
        from bridge import cli

        def dying_savez(file, **arrays):
            fh = file if hasattr(file, "write") else open(file, "wb")
            fh.write(b"PK\\x03\\x04 half a zip")
            fh.flush()
            os.kill(os.getpid(), signal.SIGKILL)

        np.savez_compressed = dying_savez
        cli.main(["run", {BOIDS!r}, "--steps", "300", "--quiet", "--no-plots", "--out", {str(out)!r}])
    """)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert not (out / "trajectories.npz").exists()
    assert not (out / "summary.json").exists()  # no marker: the folder does not claim to be complete
    assert _main_full(out, "--resume") == 0
    assert np.load(out / "trajectories.npz")["ground_xy"].shape == (300, 100, 2)
    assert json.loads((out / "summary.json").read_text())["steps_done"] == 300
    assert not [p.name for p in out.iterdir() if ".tmp-" in p.name]  # the killed writer's temporary is gone


def _main_full(out, *extra) -> int:
    return cli.main(["run", BOIDS, "--steps", "300", "--quiet", "--no-plots", "--out", str(out), *extra])


def test_a_file_size_limit_while_rewriting_keeps_the_old_metrics_whole(tmp_path):
    """The issue's metrics.csv cut mid-row: the old file stays as it was, and no summary.json claims it."""
    out = tmp_path / "r"
    proc = _python(f"""
        import resource, signal
        from pathlib import Path
        from bridge.config import load_scenario
        from bridge.inprocess.engine import run_inprocess
        from bridge.run.outputs import write_outputs

        out = Path({str(out)!r})
        short = load_scenario({BOIDS!r}, {{"steps": 100, "output.plots": False}})
        write_outputs(out, short, run_inprocess(short), 100)
        old = (out / "metrics.csv").read_bytes()
        long = load_scenario({BOIDS!r}, {{"steps": 600, "output.plots": False}})
        result = run_inprocess(long)
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails with EFBIG instead of killing us
        resource.setrlimit(resource.RLIMIT_FSIZE, (len(old) + 4000, resource.RLIM_INFINITY))
        try:
            write_outputs(out, long, result, 600)
        except OSError as exc:
            print("refused:", exc.errno)
        assert (out / "metrics.csv").read_bytes() == old, "the old metrics.csv was cut"
        assert not (out / "summary.json").exists()
        assert not [p for p in out.iterdir() if ".tmp-" in p.name]
        print("ok")
    """)
    assert proc.returncode == 0 and "ok" in proc.stdout, proc.stderr
    assert "refused: 27" in proc.stdout  # EFBIG


def test_a_write_failure_is_an_error_naming_the_folder(tmp_path, capsys, monkeypatch):
    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(cli, "write_outputs", full_disk)
    assert _main(tmp_path / "r") == 1
    err = capsys.readouterr().err
    assert "survnet: error: writing the outputs to" in err and "No space left" in err and "--resume" in err


@pytest.mark.parametrize("second", ["SIGTERM", "SIGINT"])
def test_a_second_interrupt_while_writing_leaves_one_run_in_the_folder(tmp_path, second):
    """The issue's folder: summary.json of seed 1 / 200 steps beside a metrics.csv from seed 3."""
    out = tmp_path / "r"
    assert cli.main(["run", BOIDS, "--steps", "200", "--seed", "1", "--quiet", "--no-plots", "--out", str(out)]) == 0
    proc = _python(f"""
        import signal, sys
        import numpy as np
        from bridge import cli

        class Interrupting:  # the first Ctrl-C, at step 150
            def __init__(self, total, quiet, desc):
                self.n = 0
            def __call__(self, n):
                self.n += n
                if self.n == 150:
                    raise KeyboardInterrupt
            def close(self):
                pass

        savez = np.savez_compressed
        def interrupted_savez(*args, **kwargs):  # the second one, while the outputs are written
            signal.raise_signal(signal.{second})
            return savez(*args, **kwargs)

        cli._Progress = Interrupting
        np.savez_compressed = interrupted_savez
        sys.exit(cli.main(["run", {BOIDS!r}, "--steps", "400", "--seed", "3", "--quiet", "--no-plots",
                           "--out", {str(out)!r}, "--force"]))
    """)
    assert proc.returncode == 130, proc.stderr
    assert "still writing the outputs" in proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed"] == 3 and summary["partial"] is True and summary["steps_done"] == 150
    assert (out / "metrics.csv").read_text().count("\n") == 151
    assert np.load(out / "trajectories.npz")["step"][-1] == 150


# -- strict JSON -------------------------------------------------------------------------------------


def test_summary_json_is_strict_json_even_when_a_statistic_is_not_finite(tmp_path):
    sc = load_scenario(BOIDS, {"steps": 20, "output.plots": False})
    result = run_inprocess(sc)
    result.uav_xy[:] = np.nan  # e.g. a UAV with no fix: its distances are NaN
    summary = write_outputs(tmp_path / "r", sc, result, 20)

    def refuse(name):
        raise ValueError(f"{name} in summary.json")

    loaded = json.loads((tmp_path / "r" / "summary.json").read_text(), parse_constant=refuse)
    assert loaded["diagnostics"]["mean_uav_pair_distance_m"] is None
    assert summary["diagnostics"]["mean_uav_pair_distance_m"] is None


# -- a planner that raises ---------------------------------------------------------------------------


class RaisingPlanner:
    """Hovers, then raises at step 5 (a user's bug)."""

    def __init__(self, params, rng):
        pass

    def broadcast(self, view):
        return coverage_broadcast(view)

    def decide(self, obs):
        if obs.local.step == 5:
            raise ValueError("boom at five")
        return Decision(velocity_xy_m_s=np.zeros(2))


@pytest.mark.parametrize("engine", ["inprocess", pytest.param("sitl", marks=pytest.mark.e2e)])
def test_a_raising_planner_is_named_and_the_run_ends_partial(tmp_path, capsys, engine):
    extra = ["--engine", "sitl", "--set", "sitl.mock_base_port=0"] if engine == "sitl" else []
    rc = _main(tmp_path / "r", "--planner", "tests.run.test_outputs:RaisingPlanner", *extra)
    assert rc == 1
    named = "tests.run.test_outputs:RaisingPlanner.decide raised ValueError: boom at five"
    assert named in capsys.readouterr().err
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    block = summary["sitl"] if engine == "sitl" else summary
    assert named in block["failure"] and block["failure"].startswith("at step 6:")
    assert summary["partial"] is True and summary["steps_done"] == 5
