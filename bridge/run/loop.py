"""The one step loop behind every engine.

An engine is a composition of a vehicle model and an observation model (in process) or of
autopilots over MAVLink (sitl); the loop does what every run does, in one place:

1. ``engine.step(t, ground)``: the planners decide from what their UAVs can know at step ``t`` and
   the vehicles fly ``dt`` (returns each UAV's active speed gene, 0 where none);
2. the ground swarm steps (two-phase boids, its own stream);
3. metrics on the truth: ground agents' new positions, the relays' positions as ``engine.truth_xy()``
   (each metric as :mod:`bridge.run.metrics` declares it);
4. record (every step's metrics, every ``record_stride``-th positions and, in an operation, each
   UAV's phase and battery), ``on_step``, progress.

Ctrl-C / SIGTERM (``KeyboardInterrupt``) and any failure end the mission the same safe way:
``engine.abort()`` lands what can be landed, what was computed is kept, the result is partial, and
a failure's one-line reason is ``extra["failure"]`` (with where: ``at step T: ...``) and
``extra["error"]`` (the exception alone). :class:`RunRefused` (the run could not start
as asked, e.g. external planners that never came) is raised instead, with nothing to keep.

Checkpoints and resume (:mod:`bridge.run.checkpoint`): with a :class:`Checkpointer`, the loop
writes its whole state after start-up, every ``every_steps`` steps and after the last step; with a
loaded :class:`Checkpoint` it resumes as the engine's ``resume_mode`` allows (``"snapshot"``:
restore and go on; ``"replay"``: re-run from step 0, check the replayed rows, go on; ``None``: refused).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Protocol

import numpy as np

from bridge.models.operations import fleet_size, flies_operation
from bridge.run.checkpoint import Checkpoint, Checkpointer
from bridge.run.errors import one_line
from bridge.run.metrics import StepInputs, step_row
from bridge.run.result import FleetFrame, RunRecorder, RunResult
from bridge.run.streams import RunStreams
from groundsim import boids
from groundsim.metrics import step_metrics


class RunRefused(RuntimeError):
    """The run could not start as asked (nothing was flown; the CLI writes nothing)."""


class NothingToFly(RuntimeError):
    """The engine has no vehicle left (every UAV lost): the run fails at once, partial, as any
    failure. The message is the whole reason (no type name): ``at step T: every UAV lost (...)``."""


class RunFailed(RuntimeError):
    """A run ended by a failure (raised by callers that want an exception, e.g. a sweep worker);
    the message is the failure's one line."""


class Engine(Protocol):
    """Everything the step loop, the checkpoints and the CLI call on an engine, resuming included
    (see the module doc for the order of calls). Nothing else is asked of an engine, and nothing
    is probed: an engine that cannot resume says so with ``resume_mode = None``.
    """

    #: how a checkpointed run of this engine resumes: ``"snapshot"`` (:meth:`snapshot` /
    #: :meth:`restore`), ``"replay"`` (re-run from step 0 and check) or None (it cannot)
    resume_mode: str | None

    def start(self) -> None:
        """Bring the vehicles to the start of the mission (sitl: connect, arm, take off)."""

    def step(self, t: int, ground) -> np.ndarray:
        """Plan and fly step ``t`` from the ground's step-``t`` state; ``(U,)`` speed genes."""

    def truth_xy(self) -> np.ndarray:
        """``(U, 2)`` UAV positions the metrics use (metres)."""

    def relays(self) -> np.ndarray:
        """``(U,)`` bool: UAVs that exist and relay (a lost UAV does not)."""

    def fleet_phases(self) -> np.ndarray | None:
        """``(U,)`` each UAV's relief phase (-1 lost) when the engine flies an operation, else None."""

    def fleet_battery_pct(self) -> np.ndarray | None:
        """``(U,)`` each UAV's battery left (%, its own count; nan: not known) when the engine flies
        an operation (:meth:`fleet_phases` not None), else None."""

    def finish(self) -> None:
        """End the mission normally (sitl: land, if asked)."""

    def abort(self) -> None:
        """End the mission after an interrupt or failure: land or make safe what can be reached."""

    def close(self) -> None:
        """Release everything (sockets, processes); idempotent."""

    def extra(self, steps_done: int) -> dict:
        """Engine-specific results (events, alive counts, ...): :attr:`RunResult.extra`."""

    def snapshot(self) -> object:
        """``resume_mode == "snapshot"`` only: the engine's whole state, picklable (a checkpoint)."""

    def restore(self, state: object) -> None:
        """``resume_mode == "snapshot"`` only: take over a :meth:`snapshot`'s state."""

    def planners(self) -> list:
        """The planner objects whose state a snapshot pickles (to name one that cannot be)."""

    def resume_how(self) -> str:
        """How ``--resume`` continues this run, for the console (``"by snapshot"``)."""

    def summary_block(self, extra: dict) -> dict | None:
        """What of ``extra`` (the result's) goes into ``summary.json``, under which key; None: nothing."""

    def console_lines(self, extra: dict) -> list[str]:
        """Lines the CLI prints under a run's result line (faults that did not stop the run)."""


