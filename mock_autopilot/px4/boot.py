"""PX4 boot profiles: when MAVLink starts, the GPS fixes, the EKF has a position and the health
checks pass, on the vehicle's own clock (which runs from the fleet's start, as PX4 SITL's does
from its process start; it does not wait for a client).

* ``px4`` (the PX4 profile's default): PX4 v1.15.2 SIH as measured: HEARTBEAT from 1.3-2.3 s,
  arming refused (TEMPORARILY_REJECTED) for the first 34-38 s while the health checks fail.
* ``fast``: the same sequence compressed into 2 s, for sweeps; only when asked for.

The times are parameters (SIM_MAV_TIME, SIM_GPS_TIME, SIM_POS_TIME, SIM_ARM_TIME; PARAM_SET or
``--set``), kept in causal order (MAVLink <= GPS <= position <= arming).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Px4BootProfile:
    """Parameter defaults of one way of booting."""

    name: str
    param_defaults: dict[str, float]


PX4 = Px4BootProfile("px4", {"SIM_MAV_TIME": 1.5, "SIM_GPS_TIME": 6.0, "SIM_POS_TIME": 20.0,
                             "SIM_ARM_TIME": 35.0})
FAST = Px4BootProfile("fast", {"SIM_MAV_TIME": 0.0, "SIM_GPS_TIME": 0.5, "SIM_POS_TIME": 1.0,
                               "SIM_ARM_TIME": 2.0})
PROFILES = {p.name: p for p in (PX4, FAST)}


def profile(name_or_profile: "str | Px4BootProfile | None") -> Px4BootProfile:
    """The profile for "px4" / "fast" (None: "px4"); ValueError for anything else."""
    if isinstance(name_or_profile, Px4BootProfile):
        return name_or_profile
    key = "px4" if name_or_profile is None else str(name_or_profile).lower()
    if key not in PROFILES:
        raise ValueError(f"PX4 boot profile must be one of {sorted(PROFILES)}, got {name_or_profile!r}")
    return PROFILES[key]


@dataclass(frozen=True)
class Px4BootTimes:
    """Effective event times (s of vehicle time), in causal order."""

    mavlink_s: float
    gps_s: float
    position_s: float
    arm_s: float

    @classmethod
    def from_params(cls, params) -> "Px4BootTimes":
        mav = max(float(params["SIM_MAV_TIME"]), 0.0)
        gps = max(float(params["SIM_GPS_TIME"]), mav)
        pos = max(float(params["SIM_POS_TIME"]), gps)
        arm = max(float(params["SIM_ARM_TIME"]), pos)
        return cls(mav, gps, pos, arm)
