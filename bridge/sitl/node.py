"""One planner as a MAVLink client: three links (autopilot, ground telemetry, radio) and nothing else.

The node runs the same :class:`~bridge.run.core.PlannerCore` as the in-process multicopter engine.
Per step ``t`` (mission time ``t dt``):

1. :meth:`PlannerNode.view_phase`: own position/velocity from its own autopilot's latest
   LOCAL_POSITION_NED (or GLOBAL_POSITION_INT through the geodetic origin), the ADSB_VEHICLE
   reports heard since the last step (up to the ground station's SYSTEM_TIME marker of step t),
   tracks, view; sends its broadcast (LOCAL_POSITION_NED + NAMED_VALUE_INT 'cov') to the radio;
2. :meth:`PlannerNode.decide_phase`: the broadcasts the radio delivered (up to the radio's marker
   of step t), decision, SET_POSITION_TARGET_LOCAL_NED (velocity only, type_mask 3527);
3. :meth:`PlannerNode.service_setpoint`: re-sends the last setpoint at ``setpoint_rate_hz`` (at least
   the firmware's minimum) so ArduPilot's GUID_TIMEOUT never fires and PX4 never leaves OFFBOARD
   while the planner lives.

In lockstep the phases wait (on the socket, bounded) for the marker of their step, so the run is
deterministic; in real time they take what has arrived.
"""

from __future__ import annotations

import select
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from bridge.models import wire
from bridge.run.core import PlannerCore, command_wire
from bridge.sitl.mavlink import codec, signing
from bridge.sitl.mavlink.link import LinkClosed, MavLink, Readiness, connect
from bridge.sitl.picture_codec import PayloadCollector, PayloadSender, decode_payload
from bridge.sitl.vehicle.client import VehicleClient
from bridge.sitl.vehicle.errors import LinkTimeout
from mock_autopilot.geodesy import GeoOrigin
from planner.types import Decision, LocalView, UavBroadcast

_COVERAGE = codec.COVERAGE_NAME.decode()


@dataclass(frozen=True)
class NodeConfig:
    """Per-node settings."""

    lockstep: bool = True
    marker_timeout_s: float = 10.0  # wall seconds a lockstep phase waits for its marker


