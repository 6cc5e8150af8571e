"""The ground-telemetry server of the sitl engine: :class:`GroundTelemetryModel` batches as ADSB_VEHICLE.

Each batch goes to its UAV's planner as ADSB_VEHICLE messages (one per agent) followed by a
SYSTEM_TIME marker; the model itself (what is heard, noise, loss, latency) is
:mod:`bridge.models.telemetry`, shared with the in-process engine.
"""

from __future__ import annotations

import time

import numpy as np

from bridge.models import wire
from bridge.models.telemetry import GroundTelemetryModel
from bridge.sitl.mavlink import codec, framing
from bridge.sitl.mavlink.link import LinkClosed
from bridge.sitl.mavlink.servers import Server, service_planner_links

#: Replies kept per planner (oldest dropped): an external planner sends a few per step and the
#: world reads them every step; fuzzing found a hosted planner's box growing without bound.
MAX_REPLIES = 1024


class GroundStation:
    """The ground-telemetry source as a MAVLink server: one TCP link per planner.

    A planner identifies itself with a HEARTBEAT from sysid ``uav_id + 1``. Each step the station
    measures (the model above), sends every due batch as ADSB_VEHICLE messages to its UAV, then a
    SYSTEM_TIME marker (time_boot_ms = mission time of the step) to every planner.

    Args:
        model: the telemetry model; origin: geodetic origin (field -> lat/lon); clock: tlog time;
        port: TCP port (0 = free).
    """

    def __init__(self, model: GroundTelemetryModel, origin, clock, port: int = 0) -> None:

        self.model = model
        self.origin = origin
        self.server = Server(port, codec.GROUND_STATION_SYSID, 1, clock)
        self._pending: list = []
        self.links: dict[int, object] = {}
        self.replies: dict[int, list] = {}  # uav -> NAMED_VALUE_INT from its planner (external sync)
        self.codec_s = 0.0

    @property
    def url(self) -> str:
        """Where planners connect."""
        return self.server.url

    def service(self) -> None:
        """Accept new planners and learn who they are; forget closed links."""

        def join(uav: int) -> None:
            self.replies[uav] = []

        # Hosted planners say nothing more here after their HEARTBEAT; polling keeps sockets drained.
        self._pending = service_planner_links(self.server, self._pending, self.links, self._keep, join)

    def _keep(self, uav: int, msgs: list) -> None:
        box = self.replies.setdefault(uav, [])
        box.extend(m for m in msgs if m.get_type() == "NAMED_VALUE_INT" and m.get_srcSystem() == uav + 1)
        if len(box) > MAX_REPLIES:  # nobody reads a hosted planner's box: a flood must not grow it forever
            del box[:len(box) - MAX_REPLIES]

    def send_to(self, uav: int, msg) -> bool:
        """Send one message to UAV ``uav``'s planner; False if it is not (or no longer) connected."""

        link = self.links.get(uav)
        if link is None:
            return False
        try:
            link.send(msg)
            return True
        except LinkClosed:
            del self.links[uav]
            return False

    def drop(self, uav: int) -> None:
        """Forget (and close) UAV ``uav``'s link, e.g. a silent external planner."""
        link = self.links.pop(uav, None)
        if link is not None:
            link.close()

    def publish(self, step: int, time_s: float, ground_xy_m, ground_vel_m_s, uav_xy_m, range_m: float,
                alive=None) -> None:
        """Measure this step and send what is due, then the step's marker to every planner."""


        self.model.measure(step, time_s, ground_xy_m, ground_vel_m_s, uav_xy_m, range_m, alive)
        marker = codec.marker_message(int(round(time_s * 1000.0)))
        per_uav: dict[int, list[bytes]] = {}
        due = [(b, link) for b in self.model.deliver(time_s) if (link := self.links.get(b.uav)) is not None]
        if due:
            # every batch of the step converted and laid out at once (elementwise, so each row is
            # what a conversion of its batch alone gives), then framed per link, in delivery order
            t0 = time.perf_counter()
            sizes = [np.asarray(b.ids).reshape(-1).shape[0] for b, _ in due]
            f = wire.ground_to_adsb(np.concatenate([np.asarray(b.ids, dtype=np.int64).reshape(-1) for b, _ in due]),
                                    np.concatenate([np.asarray(b.xy_m, dtype=np.float64).reshape(-1, 2) for b, _ in due]),
                                    np.concatenate([np.asarray(b.vel_m_s, dtype=np.float64).reshape(-1, 2) for b, _ in due]),
                                    self.origin)
            raw = framing.adsb_payloads(f)
            k = 0
            for (b, link), n in zip(due, sizes):
                enc = link._enc  # noqa: SLF001 - the link's own encoder (its sequence numbers)
                if link.joins_frames:
                    per_uav.setdefault(b.uav, []).append(framing.frame_adsb_block(enc, raw, k, k + n))
                else:  # each frame signed, logged or fitted into datagrams on its own
                    per_uav.setdefault(b.uav, []).extend(framing.frame_adsb_payloads(enc, raw, k, k + n))
                k += n
            self.codec_s += time.perf_counter() - t0
        for uav, link in list(self.links.items()):
            try:
                link.send_frames(per_uav.get(uav, []) + [framing.pack(link._enc, marker)])  # noqa: SLF001
            except LinkClosed:
                del self.links[uav]

    def close(self) -> None:
        """Close every link and the listening socket."""
        for link in list(self.links.values()) + self._pending:
            link.close()
        self.server.close()
