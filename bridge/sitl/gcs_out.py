"""``sitl.gcs_out``: a ground station (MAVProxy, QGroundControl) sees the UAVs and the ground team.

A :class:`GcsForwarder` sends over UDP (``udp:HOST:PORT``, like MAVProxy's ``--out``):

* every frame the vehicles send on their autopilot links (HEARTBEAT, positions, ACKs...), tapped
  where the link writes its tlog (:meth:`GcsForwarder.tap`), so the ground station sees each
  vehicle under its own sysid; the planners' own frames (sysid 255) are not forwarded, so the
  ground station does not see a second GCS;
* the ground agents' true positions as ADSB_VEHICLE (ICAO address = agent id, callsign
  ``G0000017``), ``ground_rate_hz`` times per wall-clock second, encoded by the codec's
  :func:`~bridge.sitl.mavlink.framing.pack_adsb_frames`. They are sent as the first vehicle's ADS-B
  receiver (its sysid, component MAV_COMP_ID_ADSB): ground stations take ADSB_VEHICLE from a
  vehicle they know, as ArduPilot forwards what its ADS-B-in hears.

Read-only: nothing from the ground station reaches the vehicles. Never slows the run: one
non-blocking ``sendto`` per frame (ADSB packed into <= 1400-byte datagrams, below a LAN MTU);
a full socket buffer drops the datagram and counts it, nobody listening costs nothing.
"""

from __future__ import annotations

import socket
import time
from typing import Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.forms.urls import gcs_url_problem
from bridge.models import wire
from bridge.sitl.mavlink import codec, framing

#: Largest datagram of packed ADSB frames (bytes): fits an Ethernet MTU without fragmentation.
MAX_DATAGRAM = 1400
#: MAVLink magic bytes and the offset of the sender sysid in each frame version.
_SYSID_AT = {0xFD: 5, 0xFE: 3}


def parse_gcs_url(url: str) -> tuple[str, int]:
    """``udp:HOST:PORT`` (HOST an IPv4 address or ``localhost``) -> (host, port); ValueError otherwise."""
    problem = gcs_url_problem(url)
    if problem:
        raise ValueError(problem)
    _, host, port = url.strip().split(":")
    return ("127.0.0.1" if host == "localhost" else host), int(port)


class _Tap:
    """Stands in for a link's TlogWriter: writes the tlog (if any) and forwards vehicle frames."""

    def __init__(self, fwd: "GcsForwarder", tlog) -> None:
        self._fwd, self._tlog = fwd, tlog

    def write(self, frame: bytes, time_s: float) -> None:
        if self._tlog is not None:
            self._tlog.write(frame, time_s)
        self._fwd.forward(frame)

    def write_all(self, frames: list[bytes], time_s: float) -> None:
        for frame in frames:
            self.write(frame, time_s)

    def flush(self) -> None:
        if self._tlog is not None:
            self._tlog.flush()

    def close(self) -> None:
        if self._tlog is not None:
            self._tlog.close()


class GcsForwarder:
    """UDP feed of a sitl run for a ground station (see module doc).

    Args:
        url: ``udp:HOST:PORT``.
        origin: the run's :class:`~mock_autopilot.geodesy.GeoOrigin` (field metres -> lat/lon).
        ground_rate_hz: ADSB updates of the whole ground team per wall-clock second.
        clock: wall seconds (injectable for tests).
    """

    def __init__(self, url: str, origin, ground_rate_hz: float = 2.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.addr = parse_gcs_url(url)
        self.origin = origin
        self.period_s = 1.0 / float(ground_rate_hz)
        self._clock = clock
        self._next_ground = -float("inf")
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self.vehicle_sysid: int | None = None  # first vehicle seen: the ADSB receiver
        self._enc = None
        self.frames_sent = 0
        self.datagrams_dropped = 0

    def tap(self, tlog=None) -> _Tap:
        """A tlog stand-in for an autopilot link: ``tlog`` still gets every frame."""
        return _Tap(self, tlog)

    def _send(self, data: bytes) -> bool:
        try:
            self._sock.sendto(data, self.addr)
            return True
        except OSError:  # buffer full (EAGAIN), host unreachable, ...: drop, never wait
            self.datagrams_dropped += 1
            return False

    def forward(self, frame: bytes) -> None:
        """Send one frame of an autopilot link if a vehicle (not a planner) sent it."""
        at = _SYSID_AT.get(frame[0]) if frame else None
        if at is None or len(frame) <= at:
            return
        sysid = frame[at]
        if sysid == codec.PLANNER_SYSID:
            return
        if self.vehicle_sysid is None:
            self.vehicle_sysid = sysid
        if self._send(frame):
            self.frames_sent += 1

    def ground(self, ground_xy_m, ground_vel_m_s) -> bool:
        """The ground team ``(N, 2)`` positions (m) and velocities (m/s) as ADSB_VEHICLE, if due.

        Returns True if sent (at most ``ground_rate_hz`` per wall second; the first call always).
        """
        now = self._clock()
        if now < self._next_ground:
            return False
        self._next_ground = now + self.period_s
        if self._enc is None:
            self._enc = framing.new_encoder(self.vehicle_sysid or 1, mavlink.MAV_COMP_ID_ADSB)
        xy = np.asarray(ground_xy_m, dtype=np.float64).reshape(-1, 2)
        f = wire.ground_to_adsb(np.arange(len(xy)), xy, ground_vel_m_s, self.origin)
        chunk: list[bytes] = []
        size = 0
        for frame in framing.pack_adsb_frames(self._enc, f) + [b""]:
            if chunk and (not frame or size + len(frame) > MAX_DATAGRAM):
                if self._send(b"".join(chunk)):
                    self.frames_sent += len(chunk)
                chunk, size = [], 0
            if frame:
                chunk.append(frame)
                size += len(frame)
        return True

    def stats(self) -> dict:
        """For summary.json: where it sent, frames sent, datagrams dropped."""
        return {"url": f"udp:{self.addr[0]}:{self.addr[1]}", "frames_sent": self.frames_sent,
                "datagrams_dropped": self.datagrams_dropped}

    def close(self) -> None:
        """Close the socket (idempotent)."""
        self._sock.close()
