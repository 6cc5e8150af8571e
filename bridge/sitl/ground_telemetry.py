"""Ground telemetry: what each UAV hears of the ground swarm, as the world sends it.

The model (:class:`GroundTelemetryModel`, no I/O) is shared by both engines: every report period it
selects, for each UAV, the ground agents within that UAV's radio range (groundsim's range filter on
true positions), drops each report with probability ``loss``, adds Gaussian position/velocity noise
and delivers the batch ``latency_s`` later. The SITL engine sends each batch as ADSB_VEHICLE
messages (one per agent, ICAO_address = agent id, so ids past 255 work) followed by a SYSTEM_TIME
marker; the in-process engine hands the same batch through :func:`bridge.sitl.codec.ground_wire`.

Why ADSB_VEHICLE: it is the standard message for "another vehicle's position and velocity" that
stock ground stations (MAVProxy, Mission Planner, QGroundControl) already draw; its address is
32-bit; it decodes with stock pymavlink; its degE7 / cm/s resolution (~1 cm, 1 cm/s) is far below
the swarm's scales.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from groundsim.telemetry import agents_in_range

_EPS_S = 1e-9


@dataclass(frozen=True)
class GroundTelemetryParams:
    """``sitl.ground_telemetry:`` keys.

    Attributes:
        rate_hz: report rate per agent (Hz). Batches go out on step boundaries, every
            ``max(1, round(1 / (rate_hz * dt_s)))`` steps.
        position_noise_m: std of Gaussian noise on each reported coordinate (m).
        velocity_noise_m_s: std of Gaussian noise on each reported velocity component (m/s).
        latency_s: delay from measurement to delivery (s).
        loss: probability that one agent's report to one UAV is lost.
    """

    rate_hz: float = field(default=1.0, metadata={"min": 1e-3})
    position_noise_m: float = field(default=0.0, metadata={"min": 0.0})
    velocity_noise_m_s: float = field(default=0.0, metadata={"min": 0.0})
    latency_s: float = field(default=0.0, metadata={"min": 0.0})
    loss: float = field(default=0.0, metadata={"min": 0.0, "max": 1.0})


@dataclass(frozen=True)
class GroundBatch:
    """Reports for one UAV measured at ``time_s``: ``ids (k,)``, ``xy_m (k, 2)``, ``vel_m_s (k, 2)``."""

    uav: int
    time_s: float
    deliver_s: float
    ids: np.ndarray
    xy_m: np.ndarray
    vel_m_s: np.ndarray


class GroundTelemetryModel:
    """The world side of the ground telemetry (state between steps: the delivery queue).

    Args:
        params: rate, noise, latency, loss.
        n_uavs: number of listeners.
        dt_s: seconds per step.
        rng: this component's own stream (draws only when noise or loss is on).
    """

    def __init__(self, params: GroundTelemetryParams, n_uavs: int, dt_s: float, rng: np.random.Generator) -> None:
        self.params = params
        self.n_uavs = n_uavs
        self.every_steps = max(1, int(round(1.0 / (params.rate_hz * dt_s))))
        self._rng = rng
        self._queue: deque[GroundBatch] = deque()

    def measure(self, step: int, time_s: float, ground_xy_m, ground_vel_m_s, uav_xy_m, range_m: float,
                alive=None) -> None:
        """Queue this step's reports (if the step is a report step) for every live UAV.

        Args:
            ground_xy_m, ground_vel_m_s: ``(N, 2)`` true ground state.
            uav_xy_m: ``(U, 2)`` true UAV positions (the range filter's centres).
            alive: ``(U,)`` bool, listeners that exist (a lost UAV hears nothing); default all.
        """
        if step % self.every_steps:
            return
        p = self.params
        g_xy = np.asarray(ground_xy_m, dtype=np.float64)
        g_vel = np.asarray(ground_vel_m_s, dtype=np.float64)
        for i in range(self.n_uavs):
            if alive is not None and not alive[i]:
                continue
            idx = agents_in_range(g_xy, uav_xy_m[i], range_m)
            if p.loss > 0.0:
                idx = idx[self._rng.random(idx.shape[0]) >= p.loss]
            xy = g_xy[idx].copy()
            vel = g_vel[idx].copy()
            if p.position_noise_m > 0.0:
                xy += self._rng.normal(0.0, p.position_noise_m, xy.shape)
            if p.velocity_noise_m_s > 0.0:
                vel += self._rng.normal(0.0, p.velocity_noise_m_s, vel.shape)
            self._queue.append(GroundBatch(i, time_s, time_s + p.latency_s, idx, xy, vel))

    def deliver(self, time_s: float) -> list[GroundBatch]:
        """Pop every batch due at ``time_s`` (in measurement order)."""
        out = []
        keep: deque[GroundBatch] = deque()
        while self._queue:
            b = self._queue.popleft()
            (out if b.deliver_s <= time_s + _EPS_S else keep).append(b)
        self._queue = keep
        return out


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
        from bridge.sitl import codec
        from bridge.sitl.link import Server

        self._codec = codec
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
        from bridge.sitl.link import service_planner_links

        def join(uav: int) -> None:
            self.replies[uav] = []

        # Hosted planners say nothing more here after their HEARTBEAT; polling keeps sockets drained.
        self._pending = service_planner_links(self.server, self._pending, self.links, self._keep, join)

    def _keep(self, uav: int, msgs: list) -> None:
        box = self.replies.setdefault(uav, [])
        box.extend(m for m in msgs if m.get_type() == "NAMED_VALUE_INT" and m.get_srcSystem() == uav + 1)

    def send_to(self, uav: int, msg) -> bool:
        """Send one message to UAV ``uav``'s planner; False if it is not (or no longer) connected."""
        from bridge.sitl.link import LinkClosed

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
        import time as _time

        from bridge.sitl.link import LinkClosed

        c = self._codec
        self.model.measure(step, time_s, ground_xy_m, ground_vel_m_s, uav_xy_m, range_m, alive)
        marker = c.marker_message(int(round(time_s * 1000.0)))
        per_uav: dict[int, list[bytes]] = {}
        for b in self.model.deliver(time_s):
            link = self.links.get(b.uav)
            if link is None:
                continue
            t0 = _time.perf_counter()
            f = c.ground_to_adsb(b.ids, b.xy_m, b.vel_m_s, self.origin)
            enc = link._enc  # noqa: SLF001 - the link's own encoder (its sequence numbers)
            per_uav.setdefault(b.uav, []).extend(c.pack_adsb_frames(enc, f))
            self.codec_s += _time.perf_counter() - t0
        for uav, link in list(self.links.items()):
            try:
                link.send_frames(per_uav.get(uav, []) + [c.pack(link._enc, marker)])  # noqa: SLF001
            except LinkClosed:
                del self.links[uav]

    def close(self) -> None:
        """Close every link and the listening socket."""
        for link in list(self.links.values()) + self._pending:
            link.close()
        self.server.close()
