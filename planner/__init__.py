"""One planner per UAV: the paper's real-time GA, the static baseline, and survnet's relay planner.

A planner is built from its own parameters and random stream only (:func:`make_planner`) and sees
the world only through :class:`planner.types.Observation`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner.realtime_ga import GAParams, RealTimeGA
from planner.relay import RelayParams, RelayPlanner
from planner.static import StaticPlanner
from planner.types import Decision, LocalView, Observation, Planner, UavBroadcast

#: ``paper-ga``: the paper's real-time GA, literal; ``static``: hold the initial square (baseline);
#: ``relay``: survnet's connected-coverage planner (planner/relay.py).
PLANNER_KINDS = ("paper-ga", "static", "relay")


@dataclass(frozen=True)
class PlannerParams:
    """Which planner each UAV runs, and the settings of each kind."""

    kind: str = field(default="paper-ga", metadata={"choices": PLANNER_KINDS})
    ga: GAParams = field(default_factory=GAParams)
    relay: RelayParams = field(default_factory=RelayParams)

    def __post_init__(self) -> None:
        if self.kind not in PLANNER_KINDS:
            raise ValueError(f"unknown planner {self.kind!r}; choose one of {PLANNER_KINDS}")


def make_planner(params: PlannerParams, rng: np.random.Generator) -> Planner:
    """Build one UAV's planner from its settings and its own random stream (nothing else)."""
    if params.kind == "paper-ga":
        return RealTimeGA(params.ga, rng)
    if params.kind == "static":
        return StaticPlanner()
    return RelayPlanner(params.relay)


__all__ = [
    "PLANNER_KINDS", "PlannerParams", "GAParams", "RealTimeGA", "RelayParams", "RelayPlanner",
    "StaticPlanner", "Decision", "LocalView", "Observation", "Planner", "UavBroadcast", "make_planner",
]
