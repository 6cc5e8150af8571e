"""The firmware profiles, picked from the autopilot's HEARTBEAT.

``autopilot`` 12 (MAV_AUTOPILOT_PX4) is flown with :mod:`.profile_px4`; anything else with
:mod:`.profile_ardupilot`, as before PX4 was known.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.sitl.vehicle.firmware import Profile
from bridge.sitl.vehicle.profile_ardupilot import ARDUPILOT
from bridge.sitl.vehicle.profile_px4 import PX4

#: The profile of each firmware name (``sitl.firmware``).
BY_NAME: dict[str, Profile] = {"ardupilot": ARDUPILOT, "px4": PX4}


def profile_for(autopilot: int) -> Profile:
    """The profile of a HEARTBEAT's ``autopilot`` (MAV_AUTOPILOT)."""
    return PX4 if autopilot == mavlink.MAV_AUTOPILOT_PX4 else ARDUPILOT
