"""ArduCopter's profile: GUIDED, its mode numbers, and the way up (docs/SITL.md, ArduCopter facts).

Up: GUIDED confirmed to *hold* (ArduCopter reads its flight-mode RC channel once after boot and
silently overrides a mode set earlier), arm (retried while "Arm: ..."), NAV_TAKEOFF and wait for
95 % of the altitude; a mode change during the climb is undone. Velocity setpoints in GUIDED need
no stream before the mode, and the vehicle holds position when they stop (GUID_TIMEOUT).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.sitl.vehicle.errors import LinkTimeout
from bridge.sitl.vehicle.firmware import FlightMode

# ArduCopter's custom_mode numbers: the one mode enum, the mock's (ArduCopter/mode.h, Mode::Number)
from mock_autopilot.modes import CopterMode

_MODES = {FlightMode.MISSION: CopterMode.GUIDED, FlightMode.HOLD: CopterMode.LOITER,
          FlightMode.LAND: CopterMode.LAND, FlightMode.RTL: CopterMode.RTL}


@dataclass(frozen=True)
class ArduPilotProfile:
    """ArduCopter 4.x (:class:`~bridge.sitl.vehicle.firmware.Profile`)."""

    name: str = "ardupilot"
    local_frame_own_origin: bool = False
    needs_home_position: bool = False  # NAV_TAKEOFF altitude given above it
    min_setpoint_rate_hz: float = 0.0
    streams_off: tuple[int, ...] = ()  # only HEARTBEAT comes unasked
    speedup_param: str | None = "SIM_SPEEDUP"  # SITL's --speedup (libraries/SITL/SITL.cpp)
    velocity_holds_altitude: bool = True  # GUIDED velocity control integrates its own position target
    battery_by_charge: bool = False  # AP_BattMonitor counts mAh (BATT_CAPACITY)
    battery_margin_pct: float = 0.0  # mAh as counted

    def custom_mode(self, mode: FlightMode) -> int:
        return int(_MODES[mode])

    def set_mode_params(self, mode: FlightMode) -> tuple[float, float, float]:
        return float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(int(_MODES[mode])), 0.0

    def mode_name(self, custom_mode: int | None) -> str:
        if custom_mode is None:
            return "unknown"
        try:
            return CopterMode(custom_mode).name
        except ValueError:
            return str(custom_mode)

    def is_mode(self, custom_mode: int | None, mode: FlightMode) -> bool:
        return custom_mode == int(_MODES[mode])

    def is_mission_mode(self, custom_mode: int | None) -> bool:
        return custom_mode == int(CopterMode.GUIDED)

    def fly_up(self, client) -> Iterator[None]:
        yield from client.hold_mode(FlightMode.MISSION)
        if not client.armed:
            yield from client.arm()
        if not client.in_mission_mode:
            yield from client.hold_mode(FlightMode.MISSION)
        yield from _takeoff(client)

    def swap_battery(self, client) -> Iterator[None]:
        """MAV_CMD_BATTERY_RESET: AP_BattMonitor counts its consumed mAh from 0 again."""
        yield from client.reset_battery_monitor()


def _takeoff(client) -> Iterator[None]:
    """NAV_TAKEOFF to the configured altitude; wait until 95% of it is reached.

    If someone switches the mode away during the climb, GUIDED is set again and the climb
    finished (NAV_TAKEOFF again on the ground, else an upward velocity setpoint).
    """
    alt = client.cfg.takeoff_altitude_m
    yield from client.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, alt)
    start = client.autopilot_now()
    while client.altitude_m < 0.95 * alt:
        if client.autopilot_now() - start > client.cfg.takeoff_timeout_s:
            raise LinkTimeout(f"altitude {alt:g} m", client.cfg.takeoff_timeout_s,
                              f"altitude {client.altitude_m:.2f} m; {client.state()}")
        if not client.in_mission_mode and client.heartbeat is not None:
            yield from client.hold_mode(FlightMode.MISSION)
            if not client.armed:
                yield from client.arm()
            if not client.altitude_m >= 0.5:
                yield from client.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, alt)
            else:
                client.send_velocity(np.array([0.0, 0.0, -1.0]))
        yield from client._step()


ARDUPILOT = ArduPilotProfile()
