"""The oracle's composition: the one observation model that hands a planner the ground truth.

``planner.kind: oracle`` (planner/oracle.py) is the labelled upper bound the decentralized planners
are measured against: one central planner that reads every ground agent's and UAV's true position.
It lives here, apart from the radio and the link models, because it is the exception to the rule
that a planner uses only what its UAV could know: a reader looking for what breaks that rule finds
it in one file. It is in-process only (kinematic UAVs; the config refuses it for sitl), so it sits
in the in-process package, not in the run layer both engines share.
"""

from __future__ import annotations

import numpy as np

from bridge.run.streams import RunStreams
from planner.oracle import GroundTruth, OraclePlanner
from planner.types import Decision


class CentralObservation:
    """The oracle's reading (``planner.kind: oracle``): the whole ground truth, one central planner.

    Not decentralized, by design: the ceiling the UAVs' own planners are measured against
    (planner/oracle.py). Only this composition hands a planner the truth.
    """

    def __init__(self, scenario, streams: RunStreams) -> None:
        self.sc = scenario
        self.central = make_central(scenario, streams)
        self.planners = [self.central]
        self._planned: np.ndarray | None = None   # the UAVs it planned last step (an operation's)

    def decide(self, t: int, ground, own_xy: np.ndarray, own_vel: np.ndarray,  # noqa: ARG002
               active=None) -> list[Decision]:
        """Every UAV's velocity from the oracle's plan on the true positions; with ``active`` ``(U,)``
        the oracle plans those UAVs only (the others hold: an operation's UAVs not on station)."""
        if active is None:
            return central_commands(self.central, self.sc, t, ground, own_xy)
        idx = np.flatnonzero(active)
        if not np.array_equal(idx, self._planned):
            # a UAV arrived, left or died: the oracle's layout (one target per UAV it plans) is for
            # another fleet, so it searches a new one at once (targets None = its first step)
            self.central.targets = None
            self._planned = idx
        out = [Decision(velocity_xy_m_s=np.zeros(2), genes=np.zeros(0)) for _ in range(len(own_xy))]
        if idx.size:
            for i, d in zip(idx, central_commands(self.central, self.sc, t, ground, own_xy[idx])):
                out[i] = d
        return out

    def fresh_planner(self, i: int, rng: np.random.Generator) -> None:  # noqa: ARG002
        """The oracle is one central planner: a UAV starting a sortie is simply planned by it."""


def make_central(scenario, streams) -> OraclePlanner:
    """The oracle, with the first planner stream (``planner.oracle`` settings)."""
    if scenario.planner.kind != "oracle":
        raise ValueError(f"no central planner {scenario.planner.kind!r}")
    return OraclePlanner(scenario.planner.oracle, streams.planners[0])


def central_commands(central: OraclePlanner, scenario, t: int, ground, uav_xy_m: np.ndarray) -> list[Decision]:
    """One step of the oracle on the truth: a Decision per UAV."""
    truth = GroundTruth(t, t * scenario.dt_s, ground.position_m.copy(), ground.velocity_m_s.copy(), uav_xy_m.copy(),
                        scenario.uav.radio_range_m, scenario.network.ground_link_range_m, scenario.field_size_m,
                        scenario.dt_s)
    vel = central.decide_all(truth)
    return [Decision(velocity_xy_m_s=v, genes=np.array([float(np.hypot(*v))])) for v in vel]