OnStep = Callable[[int, np.ndarray, np.ndarray, dict, "FleetFrame | None"], None]


@dataclass(frozen=True)
class RunHooks:
    """What a caller plugs into a run, one value for every engine and the loop (all optional).

    Args:
        progress: called with the number of steps just completed (a progress bar).
        on_step: called ``(step, ground_xy (N, 2), uav_xy (U, 2), metrics, fleet)`` after each step
            (``metrics``: the step's row, ``{name: value}`` of :data:`bridge.run.metrics.METRICS`;
            ``fleet``: an operation's :class:`~bridge.run.result.FleetFrame`, else None), ``step``
            counted from 1 as the rows of metrics.csv (the live view); it must not block.
        announce: sitl with external planners: gets ``{uav: {"autopilot", "ground", "radio": url}}``,
            the URLs each outside planner must be given, before the world waits for them.
        checkpoint: writes the loop's state to the run folder (None: no checkpoints).
        resume: a loaded checkpoint of this run to continue from (``survnet run --resume``).
        out_dir: the run folder (sitl: tlogs, launched SITLs' folders); None: nothing written there.
    """

    progress: Callable[[int], None] | None = None
    on_step: OnStep | None = None
    announce: Callable[[dict], None] | None = None
    checkpoint: Checkpointer | None = None
    resume: Checkpoint | None = None
    out_dir: Path | None = None


NO_HOOKS = RunHooks()


def run_loop(scenario, engine: Engine, streams: RunStreams, steps: int | None = None,
             hooks: RunHooks = NO_HOOKS) -> RunResult:
    """Run ``engine`` for ``steps`` steps of ``scenario`` (default: its own) through the one loop.

    Args:
        streams: the run's streams (the engine was built from the same ones).
        hooks: progress, on_step, checkpoint and resume are the loop's (see :class:`RunHooks`;
            resume: see the module doc); announce and out_dir were the engine's to use.

    Returns:
        The :class:`RunResult`; partial after an interrupt or a failure (``extra["failure"]``).

    Raises:
        RunRefused: the engine could not start as asked, or cannot resume.
    """
    sc = scenario
    progress, on_step, checkpoint, resume = hooks.progress, hooks.on_step, hooks.checkpoint, hooks.resume
    steps = sc.steps if steps is None else steps
    gp = sc.ground
    ground = boids.initial_state(gp, streams.ground_init)
    rec = RunRecorder(steps, gp.n_agents, fleet_size(sc), sc.output.record_stride, flies_operation(sc))
    t0, replay_to = 0, 0
    if resume is not None or checkpoint is not None:
        t0, replay_to, rec, ground, streams = _resume(engine, checkpoint, resume, rec, ground, streams)
    link_range_m, radio_range_m = sc.network.ground_link_range_m, sc.uav.radio_range_m
    partial, failure, error, started = False, None, None, False
    try:
        engine.start()
        started = True
        if t0 == 0 and replay_to == 0 and checkpoint is not None and checkpoint.every:
            checkpoint.save(0, rec, ground, streams, engine)  # marks the folder as this run's at once
        if t0 and progress is not None:
            progress(t0)
        for t in range(t0, steps):
            rec.speed_gene[t] = engine.step(t, ground)
            ground = boids.step(ground, gp, streams.ground_motion)
            uav_xy = engine.truth_xy()
            relays = engine.relays()
            m = step_metrics(ground.position_m, uav_xy[relays], link_range_m, radio_range_m)
            phases = engine.fleet_phases()
            fleet = None if phases is None else FleetFrame(phases, engine.fleet_battery_pct())
            row = step_row(StepInputs(m, ground.position_m, uav_xy, relays, phases))
            rec.record(t, row, ground.position_m, uav_xy, fleet)
            if t + 1 == replay_to:
                _check_replay(rec, ground, resume, checkpoint)
            if checkpoint is not None and t + 1 > replay_to and checkpoint.due(t + 1, steps):
                checkpoint.save(t + 1, rec, ground, streams, engine)
            if on_step is not None:
                on_step(t + 1, ground.position_m, uav_xy, row, fleet)
            if progress is not None:
                progress(1)
        engine.finish()
    except KeyboardInterrupt:
        partial = True
        _safely(engine.abort)
    except RunRefused:
        _safely(engine.abort)
        engine.close()
        raise
    except Exception as exc:  # noqa: BLE001 - any failure: make the vehicles safe, keep what was computed
        partial = True
        if not _from_interrupt(exc):
            error = failure_line(exc)
            failure = f"at {f'step {rec.done + 1}' if started else 'start-up'}: {error}"
        _safely(engine.abort)
    finally:
        engine.close()
    extra = engine.extra(rec.done)
    if failure is not None:
        extra["failure"], extra["error"] = failure, error
    result = rec.result(partial, extra=extra)
    result.summary_block = engine.summary_block(extra)
    if checkpoint is not None:
        result.checkpoint = checkpoint.info()
    return result


