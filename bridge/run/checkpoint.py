"""Checkpoints of a running run, and what ``survnet run --resume`` continues from.

Every ``output.checkpoint_steps`` steps (and once after start-up, and after the last step) the
step loop writes ``RUN/checkpoint.pkl`` atomically (:mod:`bridge.run.files`): one pickle of

* ``step``: the steps done (the loop continues at this step);
* ``recorder``: the :class:`~bridge.run.result.RunRecorder` rows so far (metrics, speed genes);
  its trajectory frames, most of the bytes, go to ``RUN/checkpoint.frames`` instead, append-only
  (raw float32, one frame after the other), so a checkpoint writes only the frames since the
  last one; the pickle says how many frames of that file are valid, and a resume truncates the
  rest (what a killed process appended after its last checkpoint);
* ``ground`` and ``streams``: the ground swarm's state and every random stream of the run;
* ``engine``: the engine's own state, for engines that can give it (``engine.snapshot()``; the
  in-process engine: planners, trackers, radio and telemetry queues, vehicles), else None;
* ``identity``: the resolved scenario (without the keys that change no number) and survnet's
  version, so a folder is only resumed by the run that wrote it.

One ``pickle.dumps`` call holds everything, so objects shared between the engine and the streams
(a planner's Generator is one of ``streams.planners``) stay shared after loading.

How a run resumes depends on the engine's ``resume_mode``:

* ``"snapshot"`` (in process): the loop restores the engine, ground, streams and recorder and goes
  on at ``step``: no step is computed twice;
* ``"replay"`` (sitl against the bundled mocks in lockstep): the state lives in sockets, the mock
  fleet and the nodes' state machines, so the run is re-flown from step 0 with the same seed
  (deterministic in lockstep), the replayed rows are checked against the checkpoint's, then the
  run goes on; a replay costs the time of the steps replayed;
* ``None`` (external autopilots, ArduPilot SITL, external planners: real time or other processes):
  no checkpoint is written and ``--resume`` is refused.

``checkpoint.pkl`` is a pickle: loading it runs code, so only resume folders you wrote yourself.
"""

from __future__ import annotations

import os
import pickle
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bridge.run.files import atomic_bytes
from bridge.run.result import RunRecorder

CHECKPOINT_NAME = "checkpoint.pkl"
FRAMES_NAME = "checkpoint.frames"
FORMAT = 3  # bumped when the pickled layout changes: older checkpoints are then refused


class CheckpointError(ValueError):
    """A checkpoint cannot be used (unreadable, another format, another run); the message says why."""


@dataclass
class Checkpoint:
    """A loaded checkpoint (see the module doc for each field)."""

    step: int
    recorder: RunRecorder
    frames: int  # valid frames in checkpoint.frames
    ground: object
    streams: object
    engine: object | None
    identity: dict


def planner_label(planner) -> str:
    """``module:Class`` of a planner object, as ``planner.kind`` would name it."""
    cls = type(planner)
    return f"{cls.__module__}:{cls.__qualname__}"