class PlannerNode:
    """One UAV's planner process/thread/object, talking only through its links.

    Args:
        core: the planner and its tracker.
        client: its own autopilot (VehicleClient over the autopilot link).
        ground: link to the ground-telemetry station; radio: link to the radio.
        origin: geodetic origin (ADSB lat/lon -> field).
        config: rates and lockstep behaviour.
    """

    def __init__(self, core: PlannerCore, client: VehicleClient, ground: MavLink, radio: MavLink,
                 origin: GeoOrigin, config: NodeConfig) -> None:
        self.core = core
        self.uav_id = core.uav_id
        self.client = client
        self.ground = ground
        self.radio = radio
        self.origin = origin
        self.cfg = config
        self._adsb: list = []
        self._ground_marker_ms = -1
        self._radio_marker_ms = -1
        self._lpos: dict[tuple[int, int], object] = {}
        self._cov: dict[tuple[int, int], object] = {}  # the 'cov' NAMED_VALUE_INT
        self._radio_ready: list[UavBroadcast] = []
        self._view: LocalView | None = None
        self.setpoint_ned_m_s = np.zeros(3)
        self.last_decision: Decision | None = None
        self.syncs: deque = deque()  # the world's sync messages (external planners, see external.py)
        g = core.geometry
        self._pic_out = PayloadSender(g.radio_budget_bytes_s, g.burst_s)  # shared picture: budget + frames
        self._pic_in = PayloadCollector()
        self._readiness = Readiness()  # one poll() tells which of the three links to read

    def hello(self) -> None:
        """Identify on the ground and radio links (HEARTBEAT from sysid uav_id + 1)."""
        self.ground.send(codec.heartbeat_gcs())
        self.radio.send(codec.heartbeat_gcs())

    # -- reading -------------------------------------------------------------------------------
    @property
    def links(self) -> tuple[MavLink, MavLink, MavLink]:
        """The autopilot, ground and radio links, in :meth:`pump`'s order."""
        return self.client.link, self.ground, self.radio

    def pump(self, events: tuple | None = None) -> None:
        """Read all three links and sort what arrived (a link with nothing waiting is not read).

        ``events``: :class:`~bridge.sitl.mavlink.link.Readiness` of :attr:`links` taken since anything
        last arrived (the engine polls every node's links at once); None: poll them here.
        """
        ev_client, ev_ground, ev_radio = self._readiness.events(self.links) if events is None else events
        self.client.pump(ev_client)
        self.pump_ground(ev_ground)
        self.pump_radio(ev_radio)

    def pump_ground(self, events: int | None = None) -> None:
        """Read the ground link (ADSB batches, step markers, the world's syncs).

        ``events``: :class:`~bridge.sitl.mavlink.link.Readiness` of the link just before (None: read)."""
        for m in self.ground.poll(events=events):
            t = m.get_type()
            if t == "ADSB_BATCH":  # codec.FastDecoder: the agents' reports, still as bytes
                self._adsb.append(m)
            elif t == "ADSB_VEHICLE":
                self._adsb.append(codec.adsb_batch_of(m))
            elif t == "SYSTEM_TIME" and m.get_srcSystem() == codec.GROUND_STATION_SYSID:
                self._ground_marker_ms = max(self._ground_marker_ms, int(m.time_boot_ms))
            elif t == "NAMED_VALUE_INT" and m.get_srcSystem() == codec.GROUND_STATION_SYSID:
                self.syncs.append(m)

    def pump_radio(self, events: int | None = None) -> None:
        """Read the radio link (neighbours' broadcasts, the hub's markers); ``events``: as pump_ground."""
        pic = self._pic_in
        msgs = self.radio.poll(events=events)
        ready, n, i = self._radio_ready, len(msgs), 0
        while i < n:
            m = msgs[i]
            i += 1
            t = m.get_type()
            # A neighbour's broadcast without a payload, its two frames back to back, both decoded
            # before (every receiver in range shares the decoded messages: codec._DECODED): the
            # broadcast _pair made of this very pair, with nothing half-received that it could join.
            if t == "LOCAL_POSITION_NED" and i < n and not (self._lpos or self._cov or pic._open or pic.done):  # noqa: SLF001
                done = msgs[i].__dict__.get("_survnet_pair")
                if done is not None and done[0] is m:
                    ready.append(done[1])
                    i += 1
                    continue
            # a payload takes its 'pic' header (a NAMED_VALUE_INT) and, while one is open, what follows
            if (pic._open or t == "NAMED_VALUE_INT") and pic.feed(self._pic_src(m), m):  # noqa: SLF001
                continue
            src = m.get_srcSystem()
            if t == "SYSTEM_TIME" and src == codec.RADIO_HUB_SYSID:
                self._radio_marker_ms = max(self._radio_marker_ms, int(m.time_boot_ms))
            elif t == "LOCAL_POSITION_NED" and 1 <= src <= 250:
                self._lpos[(src, int(m.time_boot_ms))] = m
                self._pair(src, int(m.time_boot_ms))
            elif t == "NAMED_VALUE_INT" and 1 <= src <= 250 and m.name == _COVERAGE:
                self._cov[(src, int(m.time_boot_ms))] = m
                self._pair(src, int(m.time_boot_ms))

    def _pic_src(self, m) -> int:
        """The sender whose payload ``m`` may belong to: the open payload's, else ``m``'s own sysid."""
        return self._pic_open if m.get_type() != "NAMED_VALUE_INT" and self._pic_open else m.get_srcSystem()

    @property
    def _pic_open(self) -> int:
        return next(iter(self._pic_in._open), 0)  # noqa: SLF001 - frames of one sender arrive contiguously

    def _pair(self, src: int, t_ms: int) -> None:
        key = (src, t_ms)
        if key in self._lpos and key in self._cov:
            m, cov = self._lpos.pop(key), self._cov.pop(key)
            items = self._pic_in.pop(src, t_ms)
            # every UAV in range gets the same decoded pair (codec's decode cache), so a broadcast
            # without a payload is made once and shared, as in process (read only); pump_radio
            # takes it without coming here
            done = None if items else cov.__dict__.get("_survnet_pair")
            if done is not None and done[0] is m:
                shared = done[1]
            else:
                xy = np.array([m.x, m.y], dtype=np.float64)
                vel = np.array([m.vx, m.vy], dtype=np.float64)
                xy.flags.writeable = vel.flags.writeable = False
                shared = UavBroadcast(uav_id=src - 1, position_xy_m=xy, velocity_xy_m_s=vel, coverage=int(cov.value),
                                      time_s=t_ms / 1000.0, payload=decode_payload(items, self.origin))
                if not items:
                    cov.__dict__["_survnet_pair"] = (m, shared)
            self._radio_ready.append(shared)

    def _wait_for(self, ready: Callable[[], bool], link: MavLink, what: str, events: tuple | None = None) -> None:
        """Lockstep: pump until ``ready()`` (bounded, wall clock); real time: one pump (``events``: see pump)."""
        self.pump(events)
        if not self.cfg.lockstep:
            return
        deadline = time.monotonic() + self.cfg.marker_timeout_s
        while not ready():
            if time.monotonic() > deadline:
                raise LinkTimeout(what, self.cfg.marker_timeout_s)
            select.select([link.sock], [], [], 0.01)
            self.pump()

    # -- phases --------------------------------------------------------------------------------
    def view_phase(self, step: int, time_s: float, events: tuple | None = None) -> LocalView:
        """Tracks and view for step ``step``; sends the broadcast to the radio (``events``: see pump)."""
        t_ms = int(round(time_s * 1000.0))
        self._wait_for(lambda: self._ground_marker_ms >= t_ms, self.ground, f"ground marker {t_ms} ms", events)
        msgs, self._adsb = self._adsb, []
        reports = []
        if msgs:
            reports.append(wire.adsb_to_ground(codec.concat_adsb(msgs), self.origin))
        own_xy = wire.f32(self.client.position_ned_m[:2])
        own_vel = wire.f32(self.client.velocity_ned_m_s[:2])
        view = self.core.view(step, time_s, own_xy, own_vel, reports)
        b = self.core.broadcast(view)
        frames = self._pic_out.frames(b.payload, time_s, self._radio_encoder, self.origin, self.core.geometry.altitude_m)
        frames += codec.broadcast_frames(self._radio_encoder, t_ms, b.position_xy_m, b.velocity_xy_m_s,
                                         self.core.geometry.altitude_m, b.coverage)
        self.radio.send_frames(frames)
        self._view = view
        return view

    @property
    def _radio_encoder(self):
        # the radio link's own encoder carries this node's identity (sysid uav_id + 1)
        return self.radio._enc  # noqa: SLF001 - same module family, one encoder per link

    def decide_phase(self, step: int, time_s: float, now_s: float, events: tuple | None = None) -> Decision:
        """Decision for step ``step`` from the view and the broadcasts delivered; sends the setpoint
        (``events``: see pump)."""
        t_ms = int(round(time_s * 1000.0))
        self._wait_for(lambda: self._radio_marker_ms >= t_ms, self.radio, f"radio marker {t_ms} ms", events)
        received, self._radio_ready = self._radio_ready, []
        received = [b for b in received if b.time_s <= time_s + 1e-9]
        received.sort(key=lambda b: (b.time_s, b.uav_id))
        decision = self.core.decide(self._view, received)
        self.last_decision = decision
        self.setpoint_ned_m_s = command_wire(decision)
        self.client.send_setpoint(self.setpoint_ned_m_s, now_s)
        return decision

    def service_setpoint(self, now_s: float) -> None:
        """Re-send the current setpoint when the setpoint period has passed (clock seconds; the
        client's stream, :mod:`bridge.sitl.vehicle.offboard`)."""
        self.client.service_setpoint(now_s)

    def discard_heard(self) -> None:
        """Drop what the ground and radio links brought (a UAV of an operation off station hears
        nothing it plans with; its links are still read, so nothing piles up in them)."""
        self._adsb, self._radio_ready = [], []
        self._lpos.clear()
        self._cov.clear()

    def take_over(self, core: PlannerCore) -> None:
        """A new planner on this UAV (a spare arrived on station): it starts from what it hears from now on."""
        self.core = core
        self.discard_heard()
        self._view = None
        self.last_decision = None

    def close(self, keep_autopilot: bool = False) -> None:
        """Close every link (flushes their tlogs); ``keep_autopilot``: all but the autopilot link
        (a lost UAV's vehicle must stay reachable, bridge/sitl/lost.py)."""
        for link in (self.ground, self.radio) if keep_autopilot else (self.client.link, self.ground, self.radio):
            try:
                link.close()
            except (OSError, LinkClosed):
                pass


