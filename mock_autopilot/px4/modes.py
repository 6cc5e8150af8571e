"""PX4's flight modes as PX4 v1.15 numbers them: nav states, custom_mode, base_mode, requirements.

Sources (upstream commit 4817c061): ``msg/VehicleStatus.msg`` (NAVIGATION_STATE_*),
``src/modules/commander/px4_custom_mode.h`` (main mode in custom_mode bits 16-23, sub mode in
bits 24-31), ``Commander::handle_command`` (DO_SET_MODE), ``ModeUtil/control_mode.cpp`` (the
control flags HEARTBEAT's base_mode is made of) and ``ModeUtil/mode_requirements.cpp``.
"""

from __future__ import annotations

import enum
import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

M = mavlink2


class NavState(enum.IntEnum):
    """vehicle_status.nav_state."""

    MANUAL = 0
    ALTCTL = 1
    POSCTL = 2
    AUTO_MISSION = 3
    AUTO_LOITER = 4
    AUTO_RTL = 5
    POSITION_SLOW = 6
    ACRO = 10
    DESCEND = 12
    TERMINATION = 13
    OFFBOARD = 14
    STAB = 15
    AUTO_TAKEOFF = 17
    AUTO_LAND = 18
    AUTO_FOLLOW_TARGET = 19
    AUTO_PRECLAND = 20
    ORBIT = 21


