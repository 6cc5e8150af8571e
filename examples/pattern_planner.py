"""An open-loop planner: every UAV flies the same velocity schedule, whatever it observes.

Used by ``benchmarks/mock_vs_ardupilot.py`` to compare the mock's flight dynamics with ArduCopter
SITL's: with a closed-loop planner, centimetre differences in reported positions change discrete
decisions and the runs part for reasons that are not the vehicle's. The schedule (field frame,
x north, y east, m/s, one entry per ``SEGMENT_S`` seconds of mission time) has steps up and down
in speed, a reversal, a 10 m/s leg and a stop, repeated.

    survnet run scenarios/paper_boids.yaml --planner examples.pattern_planner:PatternPlanner --steps 120
"""

from __future__ import annotations

import numpy as np

from planner.types import Decision, LocalView, Observation, UavBroadcast, coverage_broadcast

SEGMENT_S = 10.0
SCHEDULE_M_S = ((5.0, 0.0), (0.0, 5.0), (-5.0, 0.0), (0.0, 0.0), (0.0, -10.0), (0.0, 0.0),
                (2.0, 2.0), (0.0, 5.0))


class PatternPlanner:
    """The same open-loop velocity schedule for every UAV (deterministic, observation-free)."""

    def __init__(self, params, rng: np.random.Generator) -> None:
        self._rng = rng  # unused

    def broadcast(self, view: LocalView) -> UavBroadcast:
        """Own state, as every planner sends."""
        return coverage_broadcast(view)

    def decide(self, obs: Observation) -> Decision:
        """The schedule's velocity at this step's mission time (m/s)."""
        k = int(obs.local.time_s // SEGMENT_S) % len(SCHEDULE_M_S)
        v = np.array(SCHEDULE_M_S[k])
        return Decision(v, genes=np.array([float(np.hypot(*v))]))
