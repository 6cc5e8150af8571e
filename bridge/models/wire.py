"""What a value looks like after one trip over MAVLink, computed without MAVLink: the bridge's units.

Frames. The field is x north, y east, metres from its south-west corner. The bundled mock's NED
frame uses the same origin (z down, so altitude is ``-z``); an external autopilot has its own EKF
origin, so the bridge maps its GLOBAL_POSITION_INT through a configured :class:`GeoOrigin`
(the geodetic position of the field's south-west corner).

Wire types:

- LOCAL_POSITION_NED / SET_POSITION_TARGET_LOCAL_NED: float32 metres and m/s;
- ADSB_VEHICLE (ground telemetry): lat/lon int32 degE7, altitude int32 mm, heading uint16 cdeg,
  hor_velocity uint16 cm/s, ver_velocity int16 cm/s.

Every ``*_wire`` function returns exactly what the receiving side decodes, so the in-process
engine and the sitl engine see bit-identical values. numpy (with a few compiled loops that repeat
numpy's operations where the call count made it slow); no pymavlink, no sockets (the MAVLink
codec, ``bridge/sitl/mavlink/codec.py``, builds on these).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

# The one copy of ArduPilot's Location maths, owned by the mock (it imports nothing of survnet).
from mock_autopilot.geodesy import GeoOrigin, distance_ne_m, offset_e7

# --------------------------------------------------------------------------------------------
# Geodetic <-> field (flat earth about the origin: mock_autopilot/geodesy.py, ArduPilot's Location)


def field_to_degE7(xy_m: np.ndarray, origin: GeoOrigin) -> tuple[np.ndarray, np.ndarray]:
    """``(n, 2)`` field metres -> (lat degE7, lon degE7) int64 arrays, rounded to the nearest."""
    xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    return offset_e7(origin, xy[:, 0], xy[:, 1])


def degE7_to_field(lat: np.ndarray, lon: np.ndarray, origin: GeoOrigin) -> np.ndarray:
    """(lat, lon) degE7 integers -> ``(n, 2)`` field metres (float64)."""
    x, y = distance_ne_m(origin, lat, lon)
    out = np.empty((np.size(x), 2))  # (np.stack's values, a quarter of its cost)
    out[:, 0], out[:, 1] = np.reshape(x, -1), np.reshape(y, -1)
    return out


# --------------------------------------------------------------------------------------------
# Ground telemetry: ADSB_VEHICLE integer fields


@dataclass(frozen=True)
class AdsbFields:
    """Integer ADSB_VEHICLE fields of ``n`` ground agents (one row each, int64 arrays ``(n,)``).

    Attributes:
        icao: ICAO_address (uint32) = ground agent id; lat, lon: degE7; altitude_mm: AMSL mm;
        heading_cdeg: course over ground, 0..35999 cdeg (0 = north, clockwise);
        hor_velocity_cm_s: ground speed, cm/s (0..65535); ver_velocity_cm_s: up positive, cm/s.
    """

    icao: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    altitude_mm: np.ndarray
    heading_cdeg: np.ndarray
    hor_velocity_cm_s: np.ndarray
    ver_velocity_cm_s: np.ndarray


def ground_to_adsb(ids: np.ndarray, xy_m: np.ndarray, vel_m_s: np.ndarray, origin: GeoOrigin) -> AdsbFields:
    """Ground agents' field state -> the integer fields their ADSB_VEHICLE messages carry."""
    ids = np.asarray(ids, dtype=np.int64).reshape(-1)
    v = np.asarray(vel_m_s, dtype=np.float64).reshape(-1, 2)
    lat, lon = field_to_degE7(xy_m, origin)
    speed = np.hypot(v[:, 0], v[:, 1])
    heading = np.degrees(np.arctan2(v[:, 1], v[:, 0])) % 360.0
    ok, heading_cdeg, hor_velocity = _adsb_integers(heading, speed)
    if not ok:  # a non-finite velocity: numpy's own casts, whatever they give
        heading_cdeg = np.rint(heading * 100.0).astype(np.int64) % 36000
        hor_velocity = np.clip(np.rint(speed * 100.0), 0, 65535).astype(np.int64)
    n = ids.shape[0]
    return AdsbFields(
        icao=ids,
        lat=lat,
        lon=lon,
        altitude_mm=np.full(n, int(round(origin.alt_m * 1000.0)), dtype=np.int64),
        heading_cdeg=heading_cdeg,
        hor_velocity_cm_s=hor_velocity,
        ver_velocity_cm_s=np.zeros(n, dtype=np.int64),
    )


