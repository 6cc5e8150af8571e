"""PX4's profile: OFFBOARD, main/sub modes in ``custom_mode``, and PX4's way up (../shared/px4, docs/SITL.md).

Measured on PX4 v1.15.2 SIH: ``custom_mode`` carries a main mode in bits 16-23 and a sub mode in
bits 24-31; DO_SET_MODE takes them as param2/param3. ARM is refused (TEMPORARILY_REJECTED) for
the first 34-38 s while the health checks fail, and refused while the intended mode is OFFBOARD
without setpoints; so up is: AUTO.LOITER (armable), arm with retries, NAV_TAKEOFF to the altitude
(param7 AMSL: home + altitude; it holds in AUTO.LOITER within NAV_MC_ALT_RAD 0.8 m), then OFFBOARD
the way PX4 requires: setpoints streaming first, the switch retried while refused and confirmed
to hold. PX4 leaves OFFBOARD ~1 s after the last setpoint (COM_OF_LOSS_T; 0.5 x
PX4_SIM_SPEED_FACTOR when that is set), so setpoints come at least :attr:`min_setpoint_rate_hz`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.sitl.vehicle.errors import LinkTimeout
from bridge.sitl.vehicle.firmware import FlightMode

# PX4's main modes (px4_custom_mode.h) and AUTO's sub modes
MAIN_NAMES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED",
              8: "RATTITUDE", 9: "SIMPLE",
              # flight termination (its failure detector, CBRK_FLIGHTTERM unset), latched until reboot:
              # seen once on a cold SIH at load 4-8 before take-off, which then waited for AUTO.LOITER in vain
              10: "TERMINATION"}
AUTO_NAMES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND", 8: "FOLLOW_TARGET",
              9: "PRECLAND"}
_MAIN_SUB = {FlightMode.MISSION: (6, 0), FlightMode.HOLD: (4, 3), FlightMode.LAND: (4, 6), FlightMode.RTL: (4, 5)}
#: the takeoff is done this close to its altitude (m): PX4's NAV_MC_ALT_RAD 0.8 m, and its EKF's wander
TAKEOFF_MARGIN_M = 1.0
#: takeoffs tried before start-up fails; a takeoff still below LIFTED_M above where it started after
#: GROUNDED_S s of the vehicle's clock, or disarmed by PX4's land detector before it got there, did
#: not start (PX4 SIH leaves the ground within ~2 s of NAV_TAKEOFF). Measured from the altitude at
#: NAV_TAKEOFF, not from survnet's reference: on the ground that reads 0.3-0.6 m on a cold PX4
TAKEOFF_TRIES = 3
LIFTED_M = 1.5  # EKF2's height on the ground wanders +-0.7 m (measured; the mock's SIM_HGT_WANDER)
GROUNDED_S = 15.0
#: after a takeoff stuck on the ground: disarmed, this long (s of its clock) for the estimator to settle
SETTLE_S = 5.0


def split(custom_mode: int) -> tuple[int, int]:
    """(main, sub) of a PX4 HEARTBEAT ``custom_mode``."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