def _unpicklable_planner(engine) -> str | None:
    """Which of the engine's planners cannot be pickled (the usual culprit), if any."""
    for i, p in enumerate(getattr(engine, "planners", lambda: [])()):
        try:
            pickle.dumps(p, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:  # noqa: BLE001 - any reason pickle gives
            return f"UAV {i}'s planner {planner_label(p)} cannot be pickled ({type(exc).__name__}: {exc})"
    return None


class Checkpointer:
    """Writes the loop's state to ``path`` every ``every_steps`` steps (0 = never).

    Args:
        path: the checkpoint file (``RUN/checkpoint.pkl``).
        every_steps: steps between checkpoints (``output.checkpoint_steps``).
        identity: what names the run (compared on resume).
    """

    def __init__(self, path: Path, every_steps: int, identity: dict) -> None:
        self.path = Path(path)
        self.frames_path = self.path.with_name(FRAMES_NAME)
        self.frames_on_disk = 0  # frames of this run already in frames_path
        self.every = every_steps
        self.identity = identity
        self.written = 0
        self.last_step: int | None = None
        self.seconds = 0.0  # wall time spent pickling and writing (s)
        self.events: list[str] = []
        self.resumed: dict = {}

    def due(self, done: int, steps: int) -> bool:
        """True if a checkpoint is due after ``done`` of ``steps`` steps."""
        return self.every > 0 and (done % self.every == 0 or done == steps)

    def off(self, why: str) -> None:
        """No more checkpoints in this run (an event in summary.json says why)."""
        if self.every:
            self.events.append(why)
        self.every = 0

    def adopt(self, resume: Checkpoint) -> None:
        """Go on from a loaded checkpoint: its frames are on disk already."""
        self.frames_on_disk = resume.frames

    def save(self, step: int, recorder: RunRecorder, ground, streams, engine) -> None:
        """Write the checkpoint of ``step`` steps done. An unpicklable state turns checkpoints off
        (an event, not a failure); a write error keeps the previous checkpoint (an event)."""
        t0 = time.perf_counter()
        state = engine.snapshot() if getattr(engine, "resume_mode", None) == "snapshot" else None
        try:
            data = pickle.dumps({"format": FORMAT, "step": step, "recorder": recorder.state(frames=False),
                                 "frames": recorder.n_frames, "ground": ground, "streams": streams,
                                 "engine": state, "identity": self.identity}, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:  # noqa: BLE001 - a user's planner may hold anything (sockets, locks, lambdas)
            why = _unpicklable_planner(engine) or f"{type(exc).__name__}: {exc}"
            self.off(f"step {step}: checkpoints off, the run's state cannot be pickled: {why}")
            return
        try:
            self._append_frames(recorder)  # first: the pickle must never count frames not on disk
            atomic_bytes(self.path, data)
        except OSError as exc:
            self.events.append(f"step {step}: checkpoint not written ({exc}); the previous one is kept")
            return
        self.written += 1
        self.last_step = step
        self.seconds += time.perf_counter() - t0

    def _append_frames(self, recorder: RunRecorder) -> None:
        """Write the frames recorded since the last checkpoint after the ones on disk (and cut what
        a killed process may have appended beyond them)."""
        n = recorder.n_frames
        ground, uav = recorder.frames(self.frames_on_disk, n)
        per = _frame_floats(ground.shape[1], uav.shape[1])
        rows = np.concatenate([ground.reshape(len(ground), 2 * ground.shape[1]),
                               uav.reshape(len(uav), 2 * uav.shape[1])], axis=1)
        with open(self.frames_path, "r+b" if self.frames_on_disk and self.frames_path.exists() else "wb") as fh:
            fh.seek(self.frames_on_disk * per * 4)
            fh.write(rows.astype(np.float32).tobytes())
            fh.truncate()
            fh.flush()
            os.fsync(fh.fileno())
        self.frames_on_disk = n

    def info(self) -> dict:
        """summary.json's ``checkpoint`` block."""
        out = {"every_steps": self.every, "written": self.written, "last_step": self.last_step,
               "seconds": round(self.seconds, 3)}
        if self.events:
            out["events"] = list(self.events)
        if self.resumed:
            out["resumed"] = dict(self.resumed)
        return out


def _frame_floats(n_ground: int, n_uavs: int) -> int:
    return 2 * (n_ground + n_uavs)


def load_checkpoint(path: Path) -> Checkpoint:
    """Read ``path`` (and its frames file); raises :class:`CheckpointError` when it cannot be used."""
    path = Path(path)
    try:
        data = pickle.loads(path.read_bytes())
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no checkpoint") from None
    except Exception as exc:  # noqa: BLE001 - a truncated or foreign file: any unpickling error
        raise CheckpointError(f"{path}: unreadable checkpoint ({type(exc).__name__}: {exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{path}: checkpoint of another format (survnet version changed?)")
    st, n = data["recorder"], data["frames"]
    per = _frame_floats(st["n_ground"], st["n_uavs"])
    try:
        flat = np.fromfile(path.with_name(FRAMES_NAME), dtype=np.float32, count=n * per)
    except OSError as exc:
        raise CheckpointError(f"{path.with_name(FRAMES_NAME)}: unreadable ({exc})") from None
    if flat.size != n * per:
        raise CheckpointError(f"{path.with_name(FRAMES_NAME)}: {flat.size // per} frames, the checkpoint needs {n}")
    rows = flat.reshape(n, per)
    split = 2 * st["n_ground"]
    recorder = RunRecorder.from_state(st, rows[:, :split].reshape(n, st["n_ground"], 2),
                                      rows[:, split:].reshape(n, st["n_uavs"], 2))
    return Checkpoint(step=data["step"], recorder=recorder, frames=n, ground=data["ground"],
                      streams=data["streams"], engine=data["engine"], identity=data["identity"])


def identity_difference(saved: dict, wanted: dict, prefix: str = "") -> str | None:
    """The first dotted key whose value differs between two identities (None if equal)."""
    for key in sorted(set(saved) | set(wanted)):
        a, b = saved.get(key), wanted.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            found = identity_difference(a, b, f"{prefix}{key}.")
            if found:
                return found
        elif a != b:
            return f"{prefix}{key} (this run: {b!r}, the folder's: {a!r})"
    return None
