"""In-process hooks for survnet's planners: the radio that carries shared-picture payloads, and the oracle.

The in-process engine's compositions (bridge/inprocess/engine.py) call these:

* :class:`PayloadRadio`: every broadcast goes through :class:`bridge.models.radio.RadioModel` (range R
  on true UAV positions, ``sitl.radio.latency_s``, ``sitl.radio.loss``), after its payload is cut
  to the sender's token bucket (``sitl.radio.budget_bytes_s``, :func:`planner.picture.enforce_budget`).
  With latency and loss 0 it delivers exactly what the original in-process radio did.
* :func:`make_central` / :func:`central_commands`: the centralized oracle (planner/oracle.py), which
  alone is handed the ground truth.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from bridge.models.radio import RadioModel
from bridge.run.streams import world_streams
from planner.oracle import GroundTruth, OraclePlanner
from planner.picture import RadioBudget, enforce_budget
from planner.types import Decision, UavBroadcast


class PayloadRadio:
    """The in-process radio (module doc). ``exchange`` returns, per receiver, the broadcasts it hears."""

    def __init__(self, scenario, n_uavs: int) -> None:
        params = scenario.sitl.radio
        self.budget_bytes_s = params.budget_bytes_s
        self.range_m = scenario.uav.radio_range_m
        self.model = RadioModel(params, n_uavs, world_streams(scenario.seed).radio)
        self.budgets = [RadioBudget(params.budget_bytes_s, _burst_s(scenario)) for _ in range(n_uavs)]
        self.n = n_uavs

    def exchange(self, time_s: float, broadcasts: list[UavBroadcast], uav_xy_m: np.ndarray,
                 ground=None) -> list[list[UavBroadcast]]:
        """Cut payloads to budget, send every broadcast (senders in id order), deliver what is due.

        ``ground``: ``(ground_xy_m, ground_link_m)`` for ``sitl.radio.ground_relay``.
        """
        sent = {}
        for i, b in enumerate(broadcasts):
            if b.payload is not None:
                cut = enforce_budget(b.payload, self.budgets[i], time_s)
                if cut is not b.payload:  # usually the planner kept within its budget: nothing cut
                    b = dataclasses.replace(b, payload=cut)
            sent[i] = b
        self.model.send_all(time_s, sent, uav_xy_m, self.range_m, ground=ground)
        received: list[list[UavBroadcast]] = [[] for _ in range(self.n)]
        for receiver, _sender, b in self.model.deliver(time_s):
            received[receiver].append(b)
        return received


def _burst_s(scenario) -> float:
    """The bucket depth the planners assume (planner.swarm.burst_s), so engine and planner agree."""
    return scenario.planner.swarm.burst_s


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