@dataclass(frozen=True)
class Px4Profile:
    """PX4 v1.15 (:class:`~bridge.sitl.vehicle.firmware.Profile`)."""

    name: str = "px4"
    local_frame_own_origin: bool = True  # EKF2's origin is where it booted
    needs_home_position: bool = True  # NAV_TAKEOFF altitude given above it
    min_setpoint_rate_hz: float = 5.0  # 0.2 s apart: 5x inside COM_OF_LOSS_T 1 s
    # ATTITUDE, ATTITUDE_QUATERNION, HIGHRES_IMU, ODOMETRY, ALTITUDE, ATTITUDE_TARGET, DISTANCE_SENSOR,
    # POSITION_TARGET_LOCAL_NED / _GLOBAL_INT, SERVO_OUTPUT_RAW, VFR_HUD, GPS_RAW_INT, SCALED_PRESSURE,
    # VIBRATION, BATTERY_STATUS, TIMESYNC, EXTENDED_SYS_STATE, ESTIMATOR_STATUS, MISSION_CURRENT:
    # streamed unasked on the offboard link, never read here
    streams_off: tuple[int, ...] = (30, 31, 105, 331, 141, 83, 132, 85, 87, 36, 74, 24, 29, 241, 147, 111, 245, 230, 42)
    speedup_param: str | None = None  # PX4_SIM_SPEED_FACTOR is an environment variable, no parameter
    velocity_holds_altitude: bool = False  # OFFBOARD velocity without a position: z uncontrolled, the height drifts
    battery_by_charge: bool = True  # SITL: no current sensor, 0 mAh consumed; its estimate is the charge
    # battery_remaining is roundf(%) (0.5), of volts filtered 1 s (0.4 % at a 4-minute pack), read
    # as it last arrived: 1 % landed a relief at 19 % against a 20 % reserve with real PX4 SIH on a
    # loaded machine (CI rehearsal, 2026-12-24)
    battery_margin_pct: float = 2.0

    def custom_mode(self, mode: FlightMode) -> int:
        main, sub = _MAIN_SUB[mode]
        return main << 16 | sub << 24

    def set_mode_params(self, mode: FlightMode) -> tuple[float, float, float]:
        main, sub = _MAIN_SUB[mode]
        return float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)

    def mode_name(self, custom_mode: int | None) -> str:
        if custom_mode is None:
            return "unknown"
        main, sub = split(custom_mode)
        if main == 4:
            return f"AUTO.{AUTO_NAMES.get(sub, sub)}"
        return MAIN_NAMES.get(main, str(custom_mode))

    def is_mode(self, custom_mode: int | None, mode: FlightMode) -> bool:
        if custom_mode is None:
            return False
        main, sub = split(custom_mode)
        want_main, want_sub = _MAIN_SUB[mode]
        return main == want_main and (main != 4 or sub == want_sub)

    def is_mission_mode(self, custom_mode: int | None) -> bool:
        return self.is_mode(custom_mode, FlightMode.MISSION)

    def swap_battery(self, client) -> Iterator[None]:
        """PX4 has no MAV_CMD_BATTERY_RESET (UNSUPPORTED); SITL's battery simulator refills its pack
        the moment it is disarmed (BatterySimulator::Run): the swap is a BATTERY_STATUS that says full."""
        yield from client.wait_battery_full()

    def fly_up(self, client) -> Iterator[None]:
        """Arm, take off and enter OFFBOARD; a takeoff that never leaves the ground is tried again.

        Real PX4 v1.15.2 SIH, cold, sometimes takes off from an estimate still drifting (arming
        was refused for "horizontal velocity unstable" just before): it logs "Takeoff detected" with
        its motors at 0 and then either "Landing detected" and disarms, or stays armed in
        AUTO.TAKEOFF on the ground for good, its takeoff setpoint 0.4 m up (ulog of a failed start,
        1 in 5-10 cold starts of 3-4 instances on 2 loaded cores). Disarmed (forced: its land
        detector says airborne) and left :data:`SETTLE_S` to settle, armed again and sent
        NAV_TAKEOFF again, it climbs.
        """
        alt = client.cfg.takeoff_altitude_m
        for attempt in range(1, TAKEOFF_TRIES + 1):
            if not client.armed:
                if not client.profile.is_mode(client.mode, FlightMode.HOLD):
                    yield from client.hold_mode(FlightMode.HOLD)  # OFFBOARD without setpoints refuses ARM
                yield from client.arm()
            if client.altitude_m >= alt - TAKEOFF_MARGIN_M:
                break
            ground_m = client.altitude_m
            try:
                yield from _takeoff(client, alt, ground_m)
                break
            except LinkTimeout as exc:
                if attempt == TAKEOFF_TRIES or client.altitude_m - ground_m > LIFTED_M:
                    raise
                client.notes.append(f"takeoff {attempt} did not leave the ground ({exc}): tried again")
                if client.armed:
                    yield from client.disarm(force=True)
                yield from client._pause(SETTLE_S)
        yield from client.enter_offboard()


def _takeoff(client, alt: float, ground_m: float) -> Iterator[None]:
    """NAV_TAKEOFF to ``alt`` m (param7 is AMSL), wait until within :data:`TAKEOFF_MARGIN_M`;
    ``ground_m`` is the altitude (m) it starts from.

    The target is ``alt`` above the reference survnet measures altitude from, not above PX4's
    latest home: that moved 1.6 m after the first HOME_POSITION in a cold start, so PX4 stopped its
    takeoff at 8.4 m of the 9 awaited (or, with the home moved further, took off to below itself
    and landed at once)."""
    amsl = client.altitude_reference_amsl_m + alt if client.home_amsl_m is not None else float("nan")
    yield from client.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"),
                              float("nan"), float("nan"), amsl)
    start = client.autopilot_now()
    while client.altitude_m < alt - TAKEOFF_MARGIN_M:
        if client.altitude_m - ground_m < LIFTED_M and client.autopilot_now() - start > GROUNDED_S:
            raise LinkTimeout(f"a climb of {LIFTED_M:g} m from {ground_m:.2f} m (NAV_TAKEOFF to {amsl:.1f} m AMSL)",
                              GROUNDED_S,
                              f"altitude {client.altitude_m:.2f} m; {client.state()}")
        if client.autopilot_now() - start > client.cfg.takeoff_timeout_s:
            raise LinkTimeout(f"altitude {alt - TAKEOFF_MARGIN_M:g} m (NAV_TAKEOFF to {amsl:.1f} m AMSL)",
                              client.cfg.takeoff_timeout_s, f"altitude {client.altitude_m:.2f} m; {client.state()}")
        if not client.armed:
            raise LinkTimeout(f"altitude {alt:g} m", client.cfg.takeoff_timeout_s,
                              f"disarmed during the takeoff; {client.state()}")
        yield from client._step()


PX4 = Px4Profile()
