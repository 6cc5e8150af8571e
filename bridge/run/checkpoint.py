"""Checkpoints of a running run, and what ``survnet run --resume`` continues from.

Every ``output.checkpoint_steps`` steps (and once after start-up, and after the last step) the
step loop writes ``RUN/checkpoint.pkl`` atomically (:mod:`bridge.run.files`): one pickle of

* ``step``: the steps done (the loop continues at this step);
* ``recorder``: the :class:`~bridge.run.result.RunRecorder` rows so far (metrics, speed genes,
  trajectory frames);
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

import pickle
import time
from dataclasses import dataclass
from pathlib import Path

from bridge.run.files import atomic_bytes

CHECKPOINT_NAME = "checkpoint.pkl"
FORMAT = 1  # bumped when the pickled layout changes: older checkpoints are then refused


class CheckpointError(ValueError):
    """A checkpoint cannot be used (unreadable, another format, another run); the message says why."""


@dataclass
class Checkpoint:
    """A loaded checkpoint (see the module doc for each field)."""

    step: int
    recorder: object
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

    def save(self, step: int, recorder, ground, streams, engine) -> None:
        """Write the checkpoint of ``step`` steps done. An unpicklable state turns checkpoints off
        (an event, not a failure); a write error keeps the previous checkpoint (an event)."""
        t0 = time.perf_counter()
        state = engine.snapshot() if getattr(engine, "resume_mode", None) == "snapshot" else None
        try:
            data = pickle.dumps({"format": FORMAT, "step": step, "recorder": recorder, "ground": ground,
                                 "streams": streams, "engine": state, "identity": self.identity},
                                protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:  # noqa: BLE001 - a user's planner may hold anything (sockets, locks, lambdas)
            why = _unpicklable_planner(engine) or f"{type(exc).__name__}: {exc}"
            self.off(f"step {step}: checkpoints off, the run's state cannot be pickled: {why}")
            return
        try:
            atomic_bytes(self.path, data)
        except OSError as exc:
            self.events.append(f"step {step}: checkpoint not written ({exc}); the previous one is kept")
            return
        self.written += 1
        self.last_step = step
        self.seconds += time.perf_counter() - t0

    def info(self) -> dict:
        """summary.json's ``checkpoint`` block."""
        out = {"every_steps": self.every, "written": self.written, "last_step": self.last_step,
               "seconds": round(self.seconds, 3)}
        if self.events:
            out["events"] = list(self.events)
        if self.resumed:
            out["resumed"] = dict(self.resumed)
        return out


def load_checkpoint(path: Path) -> Checkpoint:
    """Read ``path``; raises :class:`CheckpointError` when it cannot be used."""
    try:
        data = pickle.loads(Path(path).read_bytes())
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no checkpoint") from None
    except Exception as exc:  # noqa: BLE001 - a truncated or foreign file: any unpickling error
        raise CheckpointError(f"{path}: unreadable checkpoint ({type(exc).__name__}: {exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{path}: checkpoint of another format (survnet version changed?)")
    return Checkpoint(step=data["step"], recorder=data["recorder"], ground=data["ground"],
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