def _resume(engine: Engine, checkpoint: Checkpointer | None, resume: Checkpoint | None, rec: RunRecorder,
            ground, streams: RunStreams) -> tuple:
    """Where the loop starts, as the engine's ``resume_mode`` allows (module doc).

    Returns ``(t0, replay_to, recorder, ground, streams)``: the first step to compute, the step a
    replay must reach before checkpoints resume (0: none), and the state to go on with.
    """
    mode = engine.resume_mode
    if resume is not None and mode is None:
        engine.close()
        raise RunRefused("this engine cannot resume (external autopilots or planners fly in real time)")
    if checkpoint is not None and mode is None:
        checkpoint.off("checkpoints off: external autopilots or planners cannot be resumed")
    if resume is None:
        return 0, 0, rec, ground, streams
    if checkpoint is not None:
        checkpoint.resumed = {"from_step": resume.step, "mode": mode}
        checkpoint.adopt(resume)
    if mode == "replay":
        return 0, resume.step, rec, ground, streams
    engine.restore(resume.engine)
    return resume.step, 0, resume.recorder, resume.ground, resume.streams


def _check_replay(rec: RunRecorder, ground, resume: Checkpoint, checkpoint: Checkpointer | None) -> None:
    """A replay reached the checkpoint's step: its rows and ground state must be the checkpoint's.

    A difference is an event, not a failure: the folder is rewritten from this replay alone, so
    its files stay one consistent run; the event says the earlier process computed other numbers.
    """
    saved, now = resume.recorder.rows(resume.step), rec.rows(resume.step)
    same = all(np.array_equal(saved[k], now[k]) for k in now)
    same = same and np.array_equal(resume.ground.position_m, ground.position_m)
    if checkpoint is not None:
        checkpoint.resumed["replay_matches_checkpoint"] = bool(same)
        if not same:
            checkpoint.frames_on_disk = 0  # the frames file holds the other numbers: rewrite it whole
            checkpoint.events.append(f"step {resume.step}: the replay differs from the checkpoint; "
                                     "the outputs are the replay's")


def failure_line(exc: BaseException) -> str:
    """:func:`~bridge.run.errors.one_line` of a run's failure; a :class:`NothingToFly` is its message alone."""
    if isinstance(exc, NothingToFly) and str(exc).strip():
        return str(exc).strip().splitlines()[0]
    return one_line(exc)


def _from_interrupt(exc: BaseException) -> bool:
    """True when ``exc`` only wraps a Ctrl-C or SIGTERM: a KeyboardInterrupt raised while a numba
    kernel was being called comes back as ``SystemError: ... returned a result with an exception
    set`` whose cause is the interrupt. The user asked to stop; that is not a failure."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _safely(fn: Callable[[], None]) -> None:
    """Make safe after an interrupt or failure; a second failure, or a second Ctrl-C that cuts the
    landing short, must not hide the first or lose what was computed."""
    try:
        fn()
    except (Exception, KeyboardInterrupt):  # noqa: BLE001
        pass
