"""The in-process engine: ground swarm, planners and UAV motion called directly, for fast runs.

One step (two-phase, so results do not depend on UAV order):

1. every UAV builds its :class:`~planner.types.LocalView` (own state + ground agents within R) and
   its broadcast;
2. the radio delivers each broadcast to the UAVs within R of the sender;
3. every planner decides a velocity from its :class:`~planner.types.Observation` alone;
4. UAVs and ground agents move from the same snapshot; metrics are taken on the new positions.

Row t of the outputs is the state after step t (t = 1..T).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from bridge.config import Scenario
from groundsim import boids
from groundsim.metrics import step_metrics
from groundsim.telemetry import agents_in_range
from planner import CENTRAL_KINDS, make_planner
from planner.types import Decision, make_local_view, make_observation
from bridge.picture_radio import PayloadRadio, central_commands, make_central


@dataclass(frozen=True)
class RunStreams:
    """Independent random streams of one run, all spawned from the scenario's single seed."""

    ground_init: np.random.Generator
    ground_motion: np.random.Generator
    world_noise: np.random.Generator
    planners: tuple[np.random.Generator, ...]


def spawn_streams(seed: int, n_uavs: int) -> RunStreams:
    """Spawn the run's streams from ``np.random.SeedSequence(seed)``.

    The first four children are fixed roles, and the planners' streams hang off the fourth, so
    adding a UAV never changes the ground swarm's draws.
    """
    root = np.random.SeedSequence(seed)
    ground_init, ground_motion, world_noise, planners_root = root.spawn(4)
    return RunStreams(
        ground_init=np.random.default_rng(ground_init),
        ground_motion=np.random.default_rng(ground_motion),
        world_noise=np.random.default_rng(world_noise),
        planners=tuple(np.random.default_rng(s) for s in planners_root.spawn(n_uavs)),
    )


def initial_uav_positions(n_uavs: int, square_m: float, field_size_m: float) -> np.ndarray:
    """``(U, 2)`` start positions: the corners of a ``square_m`` square centred on the field.

    The paper's 4 UAVs start as a 300 x 300 square at the centre. Further UAVs (if any) go on
    the same square's edges, evenly spaced, so the airborne network starts connected.
    """
    c = field_size_m / 2.0
    h = square_m / 2.0
    corners = np.array([[c - h, c - h], [c - h, c + h], [c + h, c + h], [c + h, c - h]])
    if n_uavs <= 4:
        return corners[:n_uavs].copy()
    t = np.arange(n_uavs) * 4.0 / n_uavs  # position along the perimeter in edge units
    edge = t.astype(int)
    frac = (t - edge)[:, None]
    return corners[edge] + frac * (corners[(edge + 1) % 4] - corners[edge])


@dataclass
class RunResult:
    """What a run produced. Arrays cover the steps actually run (fewer if interrupted)."""

    steps_done: int
    partial: bool
    wall_time_s: float
    components: np.ndarray
    largest: np.ndarray
    second: np.ndarray
    third: np.ndarray
    coverage: np.ndarray
    uav_speed_gene: np.ndarray  # (T, U) active speed gene (m/s); 0 for non-GA planners
    record_steps: np.ndarray  # (T_rec,) step numbers of the recorded frames
    ground_xy: np.ndarray  # (T_rec, N, 2) float32
    uav_xy: np.ndarray  # (T_rec, U, 2) float32
    extra: dict = field(default_factory=dict)


