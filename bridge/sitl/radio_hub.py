"""The radio hub of the sitl engine: planners' broadcasts relayed through :class:`RadioModel`.

A planner sends its broadcast as raw MAVLink frames (LOCAL_POSITION_NED + NAMED_VALUE_INT 'cov');
the hub hands them to the model (:mod:`bridge.models.radio`, shared with the in-process engine),
which decides who hears them and when.
"""

from __future__ import annotations

import select
import time

import numpy as np

from bridge.models.radio import RadioModel
from bridge.sitl.mavlink import codec, framing
from bridge.sitl.mavlink.link import LinkClosed
from bridge.sitl.mavlink.servers import Server, service_planner_links
from bridge.sitl.picture_codec import PayloadCollector, raw_frames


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

        self.model = model
        self.server = Server(port, codec.RADIO_HUB_SYSID, 1, clock)
        self._pending: list = []
        self.links: dict[int, object] = {}
        self._half: dict[tuple[int, int], dict[str, bytes]] = {}
        self._pic = PayloadCollector()  # shared-picture frames ahead of a broadcast (picture_codec.py)
        self.inbox: dict[int, tuple[int, list[bytes]]] = {}  # sender -> (time ms, frames), this step

    @property
    def url(self) -> str:
        """Where planners connect."""
        return self.server.url

    def _take(self, sender: int, msgs: list) -> None:
        for m in msgs:
            t = m.get_type()
            if self._pic.feed(sender + 1, m):
                continue
            if m.get_srcSystem() != sender + 1 or t not in ("LOCAL_POSITION_NED", "NAMED_VALUE_INT"):
                continue
            key = (sender, int(m.time_boot_ms))
            part = self._half.get(key)
            if part is None:
                # A planner sends its pair back to back, so a half for another time is stale: at
                # most one pending half per sender (fuzzing found unbounded growth, ~450 B a frame,
                # from halves with ever-new times).
                for old in [k for k in self._half if k[0] == sender]:
                    del self._half[old]
                part = self._half[key] = {}
            part[t] = bytes(m.get_msgbuf())
            if len(part) == 2:
                del self._half[key]
                pic = raw_frames(self._pic.pop(sender + 1, key[1]))
                self.inbox[sender] = (key[1], pic + [part["LOCAL_POSITION_NED"], part["NAMED_VALUE_INT"]])

    def service(self) -> None:
        """Accept and identify planners; collect the broadcasts that arrived."""

        self._pending = service_planner_links(self.server, self._pending, self.links, self._take)

    def wait_for(self, senders, time_ms: int, timeout_s: float) -> None:
        """Lockstep: service until every sender in ``senders`` has its broadcast of ``time_ms`` in."""

        deadline = time.monotonic() + timeout_s
        while True:
            self.service()
            missing = [s for s in senders if self.inbox.get(s, (-1,))[0] < time_ms and s in self.links]
            if not missing or time.monotonic() > deadline:
                return
            select.select([self.links[s].sock for s in missing], [], [], 0.01)

    def relay(self, time_s: float, uav_xy_m: np.ndarray, range_m: float, alive=None, ground=None) -> None:
        """Send this step's broadcasts through the model (senders in id order), then the markers.

        ``ground``: ``(ground_xy_m, ground_link_m)``, for ``sitl.radio.ground_relay``.
        """

        t_ms = int(round(time_s * 1000.0))
        self.model.send_all(time_s, {s: frames for s, (t, frames) in self.inbox.items() if t == t_ms},
                            uav_xy_m, range_m, alive, ground)
        self.inbox = {s: v for s, v in self.inbox.items() if v[0] > t_ms}
        out: dict[int, list[bytes]] = {}
        for receivers, _sender, frames in self.model.deliver_batches(time_s):  # no tuple per receiver
            for receiver in receivers:
                out.setdefault(receiver, []).extend(frames)
        marker = codec.marker_message(t_ms)
        for uav, link in list(self.links.items()):
            try:
                link.send_frames(out.get(uav, []) + [framing.pack(link._enc, marker)])  # noqa: SLF001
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
