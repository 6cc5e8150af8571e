"""Faults injected into a sitl run (tests and fault drills): which UAV, at which mission step."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Faults:
    """Faults to inject (tests): step -> list of UAV ids.

    Attributes:
        kill_planner: planner of UAV i killed (links closed) at this step...
        restart_planner: ...and a fresh one started at this step (same seed stream, new tracker).
        drop_link: UAV i's autopilot link closed at this step and reconnected at the next.
        lose_uav: UAV i lost for good at this step (its planner stops, the vehicle is left to its
            failsafe; it no longer relays in the metrics).
    """

    kill_planner: dict[int, list[int]] = field(default_factory=dict)
    restart_planner: dict[int, list[int]] = field(default_factory=dict)
    drop_link: dict[int, list[int]] = field(default_factory=dict)
    lose_uav: dict[int, list[int]] = field(default_factory=dict)
