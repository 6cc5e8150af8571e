"""The UAVs' radio: a broadcast reaches the UAVs within R of the sender, after a latency, unless lost.

:class:`RadioModel` (no I/O) is shared by both engines. The payload is opaque to it: the in-process
engine passes :class:`~planner.types.UavBroadcast` objects (float32-rounded by
:func:`bridge.sitl.codec.broadcast_wire`), the SITL hub passes the raw MAVLink frames a planner
sent (LOCAL_POSITION_NED + NAMED_VALUE_INT 'cov'). Senders are processed in UAV order in both
engines, so the loss draws line up.

Range is decided on the positions the world knows at send time (the true ones, as the in-process
engine's original radio); nothing else passes between planners.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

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
    """

    latency_s: float = field(default=0.0, metadata={"min": 0.0})
    loss: float = field(default=0.0, metadata={"min": 0.0, "max": 1.0})
    budget_bytes_s: float = field(default=2000.0, metadata={"min": 0.0})


@dataclass(frozen=True)
class _InFlight:
    deliver_s: float
    receiver: int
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

    def send(self, time_s: float, sender: int, payload: Any, uav_xy_m: np.ndarray, range_m: float,
             alive=None) -> None:
        """Queue ``payload`` for every live UAV within ``range_m`` of ``sender`` (``uav_xy_m (U, 2)``)."""
        d = uav_xy_m - uav_xy_m[sender]
        near = d[:, 0] ** 2 + d[:, 1] ** 2 <= range_m**2
        receivers = [j for j in range(self.n_uavs) if near[j] and j != sender and (alive is None or alive[j])]
        if self.params.loss > 0.0 and receivers:
            kept = self._rng.random(len(receivers)) >= self.params.loss
            receivers = [j for j, k in zip(receivers, kept) if k]
        for j in receivers:
            self._queue.append(_InFlight(time_s + self.params.latency_s, j, sender, payload))

    def deliver(self, time_s: float) -> list[tuple[int, int, Any]]:
        """Pop every message due at ``time_s`` as ``(receiver, sender, payload)``, in send order."""
        out = []
        keep: deque[_InFlight] = deque()
        while self._queue:
            m = self._queue.popleft()
            if m.deliver_s <= time_s + _EPS_S:
                out.append((m.receiver, m.sender, m.payload))
            else:
                keep.append(m)
        self._queue = keep
        return out


class RadioHub:
    """The radio as a MAVLink server: planners send broadcasts to it, it relays them within range.

    A planner identifies itself with a HEARTBEAT from sysid ``uav_id + 1``. A broadcast is the
    pair LOCAL_POSITION_NED + NAMED_VALUE_INT('cov') with the same time_boot_ms; the hub relays the
    sender's raw frames (sender identity intact) through :class:`RadioModel`, then sends each
    planner a SYSTEM_TIME marker (sysid 251) for the step.

    Args:
        model: range/latency/loss; clock: tlog time; port: TCP port (0 = free).
    """

    def __init__(self, model: RadioModel, clock, port: int = 0) -> None:
        from bridge.sitl import codec
        from bridge.sitl.link import Server

        self._codec = codec
        self.model = model
        self.server = Server(port, codec.RADIO_HUB_SYSID, 1, clock)
        self._pending: list = []
        self.links: dict[int, object] = {}
        self._half: dict[tuple[int, int], dict[str, bytes]] = {}
        from bridge.sitl.picture_codec import PayloadCollector

        self._pic = PayloadCollector()  # shared-picture frames ahead of a broadcast (picture_codec.py)
        self.inbox: dict[int, tuple[int, list[bytes]]] = {}  # sender -> (time ms, frames), this step

    @property
    def url(self) -> str:
        """Where planners connect."""
        return self.server.url

    def _take(self, sender: int, msgs: list) -> None:
        from bridge.sitl.picture_codec import raw_frames

        for m in msgs:
            t = m.get_type()
            if self._pic.feed(sender + 1, m):
                continue
            if m.get_srcSystem() != sender + 1 or t not in ("LOCAL_POSITION_NED", "NAMED_VALUE_INT"):
                continue
            key = (sender, int(m.time_boot_ms))
            part = self._half.setdefault(key, {})
            part[t] = bytes(m.get_msgbuf())
            if len(part) == 2:
                del self._half[key]
                pic = raw_frames(self._pic.pop(sender + 1, key[1]))
                self.inbox[sender] = (key[1], pic + [part["LOCAL_POSITION_NED"], part["NAMED_VALUE_INT"]])

    def service(self) -> None:
        """Accept and identify planners; collect the broadcasts that arrived."""
        from bridge.sitl.link import service_planner_links

        self._pending = service_planner_links(self.server, self._pending, self.links, self._take)

    def wait_for(self, senders, time_ms: int, timeout_s: float) -> None:
        """Lockstep: service until every sender in ``senders`` has its broadcast of ``time_ms`` in."""
        import select
        import time as _time

        deadline = _time.monotonic() + timeout_s
        while True:
            self.service()
            missing = [s for s in senders if self.inbox.get(s, (-1,))[0] < time_ms and s in self.links]
            if not missing or _time.monotonic() > deadline:
                return
            select.select([self.links[s].sock for s in missing], [], [], 0.01)

    def relay(self, time_s: float, uav_xy_m: np.ndarray, range_m: float, alive=None) -> None:
        """Send this step's broadcasts through the model (senders in id order), then the markers."""
        from bridge.sitl.link import LinkClosed

        t_ms = int(round(time_s * 1000.0))
        for sender in sorted(self.inbox):
            t, frames = self.inbox[sender]
            if t == t_ms:
                self.model.send(time_s, sender, frames, uav_xy_m, range_m, alive)
        self.inbox = {s: v for s, v in self.inbox.items() if v[0] > t_ms}
        out: dict[int, list[bytes]] = {}
        for receiver, _sender, frames in self.model.deliver(time_s):
            out.setdefault(receiver, []).extend(frames)
        marker = self._codec.marker_message(t_ms)
        for uav, link in list(self.links.items()):
            try:
                link.send_frames(out.get(uav, []) + [self._codec.pack(link._enc, marker)])  # noqa: SLF001
            except LinkClosed:
                del self.links[uav]

    def drop(self, uav: int) -> None:
        """Forget (and close) UAV ``uav``'s link, e.g. a silent external planner."""
        link = self.links.pop(uav, None)
        if link is not None:
            link.close()

    def close(self) -> None:
        """Close every link and the listening socket."""
        for link in list(self.links.values()) + self._pending:
            link.close()
        self.server.close()
