"""PX4 boot profiles: when MAVLink starts, the GPS fixes, the EKF has a position and the health
checks pass, on the vehicle's own clock (which runs from the fleet's start, as PX4 SITL's does
from its process start; it does not wait for a client).

* ``px4`` (the PX4 profile's default): PX4 v1.15.2 SIH as measured (2026-12-23, three cold
  starts): HEARTBEAT, LOCAL_POSITION_NED and GPS_GLOBAL_ORIGIN from ~1.5 s, a GPS fix at once,
  HOME_POSITION from ~2.5 s, EKF2 fusing GPS at ~34.5 s (ATTITUDE and GLOBAL_POSITION_INT only
  from then, ESTIMATOR_STATUS flags 0xe4 -> 0x37f), the health checks passing at ~36 s (SYS_STATUS
  GPS present, PREARM; arming refused with TEMPORARILY_REJECTED before).
* ``fast``: the same sequence compressed into 2 s, for sweeps; only when asked for.

The times are parameters (SIM_MAV_TIME, SIM_HOME_TIME, SIM_POS_TIME, SIM_ARM_TIME; PARAM_SET or
``--set``), kept in causal order (MAVLink <= home <= position <= arming).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Px4BootProfile:
    """Parameter defaults of one way of booting."""

    name: str
    param_defaults: dict[str, float]


PX4 = Px4BootProfile("px4", {"SIM_MAV_TIME": 1.5, "SIM_HOME_TIME": 2.5, "SIM_POS_TIME": 34.5,
                             "SIM_ARM_TIME": 36.0})
FAST = Px4BootProfile("fast", {"SIM_MAV_TIME": 0.0, "SIM_HOME_TIME": 0.5, "SIM_POS_TIME": 1.0,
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
    home_s: float
    position_s: float
    arm_s: float

    @classmethod
    def from_params(cls, params) -> "Px4BootTimes":
        mav = max(float(params["SIM_MAV_TIME"]), 0.0)
        home = max(float(params["SIM_HOME_TIME"]), mav)
        pos = max(float(params["SIM_POS_TIME"]), home)
        arm = max(float(params["SIM_ARM_TIME"]), pos)
        return cls(mav, home, pos, arm)
