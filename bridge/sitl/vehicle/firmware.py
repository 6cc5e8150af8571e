"""What a firmware profile is: everything the vehicle client does differently per firmware, in one place each.

A profile (:mod:`.profiles` picks one from the HEARTBEAT) names the firmware's modes, says how a
vehicle on the ground gets into the mission mode (:meth:`Profile.fly_up`), which unasked streams
to silence and how often velocity setpoints must come.
"""

from __future__ import annotations

import enum
from typing import Iterator, Protocol


class FlightMode(enum.Enum):
    """What survnet asks a vehicle to do; each profile maps it to its firmware's mode."""

    MISSION = "mission"  # flown by velocity setpoints: ArduCopter GUIDED, PX4 OFFBOARD
    HOLD = "hold"  # hold position, can arm: ArduCopter LOITER, PX4 AUTO.LOITER
    LAND = "land"
    RTL = "rtl"


class Profile(Protocol):
    """One firmware's differences (see the module doc)."""

    name: str
    #: LOCAL_POSITION_NED is relative to the vehicle's own EKF origin (GPS_GLOBAL_ORIGIN), not the field's
    local_frame_own_origin: bool
    #: readiness waits for HOME_POSITION itself (not only an EKF origin)
    needs_home_position: bool
    #: velocity setpoints at least this often (Hz of the vehicle's clock), whatever sitl.setpoint_rate_hz
    min_setpoint_rate_hz: float
    #: message ids the firmware streams unasked that survnet never reads (stopped at start-up)
    streams_off: tuple[int, ...]
    #: the parameter holding the speed-up the SITL was started with (None: the firmware has none)
    speedup_param: str | None
    #: a level velocity setpoint keeps the height (False: survnet adds a height hold, offboard.py)
    velocity_holds_altitude: bool
    #: its pack is read from BATTERY_STATUS battery_remaining (%), not current_consumed (mAh)
    battery_by_charge: bool
    #: what the relief takes off that reading (% of the pack) for the reading's own error
    battery_margin_pct: float

    def custom_mode(self, mode: FlightMode) -> int:
        """The HEARTBEAT ``custom_mode`` of ``mode``."""

    def set_mode_params(self, mode: FlightMode) -> tuple[float, float, float]:
        """DO_SET_MODE param1..3 for ``mode``."""

    def mode_name(self, custom_mode: int | None) -> str:
        """A HEARTBEAT ``custom_mode`` by name (``GUIDED``, ``AUTO.LOITER``; the number if unknown)."""

    def is_mode(self, custom_mode: int | None, mode: FlightMode) -> bool:
        """The HEARTBEAT shows ``mode``."""

    def is_mission_mode(self, custom_mode: int | None) -> bool:
        """The HEARTBEAT shows the mission mode."""

    def fly_up(self, client) -> Iterator[None]:
        """From the ground (or anywhere short of the mission) to the mission mode at altitude
        (``client``: the :class:`~bridge.sitl.vehicle.client.VehicleClient`, which passes itself)."""

    def swap_battery(self, client) -> Iterator[None]:
        """A fresh pack on the ground, as this firmware's battery monitor learns of it."""

