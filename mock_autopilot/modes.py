"""Flight modes, vehicle states and protocol constants as ArduCopter numbers them."""

from __future__ import annotations

import enum


class CopterMode(enum.IntEnum):
    """ArduCopter custom_mode numbers (ArduCopter/mode.h, Mode::Number)."""

    STABILIZE = 0
    ACRO = 1
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    CIRCLE = 7
    LAND = 9
    DRIFT = 11
    SPORT = 13
    FLIP = 14
    AUTOTUNE = 15
    POSHOLD = 16
    BRAKE = 17
    THROW = 18
    AVOID_ADSB = 19
    GUIDED_NOGPS = 20
    SMART_RTL = 21
    FOLLOW = 23
    ZIGZAG = 24
    SYSTEMID = 25
    AUTO_RTL = 27

    @classmethod
    def parse(cls, value: float) -> "CopterMode | None":
        """The mode for a custom_mode number, or None when ArduCopter has no such mode."""
        try:
            return cls(int(value))
        except (ValueError, OverflowError, TypeError):
            return None

    @property
    def ardupilot_name(self) -> str:
        """Mode::name() in ArduCopter's texts ("AUTO", "SMARTRTL", "AUTO RTL", ...)."""
        return {"SMART_RTL": "SMARTRTL", "AUTO_RTL": "AUTO RTL"}.get(self.name, self.name)


#: Modes whose HEARTBEAT carries MAV_MODE_FLAG_GUIDED_ENABLED (Mode::is_autopilot()).
AUTOPILOT_MODES = frozenset({CopterMode.AUTO, CopterMode.GUIDED, CopterMode.RTL, CopterMode.CIRCLE,
                             CopterMode.LAND, CopterMode.AVOID_ADSB, CopterMode.GUIDED_NOGPS,
                             CopterMode.SMART_RTL, CopterMode.FOLLOW, CopterMode.AUTO_RTL})

#: Modes that refuse arming ("Arm: <MODE> mode not armable"), Mode::allows_arming() false.
NOT_ARMABLE_MODES = frozenset({CopterMode.AUTO, CopterMode.RTL, CopterMode.CIRCLE,
                               CopterMode.LAND, CopterMode.AVOID_ADSB, CopterMode.SMART_RTL,
                               CopterMode.FOLLOW, CopterMode.AUTO_RTL, CopterMode.BRAKE})

#: Modes that need a position estimate to arm or to be entered armed (Mode::requires_GPS()).
POSITION_MODES = frozenset({CopterMode.AUTO, CopterMode.GUIDED, CopterMode.LOITER,
                            CopterMode.RTL, CopterMode.CIRCLE, CopterMode.POSHOLD,
                            CopterMode.BRAKE, CopterMode.SMART_RTL, CopterMode.FOLLOW,
                            CopterMode.ZIGZAG, CopterMode.AUTO_RTL, CopterMode.AVOID_ADSB,
                            CopterMode.DRIFT, CopterMode.THROW})

#: Modes supporting NAV_TAKEOFF from the ground (Mode::has_user_takeoff()).
TAKEOFF_MODES = frozenset({CopterMode.GUIDED, CopterMode.LOITER, CopterMode.ALT_HOLD,
                           CopterMode.POSHOLD, CopterMode.SPORT})


class MavState(enum.IntEnum):
    """MAV_STATE values used in HEARTBEAT.system_status."""

    BOOT = 1
    STANDBY = 3
    ACTIVE = 4
    CRITICAL = 5


class MavResult(enum.IntEnum):
    """MAV_RESULT values of COMMAND_ACK."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


class Severity(enum.IntEnum):
    """MAV_SEVERITY of STATUSTEXT."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE of EXTENDED_SYS_STATE."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class GuidedSubmode(enum.Enum):
    """What GUIDED is doing (ModeGuided::SubMode)."""

    TAKEOFF = "takeoff"
    POS = "pos"
    VEL = "vel"
    POSVEL = "posvel"
    ACCEL = "accel"
    STOP = "stop"


class RtlPhase(enum.Enum):
    """RTL state machine (ModeRTL::SubMode)."""

    CLIMB = "climb"
    RETURN = "return"
    LOITER = "loiter"
    DESCEND = "descend"
    LAND = "land"
