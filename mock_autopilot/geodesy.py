"""ArduPilot's flat-earth Location maths, the one copy both sides of the link use.

``Location::offset`` (north/east metres -> degE7) and ``Location::get_distance_NE`` (degE7 ->
north/east metres) about an origin, with ``LOCATION_SCALING_FACTOR`` metres per 1e-7 degree of
latitude and the origin's longitude scale. The mock owns this module (it imports nothing of
survnet); the bridge imports it for its own conversions (``bridge/models/wire.py``), so the
vehicle and the ground station can never disagree about where a degree is. numpy, with 1-D
arrays (every ADSB batch) in one compiled call each way; arrays or scalars in, arrays out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

#: ArduPilot's LOCATION_SCALING_FACTOR: metres per 1e-7 degree of latitude (Location.cpp).
LATLON_TO_M = 0.011131884502145034
_LAT_MAX_E7 = 900_000_000
_LON_HALF_E7 = 1_800_000_000


@dataclass(frozen=True)
class GeoOrigin:
    """A geodetic origin: the field's south-west corner / the EKF origin at home.

    Attributes:
        lat_deg, lon_deg: WGS84 degrees; alt_m: AMSL metres. The default is ArduPilot SITL's
        default home (CMAC), so an external SITL "just works".
    """

    lat_deg: float = -35.363261
    lon_deg: float = 149.165230
    alt_m: float = 584.0

    @property
    def lat_e7(self) -> int:
        """Latitude in degE7, rounded to the nearest."""
        return int(round(self.lat_deg * 1e7))

    @property
    def lon_e7(self) -> int:
        """Longitude in degE7, rounded to the nearest."""
        return int(round(self.lon_deg * 1e7))

    @property
    def lon_scale(self) -> float:
        """ArduPilot's longitude_scale: metres per degE7 of longitude / of latitude (>= 0.01)."""
        return max(math.cos(math.radians(self.lat_e7 * 1e-7)), 0.01)


def _wrap_lon_e7(lon: np.ndarray) -> np.ndarray:
    # only values past the antimeridian are wrapped: the modulo would round the others
    out_of_range = np.abs(lon) > _LON_HALF_E7
    if not np.any(out_of_range):
        return lon
    return np.where(out_of_range, (lon + _LON_HALF_E7) % (2 * _LON_HALF_E7) - _LON_HALF_E7, lon)


def offset_e7(origin: GeoOrigin, north_m, east_m) -> tuple[np.ndarray, np.ndarray]:
    """North/east metres from ``origin`` -> (lat, lon) degE7 int64 arrays, as ``Location::offset``.

    Non-finite input gives the origin (never raise on a bad state); latitude is clamped to the
    poles and longitude wrapped at the antimeridian.
    """
    n = np.asarray(north_m, dtype=np.float64)
    e = np.asarray(east_m, dtype=np.float64)
    if n.ndim == 1 and e.shape == n.shape:  # the hot path (every ADSB batch): one compiled call
        ok, lat, lon = _offset_kernel(n, e, float(origin.lat_e7), float(origin.lon_e7),
                                      LATLON_TO_M * origin.lon_scale)
        if ok:
            return lat, lon
    return _offset_numpy(origin, n, e)


def _offset_numpy(origin: GeoOrigin, n: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`offset_e7` in numpy, any shape (and the reference the compiled path is tested against)."""
    n = np.where(np.isfinite(n), n, 0.0)
    e = np.where(np.isfinite(e), e, 0.0)
    lat = np.clip(origin.lat_e7 + n / LATLON_TO_M, -_LAT_MAX_E7, _LAT_MAX_E7)
    lon = _wrap_lon_e7(origin.lon_e7 + e / (LATLON_TO_M * origin.lon_scale))
    return np.rint(lat).astype(np.int64), np.rint(lon).astype(np.int64)


@njit(cache=True)
def _offset_kernel(n, e, lat0, lon0, lon_m_per_e7):
    """:func:`_offset_numpy` for 1-D arrays, the same operations in the same order; ``ok`` False
    (and the caller falls back to numpy) when a longitude needs wrapping."""
    k = n.shape[0]
    lat = np.empty(k, dtype=np.int64)
    lon = np.empty(k, dtype=np.int64)
    for i in range(k):
        nn = n[i] if np.isfinite(n[i]) else 0.0
        ee = e[i] if np.isfinite(e[i]) else 0.0
        la = min(max(lat0 + nn / LATLON_TO_M, -_LAT_MAX_E7), _LAT_MAX_E7)
        lo = lon0 + ee / lon_m_per_e7
        if abs(lo) > _LON_HALF_E7:
            return False, lat, lon
        lat[i] = np.rint(la)
        lon[i] = np.rint(lo)
    return True, lat, lon


def distance_ne_m(origin: GeoOrigin, lat_e7, lon_e7) -> tuple[np.ndarray, np.ndarray]:
    """(lat, lon) degE7 -> north/east metres from ``origin``, as ``Location::get_distance_NE``."""
    lat = np.asarray(lat_e7, dtype=np.int64)
    lon = np.asarray(lon_e7, dtype=np.int64)
    if lat.ndim == 1 and lon.shape == lat.shape:
        ok, north, east = _distance_kernel(lat, lon, origin.lat_e7, origin.lon_e7, LATLON_TO_M * origin.lon_scale)
        if ok:
            return north, east
    return _distance_numpy(origin, lat, lon)


def _distance_numpy(origin: GeoOrigin, lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`distance_ne_m` in numpy, any shape (the compiled path's reference)."""
    dlat = lat - origin.lat_e7
    dlon = _wrap_lon_e7(lon - origin.lon_e7)
    return dlat * LATLON_TO_M, dlon * (LATLON_TO_M * origin.lon_scale)


@njit(cache=True)
def _distance_kernel(lat, lon, lat0, lon0, lon_m_per_e7):
    """:func:`_distance_numpy` for 1-D arrays; ``ok`` False when a longitude difference needs wrapping."""
    k = lat.shape[0]
    north = np.empty(k)
    east = np.empty(k)
    for i in range(k):
        dlon = lon[i] - lon0
        if abs(dlon) > _LON_HALF_E7:
            return False, north, east
        north[i] = float(lat[i] - lat0) * LATLON_TO_M
        east[i] = float(dlon) * lon_m_per_e7
    return True, north, east
