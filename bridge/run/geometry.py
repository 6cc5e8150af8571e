"""Where the mission happens: start positions, the field's geodetic origin, what planners know in advance.

Shared by every engine (and by ``--print-homes`` / the ArduPilot launcher, which put each SITL's
home at its UAV's start corner).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bridge.models.operations import base_xy_m
from bridge.models.wire import field_to_degE7
from mock_autopilot.geodesy import GeoOrigin


def initial_uav_positions(n_uavs: int, square_m: float, field_size_m: float) -> np.ndarray:
    """``(U, 2)`` start positions: the corners of a ``square_m`` square centred on the field.

    The paper's 4 UAVs start as a 300 x 300 square at the centre. Further UAVs (if any) go on
    the same square's edges, evenly spaced, so the airborne network starts connected.
    """
    c = field_size_m / 2.0
    h = square_m / 2.0
    corners = np.array([[c - h, c - h], [c - h, c + h], [c + h, c + h], [c + h, c - h]])
    if n_uavs <= 4:
        return corners[:n_uavs].copy()
    t = np.arange(n_uavs) * 4.0 / n_uavs  # position along the perimeter in edge units
    edge = t.astype(int)
    frac = (t - edge)[:, None]
    return corners[edge] + frac * (corners[(edge + 1) % 4] - corners[edge])


@dataclass(frozen=True)
class MissionGeometry:
    """What every planner knows of the mission before it starts (not the world's state)."""

    radio_range_m: float
    field_size_m: float
    dt_s: float
    altitude_m: float
    radio_budget_bytes_s: float = 1e9  # payload budget (sitl.radio.budget_bytes_s)
    burst_s: float = 2.0  # its token bucket depth (planner.swarm.burst_s)


def geodetic_origin(scenario) -> GeoOrigin:
    """The scenario's geodetic origin of the field (``sitl.origin_*``)."""
    s = scenario.sitl
    return GeoOrigin(s.origin_lat_deg, s.origin_lon_deg, s.origin_alt_m)


def mission_geometry(scenario) -> MissionGeometry:
    """What each planner knows in advance."""
    return MissionGeometry(scenario.uav.radio_range_m, scenario.field_size_m, scenario.dt_s, scenario.uav.altitude_m,
                           scenario.sitl.radio.budget_bytes_s, scenario.planner.swarm.burst_s)


def start_positions(scenario) -> np.ndarray:
    """``(U, 2)`` the scenario's UAV start positions (metres, field frame): the ``n_uavs`` on station,
    then the ``uav.spares`` at the base (``uav.base_m``; issue 22), where their autopilots' homes are."""
    u = scenario.uav
    corners = initial_uav_positions(u.n_uavs, u.initial_square_m, scenario.field_size_m)
    if not u.spares:
        return corners
    return np.vstack([corners, np.tile(np.asarray(base_xy_m(scenario), dtype=np.float64), (u.spares, 1))])


def autopilot_homes(scenario) -> list[str]:
    """Each UAV's start corner as ArduPilot SITL's ``--home LAT,LON,ALT,YAW`` value (degrees, metres AMSL).

    An external autopilot must start where the field puts its UAV: the engine maps its
    GLOBAL_POSITION_INT to field coordinates through the same geodetic origin.
    """
    origin = geodetic_origin(scenario)
    lat, lon = field_to_degE7(start_positions(scenario), origin)
    return [f"{la / 1e7:.7f},{lo / 1e7:.7f},{origin.alt_m:g},0" for la, lo in zip(lat, lon)]
