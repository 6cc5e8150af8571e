"""Checkpoints of a running run, and what ``survnet run --resume`` continues from.

Every ``output.checkpoint_steps`` steps (and once after start-up, and after the last step) the
step loop writes ``RUN/checkpoint.pkl`` atomically (:mod:`bridge.run.atomic`): one pickle of

* ``step``: the steps done (the loop continues at this step);
* ``recorder``: the :class:`~bridge.run.result.RunRecorder` rows so far (metrics, speed genes);
  its trajectory frames, most of the bytes, go to ``RUN/checkpoint.frames`` instead, append-only
  (raw float32, one frame after the other: ground and UAV positions, and in an operation each
  UAV's battery % and relief phase), so a checkpoint writes only the frames since the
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
Its first line is ``survnet-checkpoint <FORMAT> sha256:<hex>``, the digest of the pickle after
it, and the pickle holds the digest of the valid frames: a file truncated or altered afterwards is
refused (:class:`CheckpointError` naming it) before anything is unpickled.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bridge.run.atomic import atomic_bytes, sha256_hex
from bridge.run.result import RunRecorder

CHECKPOINT_NAME = "checkpoint.pkl"
FRAMES_NAME = "checkpoint.frames"
FORMAT = 5  # bumped when the layout changes: older checkpoints are then refused (5: the fleet frames)
_MAGIC = b"survnet-checkpoint "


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
    frames_sha: object = field(default=None, repr=False)  # hashlib sha256 of the valid frames' bytes


def planner_label(planner) -> str:
    """``module:Class`` of a planner object, as ``planner.kind`` would name it."""
    cls = type(planner)
    return f"{cls.__module__}:{cls.__qualname__}"


def _unpicklable_planner(engine) -> str | None:
    """Which of the engine's planners cannot be pickled (the usual culprit), if any."""
    for i, p in enumerate(engine.planners()):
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
        self._frames_sha = hashlib.sha256()  # of those frames' bytes, recorded in each checkpoint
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
        self._frames_sha = resume.frames_sha.copy()

    def save(self, step: int, recorder: RunRecorder, ground, streams, engine) -> None:
        """Write the checkpoint of ``step`` steps done. An unpicklable state turns checkpoints off
        (an event, not a failure); a write error keeps the previous checkpoint (an event)."""
        t0 = time.perf_counter()
        state = engine.snapshot() if engine.resume_mode == "snapshot" else None
        new_frames, frame_bytes = self._new_frames(recorder)
        frames_sha = self._frames_sha.copy()
        frames_sha.update(new_frames)
        try:
            data = pickle.dumps({"format": FORMAT, "step": step, "recorder": recorder.state(frames=False),
                                 "frames": recorder.n_frames, "frames_sha256": frames_sha.hexdigest(),
                                 "ground": ground, "streams": streams, "engine": state, "identity": self.identity},
                                protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:  # noqa: BLE001 - a user's planner may hold anything (sockets, locks, lambdas)
            why = _unpicklable_planner(engine) or f"{type(exc).__name__}: {exc}"
            self.off(f"step {step}: checkpoints off, the run's state cannot be pickled: {why}")
            return
        try:
            # first: the pickle must never count frames not on disk
            self._append_frames(new_frames, frame_bytes, recorder.n_frames)
            self._frames_sha = frames_sha
            atomic_bytes(self.path, _MAGIC + f"{FORMAT} {sha256_hex(data)}\n".encode() + data)
        except OSError as exc:
            self.events.append(f"step {step}: checkpoint not written ({exc}); the previous one is kept")
            return
        self.written += 1
        self.last_step = step
        self.seconds += time.perf_counter() - t0

    def _new_frames(self, recorder: RunRecorder) -> tuple[bytes, int]:
        """The frames recorded since the last checkpoint as they go to the frames file (float32
        rows), and the bytes of one frame."""
        start, stop = self.frames_on_disk, recorder.n_frames
        ground, uav = recorder.frames(start, stop)
        parts = [ground.reshape(len(ground), 2 * ground.shape[1]), uav.reshape(len(uav), 2 * uav.shape[1])]
        if recorder.operation:  # phases (small integers) are exact as float32
            parts += [a.astype(np.float32) for a in recorder.fleet_frames(start, stop)]
        rows = np.concatenate(parts, axis=1)
        return rows.astype(np.float32).tobytes(), 4 * _frame_floats(ground.shape[1], uav.shape[1], recorder.operation)

    def _append_frames(self, data: bytes, frame_bytes: int, n: int) -> None:
        """Write ``data`` (the frames since the last checkpoint) after the frames on disk, ``n`` in
        all then (and cut what a killed process may have appended beyond them)."""
        with open(self.frames_path, "r+b" if self.frames_on_disk and self.frames_path.exists() else "wb") as fh:
            fh.seek(self.frames_on_disk * frame_bytes)
            fh.write(data)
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


def _frame_floats(n_ground: int, n_uavs: int, operation: bool) -> int:
    """float32 values of one frame: positions, and an operation's phase and battery per UAV."""
    return 2 * (n_ground + n_uavs) + (2 * n_uavs if operation else 0)


def load_checkpoint(path: Path) -> Checkpoint:
    """Read ``path`` (and its frames file), checking both digests first; raises
    :class:`CheckpointError` (naming the file) when it cannot be used."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no checkpoint") from None
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot read ({exc.strerror or exc})") from None
    head, newline, payload = raw.partition(b"\n")
    fields = head[len(_MAGIC):].split(b" ") if head.startswith(_MAGIC) else []
    if len(fields) != 2 or not newline:
        raise CheckpointError(f"{path}: not a checkpoint of this survnet version (or corrupt)")
    if fields[0] != str(FORMAT).encode():
        raise CheckpointError(f"{path}: checkpoint of another format (survnet version changed?)")
    if fields[1] != sha256_hex(payload).encode():
        raise CheckpointError(f"{path}: corrupt: its contents do not match its sha256 (truncated or altered)")
    try:  # the digest matched: a pickle this survnet wrote (only a wrong layout can fail from here)
        data = pickle.loads(payload)
        st, n = data["recorder"], int(data["frames"])
        n_ground, n_uavs = int(st["n_ground"]), int(st["n_uavs"])
        step, wanted_sha = int(data["step"]), data["frames_sha256"]
        operation = RunRecorder.state_is_operation(st)
    except Exception as exc:  # noqa: BLE001 - any unpickling or layout error
        raise CheckpointError(f"{path}: unreadable checkpoint ({type(exc).__name__}: {exc})") from None
    rows, frames_sha = _read_frames(path.with_name(FRAMES_NAME), n, _frame_floats(n_ground, n_uavs, operation),
                                    wanted_sha)
    g, u = 2 * n_ground, 2 * (n_ground + n_uavs)  # where the UAVs' positions, then the fleet's columns start
    try:
        fleet = (rows[:, u:u + n_uavs].astype(np.int8), rows[:, u + n_uavs:].copy()) if operation else None
        recorder = RunRecorder.from_state(st, rows[:, :g].reshape(n, n_ground, 2),
                                          rows[:, g:u].reshape(n, n_uavs, 2), fleet)
    except Exception as exc:  # noqa: BLE001 - a layout error
        raise CheckpointError(f"{path}: unreadable checkpoint ({type(exc).__name__}: {exc})") from None
    return Checkpoint(step=step, recorder=recorder, frames=n, ground=data["ground"], streams=data["streams"],
                      engine=data["engine"], identity=data["identity"], frames_sha=frames_sha)


def _read_frames(path: Path, n: int, per: int, wanted_sha: str):
    """The first ``n`` frames of ``path`` as ``(n, per)`` float32 rows, and the sha256 object of
    their bytes (checked against ``wanted_sha``). Bytes after them (appended by a process killed
    after its last checkpoint) are not read."""
    try:
        with open(path, "rb") as fh:
            data = fh.read(n * per * 4)
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if len(data) != n * per * 4:
        raise CheckpointError(f"{path}: truncated: {len(data) // (per * 4)} frames, the checkpoint needs {n}")
    sha = hashlib.sha256(data)
    if sha.hexdigest() != wanted_sha:
        raise CheckpointError(f"{path}: corrupt: its frames do not match the checkpoint's sha256 (altered)")
    return np.frombuffer(data, dtype=np.float32).reshape(n, per), sha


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
