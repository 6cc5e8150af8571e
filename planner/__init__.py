"""One planner per UAV: the paper's real-time GA, the static baseline, and survnet's own planners.

A planner is built from its own parameters and random stream only (:func:`make_planner`) and sees
the world only through :class:`planner.types.Observation`.
"""

from __future__ import annotations

import numpy as np

from planner.realtime_ga import GAParams, RealTimeGA
from planner.static import StaticPlanner
from planner.types import Decision, LocalView, Observation, Planner, UavBroadcast

PLANNER_KINDS = ("paper-ga", "static")


def make_planner(kind: str, params: GAParams, rng: np.random.Generator) -> Planner:
    """Build one UAV's planner.

    Args:
        kind: ``"paper-ga"`` (the paper's real-time GA) or ``"static"`` (hold position).
        params: GA settings (ignored by ``static``).
        rng: this UAV's own random stream.
    """
    if kind == "paper-ga":
        return RealTimeGA(params, rng)
    if kind == "static":
        return StaticPlanner()
    raise ValueError(f"unknown planner {kind!r}; choose one of {PLANNER_KINDS}")


__all__ = [
    "PLANNER_KINDS", "GAParams", "RealTimeGA", "StaticPlanner", "Decision", "LocalView",
    "Observation", "Planner", "UavBroadcast", "make_planner",
]
