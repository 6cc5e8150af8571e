"""Checkpoints and ``survnet run --resume``: a run SIGKILLed at random points, resumed each time,
ends with the same metrics.csv, byte for byte, as a run never interrupted (issue 9)."""

import json
import os
import re
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from bridge import cli
from bridge.config import load_scenario
from bridge.run.checkpoint import CHECKPOINT_NAME, FRAMES_NAME, Checkpointer, load_checkpoint
from bridge.run.loop import RunHooks
from planner.types import Decision, coverage_broadcast

ROOT = Path(__file__).resolve().parents[2]
BOIDS = str(ROOT / "scenarios" / "paper_boids.yaml")
STEPS = 3000


def _argv(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "bridge.cli", "run", BOIDS, "--steps", str(STEPS), "--seed", "3", "--no-plots",
            "--out", str(out), "--set", "output.checkpoint_steps=250", *extra]


def _run_until(argv: list[str], kill_at_step: int | None) -> tuple[int, str]:
    """Run ``argv``; SIGKILL it (by its pid) once its progress bar shows ``kill_at_step`` steps.

    The bar (tqdm on stderr, at most every 0.5 s) is the only window into the running process, so
    the kill lands at or a little after the step asked for: a random point, never a chosen line.
    Returns (return code, stderr).
    """
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    seen: list[bytes] = []
    killed = threading.Event()

    def watch() -> None:
        while chunk := os.read(proc.stderr.fileno(), 4096):
            seen.append(chunk)
            counts = re.findall(rb"(\d+)/%d" % STEPS, b"".join(seen[-4:]))
            if kill_at_step is not None and counts and int(counts[-1]) >= kill_at_step and not killed.is_set():
                killed.set()
                proc.send_signal(signal.SIGKILL)

    reader = threading.Thread(target=watch, daemon=True)
    reader.start()
    rc = proc.wait(timeout=600)
    reader.join(timeout=10)
    return rc, b"".join(seen).decode(errors="replace")


def _kill_and_resume(tmp_path: Path, seed: int, *extra: str) -> None:
    ref, out = tmp_path / "ref", tmp_path / "killed"
    rc, err = _run_until(_argv(ref, "--quiet", *extra), None)
    assert rc == 0, err
    # kill points up to 5/6 of the run: the bar reports every 0.5 s, and on a fast machine that is
    # hundreds of steps; a report past the last step still finds the process writing its outputs
    kill_points = sorted(np.random.default_rng(seed).integers(50, STEPS * 5 // 6, 5))
    for k, step in enumerate(kill_points):
        rc, err = _run_until(_argv(out, *extra, *(["--resume"] if k else [])), int(step))
        assert rc == -signal.SIGKILL, f"kill point {k} (step {step}) missed the run: rc {rc}\n{err[-2000:]}"
        assert not (out / "summary.json").exists()  # a killed run never looks complete
    rc, err = _run_until(_argv(out, "--quiet", "--resume", *extra), None)
    assert rc == 0, err
    assert (out / "metrics.csv").read_bytes() == (ref / "metrics.csv").read_bytes()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["partial"] is False and summary["steps_done"] == STEPS
    assert summary["checkpoint"]["resumed"]["from_step"] > 0
    assert not (out / CHECKPOINT_NAME).exists() and not (out / FRAMES_NAME).exists()  # summary.json is the marker


def test_sigkill_at_five_random_points_then_resume_is_byte_identical_inprocess(tmp_path):
    _kill_and_resume(tmp_path, 11)


@pytest.mark.slow
def test_sigkill_at_five_random_points_then_resume_is_byte_identical_multicopter(tmp_path):
    """The link models' queues and the trackers are in the snapshot too."""
    _kill_and_resume(tmp_path, 12, "--set", "uav.mobility=multicopter", "--set", "sitl.radio.loss=0.2",
                     "--set", "sitl.ground_telemetry.position_noise_m=2")


@pytest.mark.slow
@pytest.mark.e2e
@pytest.mark.timeout(1800)  # replay re-flies each killed prefix: ~6x a 3000-step lockstep run (1 min here)
def test_sigkill_at_five_random_points_then_resume_is_byte_identical_sitl(tmp_path):
    """Lockstep sitl resumes by replay from step 0, checked against the checkpoint."""
    _kill_and_resume(tmp_path, 13, "--engine", "sitl", "--set", "uav.mobility=multicopter",
                     "--set", "sitl.mock_base_port=0")
    summary = json.loads((tmp_path / "killed" / "summary.json").read_text())
    assert summary["checkpoint"]["resumed"]["mode"] == "replay"
    assert summary["checkpoint"]["resumed"]["replay_matches_checkpoint"] is True


# -- resume's refusals and no-ops (in process, through cli.main) -----------------------------------------


def _main(out: Path, *extra: str) -> int:
    return cli.main(["run", BOIDS, "--steps", "300", "--quiet", "--no-plots", "--out", str(out),
                     "--set", "output.checkpoint_steps=100", *extra])


def test_resume_of_a_complete_run_does_nothing(tmp_path, capsys):
    assert _main(tmp_path / "r") == 0
    before = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "r").iterdir()}
    assert _main(tmp_path / "r", "--resume") == 0
    assert "nothing to do" in capsys.readouterr().out
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "r").iterdir()} == before


