"""The in-process radio that carries the planners' broadcasts and shared-picture payloads.

:class:`PayloadRadio` (used by bridge/inprocess/engine.py's truth composition): every broadcast goes
through :class:`bridge.models.radio.RadioModel` (range R on true UAV positions,
``sitl.radio.latency_s``, ``sitl.radio.loss``), after its payload is cut to the sender's token
bucket (``sitl.radio.budget_bytes_s``, :func:`planner.picture.enforce_budget`). With latency and
loss 0 it delivers exactly what the original in-process radio did.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from bridge.models.radio import RadioModel
from bridge.run.streams import world_streams
from planner.picture import RadioBudget, enforce_budget
from planner.types import UavBroadcast


class PayloadRadio:
    """The in-process radio (module doc). ``exchange`` returns the broadcasts due and who hears each."""

    def __init__(self, scenario, n_uavs: int) -> None:
        params = scenario.sitl.radio
        self.budget_bytes_s = params.budget_bytes_s
        self.range_m = scenario.uav.radio_range_m
        self.model = RadioModel(params, n_uavs, world_streams(scenario.seed).radio)
        self.budgets = [RadioBudget(params.budget_bytes_s, _burst_s(scenario)) for _ in range(n_uavs)]
        self.n = n_uavs

    def exchange(self, time_s: float, broadcasts: list[UavBroadcast | None], uav_xy_m: np.ndarray,
                 ground=None, alive=None) -> tuple[list[UavBroadcast], list[list[int]]]:
        """Cut payloads to budget, send every broadcast (senders in id order), deliver what is due.

        Returns ``(delivered, receivers)``: the broadcasts due now in delivery order and, for each,
        the UAVs that hear it (ascending), as :func:`planner.types.make_observations_batched` takes
        them (a receiver hears them in that order). ``ground``: ``(ground_xy_m, ground_link_m)``
        for ``sitl.radio.ground_relay``; a None broadcast: that UAV is silent; ``alive`` ``(U,)``:
        only these hear (None: all).
        """
        sent = {}
        for i, b in enumerate(broadcasts):
            if b is None:
                continue
            if b.payload is not None:
                cut = enforce_budget(b.payload, self.budgets[i], time_s)
                if cut is not b.payload:  # usually the planner kept within its budget: nothing cut
                    b = dataclasses.replace(b, payload=cut)
            sent[i] = b
        self.model.send_all(time_s, sent, uav_xy_m, self.range_m, alive=alive, ground=ground)
        due = self.model.deliver_batches(time_s)
        return [b for _, _, b in due], [receivers for receivers, _, _ in due]


def _burst_s(scenario) -> float:
    """The bucket depth the planners assume (planner.swarm.burst_s), so engine and planner agree."""
    return scenario.planner.swarm.burst_s
