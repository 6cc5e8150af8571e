"""The baseline every GA result is reported beside: UAVs hold their initial positions."""

from __future__ import annotations

import numpy as np

from planner.types import Decision, LocalView, Observation, UavBroadcast, coverage_broadcast


class StaticPlanner:
    """Commands zero velocity every step, so each UAV hovers where it started (the 300 x 300 square)."""

    def broadcast(self, view: LocalView) -> UavBroadcast:
        """Own position, velocity and coverage (neighbours' GA fitness may use it)."""
        return coverage_broadcast(view)

    def decide(self, obs: Observation) -> Decision:
        """Hold: a zero velocity setpoint."""
        return Decision(velocity_xy_m_s=np.zeros(2), genes=np.zeros(6))