class Interrupting:
    """A progress bar that raises KeyboardInterrupt (Ctrl-C) once ``AT`` steps are done."""

    AT = 230

    def __init__(self, total, quiet, desc):
        self.n = 0

    def __call__(self, n):
        self.n += n
        if self.n == self.AT:
            raise KeyboardInterrupt

    def close(self):
        pass


def _interrupted(out: Path, monkeypatch) -> None:
    with monkeypatch.context() as m:
        m.setattr(cli, "_Progress", Interrupting)
        assert _main(out) == 130


@pytest.mark.parametrize("other", [["--seed", "9"], ["--steps", "301"], ["--planner", "static"],
                                   ["--set", "ground.neighbourhood=global"]])
@pytest.mark.parametrize("complete", [True, False])
def test_resume_of_another_run_is_refused(tmp_path, capsys, monkeypatch, other, complete):
    if complete:
        assert _main(tmp_path / "r") == 0
    else:
        _interrupted(tmp_path / "r", monkeypatch)
    before = {p.name: p.read_bytes() for p in (tmp_path / "r").iterdir()}
    assert _main(tmp_path / "r", "--resume", *other) == 2
    err = capsys.readouterr().err
    assert err.startswith("survnet: error: --resume:") and "another run" in err
    assert {p.name: p.read_bytes() for p in (tmp_path / "r").iterdir()} == before


def test_resume_with_nothing_to_resume_is_refused(tmp_path, capsys):
    assert _main(tmp_path / "missing", "--resume") == 2
    assert not (tmp_path / "missing").exists()
    (tmp_path / "plain").mkdir()
    (tmp_path / "plain" / "notes.txt").write_text("mine")
    assert _main(tmp_path / "plain", "--resume") == 2
    assert "no checkpoint.pkl" in capsys.readouterr().err
    assert [p.name for p in (tmp_path / "plain").iterdir()] == ["notes.txt"]


def test_resume_is_refused_for_external_autopilots(tmp_path, capsys):
    (tmp_path / "ext").mkdir()
    (tmp_path / "ext" / CHECKPOINT_NAME).write_bytes(b"x")
    rc = _main(tmp_path / "ext", "--resume", "--engine", "sitl",
               "--autopilot", "tcp:127.0.0.1:1,tcp:127.0.0.1:2,tcp:127.0.0.1:3,tcp:127.0.0.1:4")
    assert rc == 2
    assert "cannot be replayed" in capsys.readouterr().err


def test_resume_after_an_interrupt_continues_from_the_checkpoint(tmp_path, monkeypatch):
    """Ctrl-C writes partial outputs and keeps the checkpoint; --resume completes the same bytes."""
    assert _main(tmp_path / "ref") == 0
    _interrupted(tmp_path / "r", monkeypatch)
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["partial"] is True
    assert load_checkpoint(tmp_path / "r" / CHECKPOINT_NAME).step == 200
    assert _main(tmp_path / "r", "--resume") == 0
    assert (tmp_path / "r" / "metrics.csv").read_bytes() == (tmp_path / "ref" / "metrics.csv").read_bytes()
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["checkpoint"]["resumed"] == {
        "from_step": 200, "mode": "snapshot"}