@njit(cache=True)
def _adsb_integers(heading_deg, speed_m_s):
    """``rint(heading * 100) % 36000`` and ``clip(rint(speed * 100), 0, 65535)`` as int64, numpy's
    operations in one call; ``ok`` False on a non-finite value (the caller uses numpy then)."""
    n = heading_deg.shape[0]
    cdeg = np.empty(n, dtype=np.int64)
    cm_s = np.empty(n, dtype=np.int64)
    for i in range(n):
        h = np.rint(heading_deg[i] * 100.0)
        s = np.rint(speed_m_s[i] * 100.0)
        if not (np.isfinite(h) and np.isfinite(s)):
            return False, cdeg, cm_s
        cdeg[i] = int(h) % 36000
        cm_s[i] = int(min(max(s, 0.0), 65535.0))
    return True, cdeg, cm_s


def adsb_to_ground(f: AdsbFields, origin: GeoOrigin) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ADSB_VEHICLE integer fields -> (ids ``(n,)``, xy ``(n, 2)`` m, velocity ``(n, 2)`` m/s)."""
    xy = degE7_to_field(f.lat, f.lon, origin)
    speed = np.asarray(f.hor_velocity_cm_s, dtype=np.float64) / 100.0
    h = np.radians(np.asarray(f.heading_cdeg, dtype=np.float64) / 100.0)
    return np.asarray(f.icao, dtype=np.int64), xy, _polar_to_xy(speed, np.cos(h), np.sin(h))


@njit(cache=True)
def _polar_to_xy(speed, cos_h, sin_h):
    """``(n, 2)`` rows ``(speed * cos, speed * sin)`` (np.stack of the two products, in one call)."""
    out = np.empty((speed.shape[0], 2))
    for i in range(speed.shape[0]):
        out[i, 0] = speed[i] * cos_h[i]
        out[i, 1] = speed[i] * sin_h[i]
    return out


def ground_wire(ids, xy_m, vel_m_s, origin: GeoOrigin) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What a planner decodes from these agents' ADSB_VEHICLE messages, without a socket."""
    return adsb_to_ground(ground_to_adsb(ids, xy_m, vel_m_s, origin), origin)


# --------------------------------------------------------------------------------------------
# Own state and setpoints: float32 NED


def f32(a) -> np.ndarray:
    """Round to float32 (the MAVLink wire type of LOCAL_POSITION_NED and setpoints), as float64."""
    return np.asarray(a, dtype=np.float64).astype(np.float32).astype(np.float64)


def ned_to_field_xy(north_m: float, east_m: float) -> np.ndarray:
    """Bundled-mock NED (same origin as the field) -> field ``(2,)`` x north, y east, metres."""
    return np.array([north_m, east_m], dtype=np.float64)


def field_to_ned(xy_m, altitude_m: float) -> np.ndarray:
    """Field ``(..., 2)`` metres and altitude (m, up) -> NED ``(..., 3)`` metres (z = -altitude)."""
    xy = np.asarray(xy_m, dtype=np.float64)
    z = np.full(xy.shape[:-1] + (1,), -float(altitude_m))
    return np.concatenate([xy, z], axis=-1)


def global_to_field_xy(lat_degE7: int, lon_degE7: int, origin: GeoOrigin) -> np.ndarray:
    """GLOBAL_POSITION_INT lat/lon -> field ``(2,)`` metres through the geodetic origin."""
    return degE7_to_field(np.array([lat_degE7]), np.array([lon_degE7]), origin)[0]


def broadcast_wire(xy_m, vel_m_s) -> tuple[np.ndarray, np.ndarray]:
    """What a receiver decodes of a broadcast's position and velocity: float32-rounded copies."""
    return f32(xy_m), f32(vel_m_s)




def command_wire(velocity_xy_m_s) -> np.ndarray:
    """``(3,)`` NED velocity setpoint as it goes on the wire: float32, non-finite -> 0, vz = 0."""
    return commands_wire(np.asarray(velocity_xy_m_s, dtype=np.float64).reshape(1, 2))[0]


def commands_wire(velocities_xy_m_s: np.ndarray) -> np.ndarray:
    """``(U, 3)`` :func:`command_wire` of ``(U, 2)`` velocities (m/s; the rounding is per value)."""
    return _setpoints(np.ascontiguousarray(velocities_xy_m_s, dtype=np.float64).reshape(-1, 2))


@njit(cache=True)
def _setpoints(v):
    """``(U, 3)``: non-finite -> 0, rounded through float32 (numpy's cast), vz = 0."""
    out = np.zeros((v.shape[0], 3))
    for i in range(v.shape[0]):
        for c in range(2):
            x = v[i, c]
            out[i, c] = np.float64(np.float32(x)) if np.isfinite(x) else 0.0
    return out
