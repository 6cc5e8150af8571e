"""Action: modes, arming and landing, each awaited and confirmed from the HEARTBEAT."""

from __future__ import annotations

from typing import Iterator

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.sitl.vehicle.errors import CommandRejected, LinkTimeout
from bridge.sitl.vehicle.firmware import FlightMode


class Action:
    """The action part of :class:`~bridge.sitl.vehicle.client.VehicleClient`."""

    def mode_label(self, mode: FlightMode) -> str:
        """The firmware's name of ``mode`` (GUIDED, OFFBOARD, AUTO.LAND, ...)."""
        return self.profile.mode_name(self.profile.custom_mode(mode))

    def set_mode(self, mode: FlightMode) -> Iterator[None]:
        """DO_SET_MODE (custom mode) and wait until the HEARTBEAT shows it."""
        yield from self.command(mavlink.MAV_CMD_DO_SET_MODE, *self.profile.set_mode_params(mode))
        yield from self._wait(lambda: self.profile.is_mode(self.mode, mode), self.cfg.command_timeout_s,
                              f"mode {self.mode_label(mode)}")

    def hold_mode(self, mode: FlightMode) -> Iterator[None]:
        """Set ``mode`` and confirm it holds for ``mode_hold_s`` (and two HEARTBEATs).

        ArduCopter reads its flight-mode RC channel shortly after boot and may silently override a
        mode set before that; PX4 leaves OFFBOARD when its setpoints stop. Whenever the HEARTBEAT
        shows another mode, DO_SET_MODE is sent again (up to ``mode_retries`` times).
        """
        label = self.mode_label(mode)
        for attempt in range(self.cfg.mode_retries + 1):
            yield from self.set_mode(mode)
            since, beats = self.autopilot_now(), self.n_heartbeats
            while self.profile.is_mode(self.mode, mode):
                if self.autopilot_now() - since >= self.cfg.mode_hold_s and self.n_heartbeats - beats >= 2:
                    return
                yield from self._step()
            self.statustext.append(f"survnet: mode {self.profile.mode_name(self.mode)} replaced {label} "
                                   f"(attempt {attempt + 1}); setting {label} again")
        raise LinkTimeout(f"mode {label} to hold for {self.cfg.mode_hold_s:g} s "
                          f"({self.cfg.mode_retries + 1} attempts)", self.cfg.command_timeout_s, self.state())

    def send_mode(self, mode: FlightMode) -> None:
        """DO_SET_MODE ``mode``, not awaited (the caller watches the HEARTBEAT, or cannot wait)."""
        self.send_command(mavlink.MAV_CMD_DO_SET_MODE, *self.profile.set_mode_params(mode))

    def arm(self) -> Iterator[None]:
        """Arm, retrying while the autopilot refuses (ArduPilot "Arm: ...", PX4's health checks for
        the first ~35 s) until ``arm_timeout_s``."""
        start = self.autopilot_now()
        while True:
            try:
                yield from self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                break
            except CommandRejected as exc:
                retry = exc.result in (mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)
                if not retry or self.autopilot_now() - start > self.cfg.arm_timeout_s:
                    raise
                yield from self._pause(1.0)
        yield from self._wait(lambda: self.armed, self.cfg.command_timeout_s, "armed HEARTBEAT")

    def disarm(self, force: bool = False) -> Iterator[None]:
        """Disarm and wait for the disarmed HEARTBEAT; ``force`` sends MAVLink's 21196, which both
        firmwares obey whatever their land detector says (only for a vehicle known to be on the ground)."""
        yield from self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196.0 if force else 0.0)
        yield from self._wait(lambda: not self.armed, self.cfg.command_timeout_s, "disarmed HEARTBEAT")

    def land(self) -> Iterator[None]:
        """Stop the setpoints, switch to the firmware's LAND and wait until disarmed (after touchdown)."""
        self.stop_setpoints()
        yield from self.set_mode(FlightMode.LAND)
        yield from self._wait(lambda: not self.armed, self.cfg.takeoff_timeout_s + 60.0, "disarm after landing",
                              last=lambda: f"altitude {self.altitude_m:.2f} m")