def join_world(core: PlannerCore, client: VehicleClient, ground_url: str, radio_url: str, clock: Callable[[], float],
               origin, key: bytes | None, config: NodeConfig, timeout_s: float = 10.0) -> PlannerNode:
    """UAV ``core.uav_id``'s node beside its autopilot client: ground and radio links connected (as sysid
    ``uav + 1``) and signed with ``key``, its hello sent. The one way the sitl engine and ``survnet plan`` do it."""
    ground = connect(ground_url, core.uav_id + 1, codec.PLANNER_COMPID, clock, timeout_s)
    radio = connect(radio_url, core.uav_id + 1, codec.PLANNER_COMPID, clock, timeout_s)
    signing.sign_planner_links(key, None, ground, radio)
    node = PlannerNode(core, client, ground, radio, origin, config)
    node.hello()
    return node


def nodes_events(readiness: Readiness, nodes: list, ids: list[int], clients_only: bool = False) -> dict:
    """Readiness of nodes ``ids``' links from one poll(): per node its three links' events
    (:meth:`PlannerNode.pump`'s ``events``), or its autopilot link's only (``VehicleClient.pump``'s).

    Taken before a phase loops over the nodes: what one node does in its phase (sending to the
    world's servers or to its autopilot) never makes another node's links readable.
    """
    if not ids:
        return {}
    if clients_only:
        return dict(zip(ids, readiness.events([nodes[i].client.link for i in ids])))
    ev = readiness.events([link for i in ids for link in nodes[i].links])
    return {i: tuple(ev[3 * k:3 * k + 3]) for k, i in enumerate(ids)}
