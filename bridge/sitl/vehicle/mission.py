"""Mission: what a UAV of an operation does besides flying its planner's setpoints (issue 22).

A spare waits at the base armed-ready on the ground (start-up stops short of the way up:
:attr:`Mission.stand_by`); a UAV relieved flies home on velocity setpoints (the engine streams
them, :mod:`.offboard`) and lands with :meth:`~.action.Action.land` (the firmware's LAND, awaited to
the disarm after touchdown); on the ground its pack is swapped (:meth:`Mission.swap_battery`:
MAV_CMD_BATTERY_RESET to 100 %, as a ground crew tells ArduPilot's battery monitor after a swap);
called out again it goes up the firmware's way (:meth:`Mission.fly_out`: the profile's
:meth:`~.firmware.Profile.fly_up`, GUIDED/arm/takeoff on ArduPilot, arm/takeoff/OFFBOARD on PX4).

What the UAV knows of its battery is its own autopilot's BATTERY_STATUS (consumed mAh since boot
or the last reset; :mod:`.telemetry`), against the pack capacity it is configured with.
"""

from __future__ import annotations

from typing import Iterator

from pymavlink.dialects.v20 import ardupilotmega as mavlink


class Mission:
    """The operation part of :class:`~bridge.sitl.vehicle.client.VehicleClient`."""

    def _init_mission(self) -> None:
        #: start-up ends once the vehicle is ready to arm, on the ground (a spare at the base)
        self.stand_by = False

    def remaining_mah(self, capacity_mah: float) -> float:
        """What is left of a ``capacity_mah`` pack by the autopilot's own count (mAh; full until it reports)."""
        used = self.battery_consumed_mah
        return capacity_mah if used is None else capacity_mah - used

    def swap_battery(self) -> Iterator[None]:
        """A fresh pack: MAV_CMD_BATTERY_RESET (battery mask 1, 100 %), awaited (ArduPilot's
        ``reset_remaining``: consumed mAh from 0 again), then a BATTERY_STATUS that shows it."""
        yield from self.command(mavlink.MAV_CMD_BATTERY_RESET, 1, 100)
        self.battery_consumed_mah = None
        yield from self._wait(lambda: self.battery_consumed_mah is not None, self.cfg.command_timeout_s + 2.0,
                              "BATTERY_STATUS after the battery reset")

    def fly_out(self) -> Iterator[None]:
        """From the ground to the mission mode at altitude, the firmware's way (its profile's ``fly_up``)."""
        yield from self.profile.fly_up(self)
