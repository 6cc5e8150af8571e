"""The shared-picture payload as standard MAVLink 2 messages on the simulated radio (sitl engine).

A broadcast with a payload is, in this order, on the sender's radio link:

1. NAMED_VALUE_INT ``name='pic'``, ``value`` = number of payload frames that follow,
   ``time_boot_ms`` = the broadcast's mission time (a header, so a receiver knows where the payload ends);
2. the payload frames (planner/picture.py sizes them; these are the frames counted against the budget):
   * one **ADSB_VEHICLE** per ground track: the message for "a tracked vehicle someone else
     observed", as the ground telemetry itself uses: ICAO_address = agent id, lat/lon (degE7
     through the geodetic origin), heading/hor_velocity (the track's velocity), **tslc** = age of
     the observation in whole seconds (ADSB's own "time since last communication"), **squawk** =
     hop count;
   * one **LOCAL_POSITION_NED** per other UAV's state, forwarded with the *originating* UAV's
     sysid (as a MAVLink router forwards frames), ``time_boot_ms`` = when that UAV sent it; the
     hop count is not carried (a receiver counts it as one hop from the forwarder);
   * one **SET_POSITION_TARGET_LOCAL_NED** per member of a relayed plan: target_system = the
     member's sysid, position = its target (type_mask 3576, position only), ``time_boot_ms`` =
     when the plan was made, target_component = the leader's sysid, yaw_rate (ignored by the
     type_mask) = hop count;
3. the usual LOCAL_POSITION_NED + NAMED_VALUE_INT 'cov' pair of the sender's own state.

:func:`bridge.models.picture.payload_wire` computes, without a socket, exactly what a receiver
decodes of these messages, so the in-process multicopter path gives the same pictures as sitl. The
sender's token bucket is applied on the sending node before encoding (:class:`PayloadSender`), in
both engines.
"""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.models import wire
from bridge.models.picture import payload_ages
from bridge.sitl.mavlink import codec, framing
from mock_autopilot.geodesy import GeoOrigin
from planner.picture import PicturePayload, RadioBudget, enforce_budget, make_payload

PIC_NAME = b"pic"
TYPE_MASK_POSITION_ONLY = 3576  # ignore velocity, acceleration, yaw and yaw rate


def payload_messages(payload: PicturePayload, time_s: float, origin: GeoOrigin,
                     altitude_m: float) -> list[tuple[int | None, object]]:
    """``[(sysid or None = the sender's, message), ...]``: the 'pic' header, then the payload frames."""
    body: list[tuple[int | None, object]] = []
    f = wire.ground_to_adsb(payload.ground_ids, payload.ground_xy_m, payload.ground_vel_m_s, origin)
    ages = payload_ages(payload, time_s)
    for k in range(len(f.icao)):
        icao = int(f.icao[k])
        body.append((None, mavlink.MAVLink_adsb_vehicle_message(
            icao & 0xFFFFFFFF, int(f.lat[k]), int(f.lon[k]), mavlink.ADSB_ALTITUDE_TYPE_GEOMETRIC,
            int(f.altitude_mm[k]), int(f.heading_cdeg[k]), int(f.hor_velocity_cm_s[k]), int(f.ver_velocity_cm_s[k]),
            b"G%07d" % (icao % 10_000_000), mavlink.ADSB_EMITTER_TYPE_EMERGENCY_SURFACE, int(ages[k]),
            framing.ADSB_FLAGS, int(min(payload.ground_hops[k], 65535)))))
    for j, u in enumerate(payload.uav_ids.tolist()):
        x, y = payload.uav_xy_m[j]
        vx, vy = payload.uav_vel_m_s[j]
        body.append((u + 1, mavlink.MAVLink_local_position_ned_message(
            int(round(payload.uav_t_s[j] * 1000.0)) & 0xFFFFFFFF, float(x), float(y), -float(altitude_m),
            float(vx), float(vy), 0.0)))
    if payload.plan_leader >= 0:
        t_ms = int(round(payload.plan_t_s * 1000.0)) & 0xFFFFFFFF
        for j, u in enumerate(payload.plan_ids.tolist()):
            x, y = payload.plan_xy_m[j]
            body.append((None, mavlink.MAVLink_set_position_target_local_ned_message(
                t_ms, u + 1, payload.plan_leader + 1, mavlink.MAV_FRAME_LOCAL_NED, TYPE_MASK_POSITION_ONLY,
                float(x), float(y), -float(altitude_m), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, float(payload.plan_hops))))
    head = mavlink.MAVLink_named_value_int_message(int(round(time_s * 1000.0)) & 0xFFFFFFFF, PIC_NAME, len(body))
    return [(None, head)] + body