class UnpicklablePlanner:
    """Flies like ``static`` but holds a lock (as a planner with a thread or a socket would)."""

    def __init__(self, params, rng):
        self.lock = threading.Lock()

    def broadcast(self, view):
        return coverage_broadcast(view)

    def decide(self, obs):
        return Decision(velocity_xy_m_s=np.zeros(2))


def test_an_unpicklable_planner_turns_checkpoints_off_with_an_event(tmp_path, capsys):
    rc = _main(tmp_path / "u", "--planner", "tests.run.test_resume:UnpicklablePlanner")
    assert rc == 0, capsys.readouterr().err
    summary = json.loads((tmp_path / "u" / "summary.json").read_text())
    events = summary["checkpoint"]["events"]
    assert len(events) == 1 and "tests.run.test_resume:UnpicklablePlanner cannot be pickled" in events[0]
    assert summary["checkpoint"]["written"] == 0 and summary["steps_done"] == 300
    assert "checkpoints off" in capsys.readouterr().out


def test_a_checkpoint_writes_only_the_frames_since_the_last_one(tmp_path):
    """Frames go to an append-only file: checkpoint k writes k's frames, not all of them again
    (a 22000-step run would otherwise write ~400 MB of pickles), and a resume gets them all back."""
    from bridge.run.result import RunRecorder

    rec = RunRecorder(1000, 100, 4, 1)
    cp = Checkpointer(tmp_path / CHECKPOINT_NAME, 100, {})

    class Engine:
        resume_mode = None

    M = dict.fromkeys(("components", "largest", "second", "third", "coverage"), 1)  # one step's row

    rng = np.random.default_rng(0)
    for t in range(300):
        rec.record(t, M, rng.random((100, 2)), rng.random((4, 2)))
        if (t + 1) % 100 == 0:
            cp.save(t + 1, rec, None, None, Engine())
    assert (tmp_path / CHECKPOINT_NAME).stat().st_size < 50_000
    assert (tmp_path / FRAMES_NAME).stat().st_size == 300 * 104 * 2 * 4
    with open(tmp_path / FRAMES_NAME, "ab") as fh:  # what a process killed after appending leaves
        fh.write(b"\0" * 1000)
    back = load_checkpoint(tmp_path / CHECKPOINT_NAME)
    assert back.frames == 300 and back.recorder.done == 300
    np.testing.assert_array_equal(back.recorder.frames(0, 300)[0], rec.frames(0, 300)[0])
    np.testing.assert_array_equal(back.recorder.frames(0, 300)[1], rec.frames(0, 300)[1])
    cp2 = Checkpointer(tmp_path / CHECKPOINT_NAME, 100, {})
    cp2.adopt(back)
    cp2.save(300, back.recorder, None, None, Engine())
    assert (tmp_path / FRAMES_NAME).stat().st_size == 300 * 104 * 2 * 4  # the stray bytes were cut


def test_an_engine_that_cannot_resume_writes_no_checkpoint_and_refuses_to_resume(tmp_path):
    """What the sitl engine does with external autopilots (resume_mode None), through the one loop."""
    from bridge.inprocess.engine import InProcessEngine
    from bridge.run.loop import RunRefused, run_loop
    from bridge.run.streams import spawn_streams

    def engine():
        streams = spawn_streams(1, 4)
        e = InProcessEngine(s, streams)
        e.resume_mode = None
        return e, streams

    s = load_scenario(BOIDS, {"steps": 40})
    cp = Checkpointer(tmp_path / CHECKPOINT_NAME, 10, {})
    result = run_loop(s, *engine(), hooks=RunHooks(checkpoint=cp))
    assert result.steps_done == 40 and not (tmp_path / CHECKPOINT_NAME).exists()
    assert result.checkpoint["written"] == 0 and "cannot be resumed" in result.checkpoint["events"][0]
    ok = Checkpointer(tmp_path / "ok.pkl", 10, {})
    e, streams = engine()
    e.resume_mode = "snapshot"
    run_loop(s, e, streams, hooks=RunHooks(checkpoint=ok))
    with pytest.raises(RunRefused, match="cannot resume"):
        run_loop(s, *engine(), hooks=RunHooks(resume=load_checkpoint(tmp_path / "ok.pkl")))