class MainMode(enum.IntEnum):
    """PX4_CUSTOM_MAIN_MODE."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7
    RATTITUDE_LEGACY = 8
    SIMPLE = 9
    TERMINATION = 10


class AutoSubMode(enum.IntEnum):
    """PX4_CUSTOM_SUB_MODE_AUTO."""

    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6
    FOLLOW_TARGET = 8
    PRECLAND = 9


#: get_px4_custom_mode(): nav state -> (main mode, sub mode). DESCEND shows as AUTO.LAND.
_CUSTOM: dict[NavState, tuple[int, int]] = {
    NavState.MANUAL: (MainMode.MANUAL, 0), NavState.ALTCTL: (MainMode.ALTCTL, 0),
    NavState.POSCTL: (MainMode.POSCTL, 0), NavState.POSITION_SLOW: (MainMode.POSCTL, 2),
    NavState.AUTO_MISSION: (MainMode.AUTO, AutoSubMode.MISSION),
    NavState.AUTO_LOITER: (MainMode.AUTO, AutoSubMode.LOITER),
    NavState.AUTO_RTL: (MainMode.AUTO, AutoSubMode.RTL), NavState.ACRO: (MainMode.ACRO, 0),
    NavState.DESCEND: (MainMode.AUTO, AutoSubMode.LAND),
    NavState.TERMINATION: (MainMode.TERMINATION, 0), NavState.OFFBOARD: (MainMode.OFFBOARD, 0),
    NavState.STAB: (MainMode.STABILIZED, 0), NavState.AUTO_TAKEOFF: (MainMode.AUTO, AutoSubMode.TAKEOFF),
    NavState.AUTO_LAND: (MainMode.AUTO, AutoSubMode.LAND),
    NavState.AUTO_FOLLOW_TARGET: (MainMode.AUTO, AutoSubMode.FOLLOW_TARGET),
    NavState.AUTO_PRECLAND: (MainMode.AUTO, AutoSubMode.PRECLAND),
    NavState.ORBIT: (MainMode.POSCTL, 1),
}

#: DO_SET_MODE's AUTO sub modes (Commander::handle_command); sub 0 means AUTO.MISSION.
_AUTO_SUB_TO_NAV = {AutoSubMode.LOITER: NavState.AUTO_LOITER, AutoSubMode.MISSION: NavState.AUTO_MISSION,
                    AutoSubMode.RTL: NavState.AUTO_RTL, AutoSubMode.TAKEOFF: NavState.AUTO_TAKEOFF,
                    AutoSubMode.LAND: NavState.AUTO_LAND, AutoSubMode.FOLLOW_TARGET: NavState.AUTO_FOLLOW_TARGET,
                    AutoSubMode.PRECLAND: NavState.AUTO_PRECLAND}
_MAIN_TO_NAV = {MainMode.MANUAL: NavState.MANUAL, MainMode.ALTCTL: NavState.ALTCTL,
                MainMode.ACRO: NavState.ACRO, MainMode.STABILIZED: NavState.STAB,
                MainMode.OFFBOARD: NavState.OFFBOARD}

#: What DO_SET_MODE asks for: a nav state, nothing (a main mode PX4 ignores: ACK 0, no change)
#: or a refusal ("Unsupported auto mode": ACK 1).
UNSUPPORTED_AUTO = "unsupported auto mode"


def custom_mode(nav: NavState) -> int:
    """HEARTBEAT custom_mode of a nav state: main mode << 16 | sub mode << 24."""
    main, sub = _CUSTOM.get(nav, (0, 0))
    return (int(main) << 16) | (int(sub) << 24)


def main_sub(custom: int) -> tuple[int, int]:
    """(main mode, sub mode) of a HEARTBEAT custom_mode."""
    return (int(custom) >> 16) & 0xFF, (int(custom) >> 24) & 0xFF


def to_uint8(x: float) -> int:
    """``(uint8_t)x`` of a float as PX4 casts a command parameter (x86: truncation, then the low
    byte of the int32; NaN and out-of-range values give INT32_MIN's low byte, 0)."""
    if not math.isfinite(x) or not -2.0**31 <= x < 2.0**31:
        return 0
    return int(x) & 0xFF


def nav_state_for_set_mode(base_mode: int, main: int, sub: int) -> "NavState | str | None":
    """Commander's DO_SET_MODE: the nav state asked for, None (nothing to change) or
    :data:`UNSUPPORTED_AUTO`. ``base_mode``, ``main``, ``sub``: param1..3 as uint8."""
    if base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        if main == MainMode.POSCTL:
            return NavState.POSITION_SLOW if sub == 2 else NavState.POSCTL
        if main == MainMode.AUTO:
            if sub == 0:
                return NavState.AUTO_MISSION
            if sub in _AUTO_SUB_TO_NAV:
                return _AUTO_SUB_TO_NAV[AutoSubMode(sub)]
            return UNSUPPORTED_AUTO  # (the EXTERNAL1..8 modes need a registered external mode)
        return _MAIN_TO_NAV.get(main)  # type: ignore[call-overload]
    # the standard base-mode flags
    if base_mode & M.MAV_MODE_FLAG_AUTO_ENABLED:
        return NavState.AUTO_MISSION
    if base_mode & M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED:
        if base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED:
            return NavState.POSCTL
        if base_mode & M.MAV_MODE_FLAG_STABILIZE_ENABLED:
            return NavState.STAB
        return NavState.MANUAL
    return None


AUTO_STATES = frozenset({NavState.AUTO_MISSION, NavState.AUTO_LOITER, NavState.AUTO_RTL,
                         NavState.AUTO_TAKEOFF, NavState.AUTO_LAND, NavState.AUTO_PRECLAND,
                         NavState.DESCEND})
MANUAL_STATES = frozenset({NavState.MANUAL, NavState.STAB, NavState.ALTCTL, NavState.POSCTL,
                           NavState.POSITION_SLOW, NavState.ACRO})
_ATTITUDE_STATES = frozenset({NavState.MANUAL, NavState.STAB, NavState.ALTCTL, NavState.POSCTL,
                              NavState.POSITION_SLOW, NavState.ORBIT, NavState.AUTO_FOLLOW_TARGET}) | AUTO_STATES


def base_mode(nav: NavState, armed: bool, offboard_active: bool) -> int:
    """HEARTBEAT base_mode as MavlinkStreamHeartbeat builds it from the control flags:
    custom-mode flag, armed, manual input (manual modes), stabilize (attitude control), and
    auto + guided + stabilize in the AUTO modes. ``offboard_active``: OFFBOARD has a position,
    velocity or acceleration setpoint (then attitude control is on)."""
    mode = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        mode |= M.MAV_MODE_FLAG_SAFETY_ARMED
    if nav in MANUAL_STATES:
        mode |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if nav in _ATTITUDE_STATES and nav != NavState.ACRO or (nav == NavState.OFFBOARD and offboard_active):
        mode |= M.MAV_MODE_FLAG_STABILIZE_ENABLED
    if nav in AUTO_STATES:
        mode |= M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
    return mode


class Req(enum.Flag):
    """failsafe_flags mode requirements (mode_req_*)."""

    ATTITUDE = enum.auto()        # angular velocity and attitude
    LOCAL_POSITION = enum.auto()
    LOCAL_POSITION_RELAXED = enum.auto()
    GLOBAL_POSITION = enum.auto()
    LOCAL_ALT = enum.auto()
    MISSION = enum.auto()
    OFFBOARD_SIGNAL = enum.auto()
    HOME_POSITION = enum.auto()
    PREVENT_ARMING = enum.auto()
    MANUAL_CONTROL = enum.auto()
    NONE = 0


_R = Req
#: mode_util::getModeRequirements for a multicopter.
REQUIREMENTS: dict[NavState, Req] = {
    NavState.MANUAL: _R.MANUAL_CONTROL,
    NavState.ALTCTL: _R.ATTITUDE | _R.LOCAL_ALT | _R.MANUAL_CONTROL,
    NavState.POSCTL: _R.ATTITUDE | _R.LOCAL_ALT | _R.LOCAL_POSITION_RELAXED | _R.MANUAL_CONTROL,
    NavState.POSITION_SLOW: _R.ATTITUDE | _R.LOCAL_ALT | _R.LOCAL_POSITION_RELAXED | _R.MANUAL_CONTROL,
    NavState.AUTO_MISSION: _R.ATTITUDE | _R.LOCAL_POSITION | _R.GLOBAL_POSITION | _R.LOCAL_ALT | _R.MISSION,
    NavState.AUTO_LOITER: _R.ATTITUDE | _R.LOCAL_POSITION | _R.GLOBAL_POSITION | _R.LOCAL_ALT,
    NavState.AUTO_RTL: (_R.ATTITUDE | _R.LOCAL_POSITION | _R.GLOBAL_POSITION | _R.LOCAL_ALT
                        | _R.HOME_POSITION | _R.PREVENT_ARMING),
    NavState.ACRO: _R.ATTITUDE | _R.MANUAL_CONTROL,
    NavState.DESCEND: _R.ATTITUDE | _R.LOCAL_ALT | _R.PREVENT_ARMING,
    NavState.TERMINATION: _R.PREVENT_ARMING,
    NavState.OFFBOARD: _R.ATTITUDE | _R.OFFBOARD_SIGNAL,
    NavState.STAB: _R.ATTITUDE | _R.MANUAL_CONTROL,
    NavState.AUTO_TAKEOFF: _R.ATTITUDE | _R.LOCAL_POSITION | _R.LOCAL_ALT,
    NavState.AUTO_LAND: _R.ATTITUDE | _R.LOCAL_ALT | _R.LOCAL_POSITION | _R.PREVENT_ARMING,
    NavState.AUTO_FOLLOW_TARGET: _R.ATTITUDE | _R.LOCAL_POSITION | _R.LOCAL_ALT | _R.PREVENT_ARMING,
    NavState.AUTO_PRECLAND: _R.ATTITUDE | _R.LOCAL_POSITION | _R.LOCAL_ALT | _R.PREVENT_ARMING,
    NavState.ORBIT: _R.ATTITUDE | _R.LOCAL_POSITION | _R.LOCAL_ALT | _R.PREVENT_ARMING,
}


class MavState(enum.IntEnum):
    """HEARTBEAT.system_status values PX4 reports."""

    UNINIT = 0
    STANDBY = 3
    ACTIVE = 4
    CRITICAL = 5
    FLIGHT_TERMINATION = 7


#: mode_util::nav_state_names (src/lib/modes/ui.hpp), as Commander's texts name the modes.
NAMES = {NavState.MANUAL: "Manual", NavState.ALTCTL: "Altitude", NavState.POSCTL: "Position",
         NavState.AUTO_MISSION: "Mission", NavState.AUTO_LOITER: "Hold", NavState.AUTO_RTL: "Return",
         NavState.POSITION_SLOW: "Position Slow", NavState.ACRO: "Acro", NavState.DESCEND: "Descend",
         NavState.TERMINATION: "Termination", NavState.OFFBOARD: "Offboard", NavState.STAB: "Stabilized",
         NavState.AUTO_TAKEOFF: "Takeoff", NavState.AUTO_LAND: "Land",
         NavState.AUTO_FOLLOW_TARGET: "Follow Target", NavState.AUTO_PRECLAND: "Precision Landing",
         NavState.ORBIT: "Orbit"}
