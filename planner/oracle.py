"""The ceiling: a CENTRALIZED planner that sees the true ground swarm. Not a product planner.

It breaks decentralization on purpose, to measure how far a planner could get: one planner flies
all UAVs, sees every ground agent's true position and velocity, and is bound only by the UAVs'
speed limit and mobility (same kinematic step as every other planner). It therefore does not use
the per-UAV :class:`~planner.types.Planner` API at all; it has its own clearly separate interface,
:class:`CentralPlanner`, which only the in-process engine offers (``--planner oracle``; the sitl
engine refuses it, since no flight controller or radio could give a planner the truth).

Algorithm (docs/MODEL.md, "oracle"):

* every ``replan_steps`` steps, a whole-layout GA (:func:`planner.layout_search.search_layout`)
  over all UAVs, scored with the exact metric on the true ground predicted over ``horizons_s``;
* every step, each UAV in id order takes the reachable candidate move (hover, 16 headings at full
  and half speed, or straight to its target) that maximizes the exact metric one step ahead plus
  progress to its target, the UAVs before it having moved already (:func:`greedy_velocity`).
Nothing forces UAV-UAV links: the exact metric keeps a link only where it joins components, so
the oracle drops direct UAV-UAV links wherever ground agents bridge the UAVs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from groundsim.checks import check_fields
from planner.layout_search import SearchParams, greedy_velocity, make_snapshot, predict_bounce, search_layout, step_candidates


@dataclass(frozen=True)
class GroundTruth:
    """The whole world at one step, as only a central oracle may see it (field frame, m, m/s, s).

    Attributes:
        ground_xy_m, ground_velocity_xy_m_s: ``(N, 2)`` true ground state.
        uav_xy_m: ``(U, 2)`` true UAV positions.
        radio_range_m: R; ground_link_range_m: L; field_size_m: side; dt_s: step.
    """

    step: int
    time_s: float
    ground_xy_m: np.ndarray
    ground_velocity_xy_m_s: np.ndarray
    uav_xy_m: np.ndarray
    radio_range_m: float
    ground_link_range_m: float
    field_size_m: float
    dt_s: float


class CentralPlanner(Protocol):
    """A planner for all UAVs at once, fed the truth. Only for upper bounds."""

    def decide_all(self, truth: GroundTruth) -> np.ndarray:
        """``(U, 2)`` velocity setpoints, m/s."""
        ...


@dataclass(frozen=True)
class OracleParams:
    """``planner.oracle:`` keys.

    Attributes:
        replan_steps: steps between whole-layout searches.
        max_speed_m_s: UAV speed limit (the paper's speed gene bound, 5 m/s).
        search: the layout search and greedy settings (bigger population than ``swarm-ga``'s).
    """

    replan_steps: int = field(default=25, metadata={"min": 1})
    max_speed_m_s: float = field(default=5.0, metadata={"min": 0.0})
    search: SearchParams = field(default_factory=lambda: SearchParams(population=60, generations=30, w_lost=0.0))

    def __post_init__(self) -> None:
        check_fields(self)


class OraclePlanner:
    """The centralized ceiling (module doc). Draws only from its own ``rng``."""

    def __init__(self, params: OracleParams, rng: np.random.Generator) -> None:
        self.params = params
        self.rng = rng
        self.targets: np.ndarray | None = None
        self._cands = step_candidates(params.max_speed_m_s)

    def decide_all(self, truth: GroundTruth) -> np.ndarray:
        """``(U, 2)`` velocities for this step (module doc)."""
        p, sp = self.params, self.params.search
        uav = np.asarray(truth.uav_xy_m, dtype=np.float64)
        g_xy, g_vel = truth.ground_xy_m, truth.ground_velocity_xy_m_s
        f, r, link = truth.field_size_m, truth.radio_range_m, truth.ground_link_range_m
        if self.targets is None or truth.step % p.replan_steps == 0:
            snaps = [make_snapshot(predict_bounce(g_xy, g_vel, h, f), link) for h in sp.horizons_s]
            seeds = [] if self.targets is None else [self.targets]
            self.targets, _ = search_layout(snaps, uav, np.arange(len(uav)), seeds, r, f, sp, self.rng)
        nxt = make_snapshot(predict_bounce(g_xy, g_vel, truth.dt_s, f), link)
        layout = uav.copy()
        vel = np.zeros_like(uav)
        for i in range(len(uav)):
            vel[i] = greedy_velocity(nxt, layout, i, self.targets[i], self._cands, truth.dt_s, r, f, sp)
            layout[i] = uav[i] + vel[i] * truth.dt_s
        return vel