class RunRecorder:
    """Collects one run's per-step metrics and strided trajectory frames; every engine uses it.

    Args:
        steps: steps planned; n_ground, n_uavs: array widths; stride: record every ``stride`` steps.
    """

    METRICS = ("components", "largest", "second", "third", "coverage")

    def __init__(self, steps: int, n_ground: int, n_uavs: int, stride: int) -> None:
        self.stride = stride
        n_rec = steps // stride
        self._ground = np.zeros((n_rec, n_ground, 2), dtype=np.float32)
        self._uav = np.zeros((n_rec, n_uavs, 2), dtype=np.float32)
        self._cols = {k: np.zeros(steps, dtype=np.int64) for k in self.METRICS}
        self.speed_gene = np.zeros((steps, n_uavs))
        self.done = 0
        self._start = time.perf_counter()

    def record(self, t: int, metrics, ground_xy_m: np.ndarray, uav_xy_m: np.ndarray) -> None:
        """Store step ``t``'s metrics (a StepMetrics) and, on stride steps, the positions (metres)."""
        for k in self.METRICS:
            self._cols[k][t] = getattr(metrics, k)
        if (t + 1) % self.stride == 0:
            self._ground[(t + 1) // self.stride - 1] = ground_xy_m
            self._uav[(t + 1) // self.stride - 1] = uav_xy_m
        self.done = t + 1

    def result(self, partial: bool, extra: dict | None = None) -> "RunResult":
        """The :class:`RunResult` of the steps recorded so far."""
        done = self.done
        n_kept = done // self.stride
        cols = {k: v[:done] for k, v in self._cols.items()}
        return RunResult(
            steps_done=done,
            partial=partial or done < len(self.speed_gene),
            wall_time_s=time.perf_counter() - self._start,
            uav_speed_gene=self.speed_gene[:done],
            record_steps=np.arange(1, n_kept + 1) * self.stride,
            ground_xy=self._ground[:n_kept],
            uav_xy=self._uav[:n_kept],
            extra=extra or {},
            **cols,
        )


def run_inprocess(
    scenario: Scenario,
    steps: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> RunResult:
    """Run a scenario in process.

    Args:
        scenario: validated scenario (its seed fixes the run).
        steps: number of steps (default: ``scenario.steps``).
        progress: called with the number of steps just completed (for a progress bar).

    Returns:
        A :class:`RunResult`; on KeyboardInterrupt the steps computed so far, with ``partial=True``.
    """
    if scenario.uav.mobility == "multicopter":
        # The SITL vehicle and observation path, called directly (bridge/sitl/direct.py); the
        # kinematic/truth path below stays the default the paper's results are reported on.
        from bridge.sitl.direct import run_multicopter

        return run_multicopter(scenario, steps, progress)
    steps = scenario.steps if steps is None else steps
    gp = scenario.ground
    n_uavs = scenario.uav.n_uavs
    radio = scenario.uav.radio_range_m
    dt = scenario.dt_s
    streams = spawn_streams(scenario.seed, n_uavs)
    ground = boids.initial_state(gp, streams.ground_init)
    uav_xy = initial_uav_positions(n_uavs, scenario.uav.initial_square_m, scenario.field_size_m)
    uav_vel = np.zeros_like(uav_xy)
    central = make_central(scenario, streams) if scenario.planner.kind in CENTRAL_KINDS else None
    planners = [] if central else [make_planner(scenario.planner, streams.planners[i]) for i in range(n_uavs)]
    ground_ids = np.arange(gp.n_agents)
    air = PayloadRadio(scenario, n_uavs)  # range, latency, loss and the payload budget

    rec = RunRecorder(steps, gp.n_agents, n_uavs, scenario.output.record_stride)
    partial = False
    try:
        for t in range(steps):
            views = []
            for i in range(n_uavs if central is None else 0):
                heard = agents_in_range(ground.position_m, uav_xy[i], radio)
                views.append(make_local_view(
                    i, t, t * dt, uav_xy[i], uav_vel[i], ground.position_m[heard],
                    ground.velocity_m_s[heard], ground_ids[heard], radio, scenario.field_size_m, dt,
                    air.budget_bytes_s,
                ))
            if central is not None:
                decisions = central_commands(central, scenario, t, ground, uav_xy)
            else:
                received = air.exchange(t * dt, [p.broadcast(v) for p, v in zip(planners, views)], uav_xy)
                decisions: list[Decision] = [
                    planners[i].decide(make_observation(views[i], received[i])) for i in range(n_uavs)
                ]
            command = np.array([d.velocity_xy_m_s for d in decisions]).reshape(n_uavs, 2)
            command = np.where(np.isfinite(command), command, 0.0)
            for i, d in enumerate(decisions):
                if d.genes.size:
                    rec.speed_gene[t, i] = d.genes[0]
            uav_xy = uav_xy + command * dt
            uav_vel = command
            ground = boids.step(ground, gp, streams.ground_motion)
            m = step_metrics(ground.position_m, uav_xy, scenario.network.ground_link_range_m, radio)
            rec.record(t, m, ground.position_m, uav_xy)
            if progress is not None:
                progress(1)
    except KeyboardInterrupt:
        partial = True
    return rec.result(partial)
