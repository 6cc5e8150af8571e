"""The UAVs' radio: a broadcast reaches the UAVs within R of the sender, after a latency, unless lost.

:class:`RadioModel` (no I/O) is shared by both engines. The payload is opaque to it: the in-process
engine passes :class:`~planner.types.UavBroadcast` objects (float32-rounded by
:func:`bridge.models.wire.broadcast_wire`), the SITL hub passes the raw MAVLink frames a planner
sent (LOCAL_POSITION_NED + NAMED_VALUE_INT 'cov'). Senders are processed in UAV order in both
engines, so the loss draws line up.

Range is decided on the positions the world knows at send time (the true ones, as the in-process
engine's original radio); nothing else passes between planners.

With ``ground_relay`` the ground team's radios forward the UAVs' broadcasts too, as a mesh network
does. ``ground_mesh.model: flood`` (the default) costs it as a real mesh radio would
(:mod:`bridge.models.mesh`): hop by hop through the ground radios that link, with a latency and a
loss per hop and the airtime within a bandwidth; a UAV that hears a broadcast directly is not
given the flooded copy too. ``free`` is the labelled idealisation: a broadcast also reaches every
UAV in the sender's network component (the graph the survivability metric counts: ground agents
within L of each other, UAVs within R of an agent or of each other), in the same step, for nothing.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from bridge.models.mesh import GroundMesh, MeshParams, broadcast_bytes
from groundsim.checks import check_fields
from groundsim.metrics import component_labels
from groundsim.telemetry import hearing

_EPS_S = 1e-9


@dataclass(frozen=True)
class RadioParams:
    """``sitl.radio:`` keys.

    Attributes:
        latency_s: delay from send to delivery (s).
        loss: probability that one broadcast is lost on one sender -> receiver hop.
        budget_bytes_s: per-UAV budget for a broadcast's shared-picture payload (bytes/s, token
            bucket, planner/picture.py); 2000 = a SiK telemetry radio's 64 kbit/s air rate shared
            by 4 UAVs; 1e9 = unlimited. Both engines cut payloads beyond it.
        ground_relay: the ground network forwards UAV broadcasts (module doc); off: UAV to UAV
            within R only.
        ground_mesh: how it forwards them (:class:`bridge.models.mesh.MeshParams`); used only with
            ``ground_relay``.
    """

    latency_s: float = field(default=0.0, metadata={"min": 0.0})
    loss: float = field(default=0.0, metadata={"min": 0.0, "max": 1.0})
    budget_bytes_s: float = field(default=2000.0, metadata={"min": 0.0})
    ground_relay: bool = False
    ground_mesh: MeshParams = field(default_factory=MeshParams)

    def __post_init__(self) -> None:
        check_fields(self)


class _InFlight(NamedTuple):
    """One broadcast on its way: due at ``deliver_s`` to each of ``receivers`` (ascending ids)."""

    deliver_s: float
    receivers: list[int]
    sender: int
    payload: Any


class RadioModel:
    """The radio between ``n_uavs`` UAVs (state: messages in flight).

    Args:
        params: latency and loss.
        n_uavs: number of radios.
        rng: this component's own stream (drawn only when loss > 0).
    """

    def __init__(self, params: RadioParams, n_uavs: int, rng: np.random.Generator) -> None:
        self.params = params
        self.n_uavs = n_uavs
        self._rng = rng
        self._queue: deque[_InFlight] = deque()
        # the costed flood (None: no relay, or the free one); its counters are the mesh's airtime
        costed = params.ground_relay and params.ground_mesh.model == "flood"
        self.mesh = GroundMesh(params.ground_mesh) if costed else None

    def send(self, time_s: float, sender: int, payload: Any, uav_xy_m: np.ndarray, range_m: float,
             alive=None, ground=None) -> None:
        """Queue ``payload`` for every live UAV within ``range_m`` of ``sender`` (``uav_xy_m (U, 2)``).

        ``ground``: ``(ground_xy_m (N, 2), ground_link_m)``, the ground network now; with
        ``ground_relay`` the UAVs of the sender's network component receive it too.
        """
        self.send_all(time_s, {sender: payload}, uav_xy_m, range_m, alive, ground)

    def send_all(self, time_s: float, payloads: dict[int, Any], uav_xy_m: np.ndarray, range_m: float,
                 alive=None, ground=None) -> None:
        """:meth:`send` for every ``sender: payload``, in sender order (the same loss draws), with
        the UAV-to-UAV distances computed once."""
        near = hearing(uav_xy_m, uav_xy_m, range_m)  # (symmetric: the same squares either way round)
        if self.params.ground_relay:
            if ground is None:
                raise ValueError("sitl.radio.ground_relay: the radio needs the ground network's positions")
            if self.mesh is None:
                near |= network_linked(ground[0], uav_xy_m, ground[1], range_m, alive)
        near.flat[:: near.shape[0] + 1] = False  # nobody hears itself (np.fill_diagonal's own assignment)
        if alive is not None:
            near &= np.asarray(alive, dtype=bool)[None, :]
        loss, due = self.params.loss, time_s + self.params.latency_s
        heard: dict[int, set] = {}  # sender -> who heard it directly (the flood does not deliver it twice)
        for sender in sorted(payloads):
            receivers = near[sender].nonzero()[0]  # ascending, as the messages were queued one by one
            if loss > 0.0 and receivers.size:
                receivers = receivers[self._rng.random(receivers.size) >= loss]
            heard[sender] = set(receivers.tolist())
            if receivers.size:  # one entry per broadcast: its receivers in an array, not a message each
                self._queue.append(_InFlight(due, receivers.tolist(), sender, payloads[sender]))
        if self.mesh is not None and payloads:
            self._flood(time_s, payloads, uav_xy_m, range_m, alive, ground, heard)

    def _flood(self, time_s, payloads, uav_xy_m, range_m, alive, ground, heard) -> None:
        """The costed ground relay: queue each broadcast for the UAVs the flood reaches that did not
        hear it directly, after ``latency_s + hops x hop_latency_s`` (bridge/models/mesh.py).

        Drawn after the direct radio's loss draws, from the same stream."""
        senders = sorted(payloads)
        live = np.ones(self.n_uavs, dtype=bool) if alive is None else np.asarray(alive, dtype=bool)
        hops = self.mesh.flood_step(time_s, senders, [broadcast_bytes(payloads[s]) for s in senders], uav_xy_m,
                                    ground[0], ground[1], range_m, live, self._rng)
        hop_s = self.params.ground_mesh.hop_latency_s
        for sender, row in zip(senders, hops.tolist()):  # (a few UAVs: lists beat array calls here)
            by_hops: dict[int, list[int]] = {}
            for r, h in enumerate(row):
                if h > 0 and r not in heard[sender]:
                    by_hops.setdefault(h, []).append(r)
            for h in sorted(by_hops):  # one entry per (broadcast, hop count), receivers ascending
                self._queue.append(_InFlight(time_s + self.params.latency_s + h * hop_s, by_hops[h], sender,
                                             payloads[sender]))

    def deliver(self, time_s: float) -> list[tuple[int, int, Any]]:
        """Pop every message due at ``time_s`` as ``(receiver, sender, payload)``, in send order."""
        return [(r, sender, payload) for receivers, sender, payload in self.deliver_batches(time_s) for r in receivers]

    def deliver_batches(self, time_s: float) -> list[tuple[list[int], int, Any]]:
        """Pop every message due at ``time_s`` as ``(receivers, sender, payload)``, in send order
        (receivers ascending): :meth:`deliver` without a tuple per receiver (64 UAVs in range of
        each other: 4032 of them a step)."""
        limit = time_s + _EPS_S
        out = []
        keep: deque[_InFlight] = deque()
        for m in self._queue:
            if m.deliver_s <= limit:
                out.append((m.receivers, m.sender, m.payload))
            else:
                keep.append(m)
        self._queue = keep
        return out


def network_linked(ground_xy_m: np.ndarray, uav_xy_m: np.ndarray, ground_link_m: float, range_m: float,
                   alive=None) -> np.ndarray:
    """``(U, U)`` bool: UAVs ``a`` and ``b`` are in one network component (metres).

    The components are those of the survivability metric (``groundsim.metrics``), over the live
    UAVs only: a lost UAV relays nothing and is linked to nobody.
    """
    u = uav_xy_m.shape[0]
    live = np.ones(u, dtype=bool) if alive is None else np.asarray(alive, dtype=bool)
    out = np.zeros((u, u), dtype=bool)
    idx = np.flatnonzero(live)
    if idx.size:
        labels = component_labels(np.ascontiguousarray(ground_xy_m, dtype=np.float64),
                                  np.ascontiguousarray(uav_xy_m[idx], dtype=np.float64),
                                  float(ground_link_m), float(range_m))[ground_xy_m.shape[0]:]
        out[np.ix_(idx, idx)] = labels[:, None] == labels[None, :]
    return out
