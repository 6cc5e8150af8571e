"""An example user planner: fly towards the centroid of the ground agents this UAV hears.

Run it in process or over MAVLink against the bundled mocks:

    survnet run scenarios/paper_boids.yaml --planner examples.centroid_planner:CentroidPlanner --steps 500
    survnet run scenarios/paper_boids.yaml --engine sitl --planner examples.centroid_planner:CentroidPlanner --steps 500

A planner class is built as ``Cls(params, rng)`` (the scenario's ``planner:`` section and this UAV's
own random stream) and is called every step with ``broadcast(view)`` then ``decide(obs)``. It sees
only its :class:`~planner.types.Observation`, exactly like the bundled planners.
"""

from __future__ import annotations

import numpy as np

from planner.types import Decision, LocalView, Observation, UavBroadcast, coverage_broadcast

SPEED_M_S = 2.0
ARRIVED_M = 20.0


class CentroidPlanner:
    """Greedy and deliberately simple: it ignores its neighbours, so it will break links."""

    def __init__(self, params, rng: np.random.Generator) -> None:
        self._rng = rng  # unused: this planner is deterministic

    def broadcast(self, view: LocalView) -> UavBroadcast:
        """Own position, velocity and coverage for the neighbours."""
        return coverage_broadcast(view)

    def decide(self, obs: Observation) -> Decision:
        """Head for the heard agents' centroid at 2 m/s; hover when there (or when hearing nobody)."""
        view = obs.local
        if view.ground_xy_m.shape[0] == 0:
            return Decision(np.zeros(2))
        offset = view.ground_xy_m.mean(axis=0) - view.position_xy_m
        distance = float(np.hypot(*offset))
        if distance < ARRIVED_M:
            return Decision(np.zeros(2))
        return Decision(SPEED_M_S * offset / distance, genes=np.array([SPEED_M_S]))
