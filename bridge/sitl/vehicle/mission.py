"""Mission: what a UAV of an operation does besides flying its planner's setpoints (issue 22).

A spare waits at the base armed-ready on the ground (start-up stops short of the way up:
:attr:`Mission.stand_by`); a UAV relieved flies home on velocity setpoints (the engine streams
them, :mod:`.offboard`) and lands with :meth:`~.action.Action.land` (the firmware's LAND, awaited to
the disarm after touchdown); on the ground its pack is swapped (:meth:`Mission.swap_battery`, the
profile's way: ArduPilot's MAV_CMD_BATTERY_RESET to 100 %, as a ground crew tells its battery
monitor after a swap; PX4 SITL's simulated pack is full again as soon as it is disarmed, and the
swap waits for a BATTERY_STATUS that says so); called out again it goes up the firmware's way
(:meth:`Mission.fly_out`: the profile's :meth:`~.firmware.Profile.fly_up`, GUIDED/arm/takeoff on
ArduPilot, arm/takeoff/OFFBOARD on PX4).

What the UAV knows of its battery is its own autopilot's BATTERY_STATUS (:mod:`.telemetry`):
consumed mAh since boot or the last reset on ArduPilot; on PX4 its state of charge (``remaining``
of its battery library, what its own failsafe reads; SITL's pack has no current sensor, and PX4
reports 0 mAh consumed there), against the pack capacity it is configured with.
An operation's own parameters (PX4's battery simulator) are set with PARAM_SET at start-up
(:meth:`Mission.set_params`), each awaited to its PARAM_VALUE echo.
"""

from __future__ import annotations

from typing import Iterator

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.sitl.vehicle.errors import LinkTimeout, VehicleError

#: a pack the autopilot refills itself counts as swapped from this state of charge (%): PX4's
#: estimate follows the volts through a 1 s filter
FULL_PCT = 95.0
#: a PARAM_SET is sent at most this often within the command timeout (a lost one over UDP)
PARAM_SENDS = 3


class Mission:
    """The operation part of :class:`~bridge.sitl.vehicle.client.VehicleClient`."""

    def _init_mission(self) -> None:
        #: start-up ends once the vehicle is ready to arm, on the ground (a spare at the base)
        self.stand_by = False

    def remaining_mah(self, capacity_mah: float) -> float:
        """What is left of a ``capacity_mah`` pack by the autopilot's own count (mAh), as its profile
        reads BATTERY_STATUS (consumed mAh, or the state of charge); full until it reports."""
        if self.profile.battery_by_charge:
            pct = self.battery_remaining_pct
            return capacity_mah if pct is None else capacity_mah * pct / 100.0
        used = self.battery_consumed_mah
        return capacity_mah if used is None else capacity_mah - used

    def swap_battery(self) -> Iterator[None]:
        """A fresh pack, the firmware's way (its profile's ``swap_battery``), awaited."""
        yield from self.profile.swap_battery(self)

    def reset_battery_monitor(self) -> Iterator[None]:
        """MAV_CMD_BATTERY_RESET (battery mask 1, 100 %), awaited (ArduPilot's ``reset_remaining``:
        consumed mAh from 0 again), then a BATTERY_STATUS that shows it."""
        yield from self.command(mavlink.MAV_CMD_BATTERY_RESET, 1, 100)
        self.battery_consumed_mah = None
        yield from self._wait(lambda: self.battery_consumed_mah is not None, self.cfg.command_timeout_s + 2.0,
                              "BATTERY_STATUS after the battery reset")

    def wait_battery_full(self, pct: float = FULL_PCT) -> Iterator[None]:
        """Until a BATTERY_STATUS says at least ``pct`` % (a pack the autopilot refills itself)."""
        self.battery_remaining_pct = None
        yield from self._wait(lambda: (self.battery_remaining_pct or 0.0) >= pct, self.cfg.command_timeout_s + 5.0,
                              f"BATTERY_STATUS of a full pack (>= {pct:g} %)")

    def set_params(self) -> Iterator[None]:
        """This firmware's entries of ``cfg.params`` set with PARAM_SET (REAL32), each awaited to its
        PARAM_VALUE echo and sent again (at most :data:`PARAM_SENDS` times) while none comes."""
        for firmware, name, value in self.cfg.params:
            if firmware != self.profile.name:
                continue
            self.param_values.pop(name, None)
            for attempt in range(PARAM_SENDS):
                self.link.send(mavlink.MAVLink_param_set_message(self.target_system, 1, name.encode(), float(value),
                                                                 mavlink.MAV_PARAM_TYPE_REAL32))
                try:
                    yield from self._wait(lambda n=name: n in self.param_values, self.cfg.command_timeout_s / PARAM_SENDS,
                                          f"PARAM_VALUE {name}")
                    break
                except LinkTimeout:
                    if attempt == PARAM_SENDS - 1:
                        raise
            got = self.param_values[name]
            if abs(got - float(value)) > 1e-3 * max(1.0, abs(float(value))):
                raise VehicleError(f"PARAM_SET {name} {value:g}: the autopilot kept {got:g}")

    def fly_out(self) -> Iterator[None]:
        """From the ground to the mission mode at altitude, the firmware's way (its profile's ``fly_up``)."""
        yield from self.profile.fly_up(self)