class PayloadSender:
    """One node's radio for payloads: its token bucket and the forwarding encoders (one per origin sysid)."""

    def __init__(self, budget_bytes_s: float, burst_s: float) -> None:
        self.budget = RadioBudget(budget_bytes_s, burst_s)
        self._enc: dict[int, object] = {}

    def frames(self, payload: PicturePayload | None, time_s: float, own_enc, origin, altitude_m: float) -> list[bytes]:
        """Budget-cut ``payload`` as frames (empty if nothing fits)."""
        cut = enforce_budget(payload, self.budget, time_s)
        if cut is None or cut.size_bytes == 0:
            return []
        out = []
        for sysid, m in payload_messages(cut, time_s, origin, altitude_m):
            if sysid is None:
                out.append(framing.pack(own_enc, m))
            else:
                enc = self._enc.setdefault(sysid, framing.new_encoder(sysid, own_enc.srcComponent))
                out.append(framing.pack(enc, m))
        return out


class PayloadCollector:
    """Groups what follows a 'pic' header into one payload per (sender sysid, time_boot_ms).

    ``feed`` returns True for messages that belong to a payload (the caller must not read them as
    broadcasts); :meth:`pop` hands the finished payload's messages over. ADSB_BATCH objects of the
    fast decoder count as their number of frames.
    """

    def __init__(self) -> None:
        self._open: dict[int, tuple[int, int, list]] = {}  # src -> (t_ms, frames left, items)
        self.done: dict[tuple[int, int], list] = {}

    def feed(self, src_link: int, m) -> bool:
        """Take ``m`` (arrived on the link of sysid ``src_link``) if it is a payload header or frame."""
        t = m.get_type()
        if t == "NAMED_VALUE_INT" and codec.sync_name(m) == PIC_NAME.decode() and m.get_srcSystem() == src_link:
            self._open[src_link] = (int(m.time_boot_ms), int(m.value), [m])
            self._close(src_link)
            return True
        if src_link not in self._open:
            return False
        t_ms, left, items = self._open[src_link]
        n = len(m) if t == "ADSB_BATCH" else 1
        self._open[src_link] = (t_ms, left - n, items + [m])
        self._close(src_link)
        return True

    def _close(self, src: int) -> None:
        t_ms, left, items = self._open[src]
        if left <= 0:
            del self._open[src]
            self.done[(src, t_ms)] = items

    def pop(self, src: int, t_ms: int) -> list:
        """The finished payload messages of ``src`` at ``t_ms`` (header first), or []."""
        return self.done.pop((src, t_ms), [])


def raw_frames(items: list) -> list[bytes]:
    """The frames of collected messages (ADSB batches expand to their frames)."""
    out = []
    for m in items:
        out.extend(m.frames if m.get_type() == "ADSB_BATCH" else [bytes(m.get_msgbuf())])
    return out


def decode_payload(items: list, origin: GeoOrigin) -> PicturePayload | None:
    """A :class:`PicturePayload` from collected messages (header first); None if there were none."""
    if not items:
        return None
    send_s = int(items[0].time_boot_ms) / 1000.0
    batches = [codec.adsb_batch_of(m) if m.get_type() == "ADSB_VEHICLE" else m
               for m in items[1:] if m.get_type() in ("ADSB_BATCH", "ADSB_VEHICLE")]
    if batches:
        f = codec.concat_adsb(batches)
        raw = np.frombuffer(b"".join(p for b in batches for p in b.payloads), dtype=codec._ADSB_DTYPE)  # noqa: SLF001
        ids, xy, vel = wire.adsb_to_ground(f, origin)
        ground = (ids, xy, vel, send_s - raw["tslc"].astype(np.float64), raw["squawk"].astype(np.int64))
    else:
        ground = None
    lpn = [m for m in items[1:] if m.get_type() == "LOCAL_POSITION_NED"]
    uavs = (np.array([m.get_srcSystem() - 1 for m in lpn], np.int64), np.array([[m.x, m.y] for m in lpn]),
            np.array([[m.vx, m.vy] for m in lpn]), np.array([m.time_boot_ms / 1000.0 for m in lpn]),
            np.zeros(len(lpn), np.int64)) if lpn else None
    sp = [m for m in items[1:] if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    plan = (sp[0].target_component - 1, sp[0].time_boot_ms / 1000.0, [m.target_system - 1 for m in sp],
            [[m.x, m.y] for m in sp], int(sp[0].yaw_rate)) if sp else None
    return make_payload(ground, uavs, plan)
