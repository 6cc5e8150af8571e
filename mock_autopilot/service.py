"""Bench commands: PREFLIGHT_CALIBRATION, MOTOR_TEST, DO_FLIGHTTERMINATION, PREFLIGHT_REBOOT_SHUTDOWN.

Mixed into :class:`mock_autopilot.vehicle.Vehicle`. What ArduCopter 4.7 SITL answers, measured with
one probe script run against it and the mock (2026-12-22), and read in
``GCS_MAVLINK::handle_command_preflight_calibration``, ``ArduCopter/motor_test.cpp`` and
``GCS_MAVLINK_Copter::handle_flight_termination``:

* PREFLIGHT_CALIBRATION armed: FAILED, "Disarm to allow calibration". Disarmed: gyro (param1 1) and
  simple accel (param5 4) ACCEPTED after SITL's main loop blocks (its "Initialising ArduPilot"
  keep-alive text comes first); baro (param3 1) ACCEPTED with "Updating barometer calibration",
  "Barometer calibration complete"; board level (param5 2) TEMPORARILY_REJECTED; nothing asked:
  UNSUPPORTED. The mock does not block (the ACK comes at once) and calibrates nothing.
* MOTOR_TEST: not landed: FAILED, "Motor Test: vehicle not landed"; else ACCEPTED, "starting motor
  test", the vehicle reports armed, the motor in test order spins at the throttle asked (percent
  of MOT_PWM_MIN..MAX, or a PWM) for the timeout (at most 600 s; ``param5`` motors one after the
  other), then "finished motor test" and disarmed. Test order is the frame's (FRAME_TYPE 1 X:
  motors 1, 4, 2, 3; 0 PLUS: 3, 1, 4, 2; SITL's copter.parm sets PLUS).
* DO_FLIGHTTERMINATION: param1 > 0.5 disarms at once, in the air too (it falls), ACCEPTED;
  otherwise FAILED.
* PREFLIGHT_REBOOT_SHUTDOWN armed (without the force value 20190226 in param4): FAILED. Disarmed
  ArduCopter reboots; the mock does not restart: UNSUPPORTED.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot.dispatch import COMMANDS
from mock_autopilot.modes import MavResult, Severity

M = mavlink2
#: ArduCopter's MOTOR_TEST_TIMEOUT_SEC.
MOTOR_TEST_MAX_S = 600.0
#: AP_MotorsMatrix test order -> output (1-based), by FRAME_TYPE (quad).
_TEST_ORDER = {1: (1, 4, 2, 3), 0: (3, 1, 4, 2)}
_REBOOT_FORCE = 20190226.0


class ServiceCommands:
    """The bench commands above; the motor test's state lives here."""

    def _service_init(self) -> None:
        self.motor_test: tuple[int, int, int, int] | None = None  # (first seq, count, pwm, end us)
        self._motor_test_start_us = 0
        self._motor_test_step_us = 0

    # ---- motor test ----

    def motor_test_outputs(self) -> list[int] | None:
        """SERVO_OUTPUT_RAW's four motor outputs while a motor test runs, else None."""
        if self.motor_test is None:
            return None
        seq, count, pwm, _ = self.motor_test
        k = min((self.now_us - self._motor_test_start_us) // max(self._motor_test_step_us, 1), count - 1)
        order = _TEST_ORDER.get(int(self.params.get("FRAME_TYPE", 1)), _TEST_ORDER[1])
        out = [int(self.params.get("MOT_PWM_MIN", 1000))] * 4
        index = seq - 1 + int(k)
        if 0 <= index < 4:
            out[order[index] - 1] = pwm
        return out

    def _motor_test_tick(self) -> None:
        if self.motor_test is not None and self.now_us >= self.motor_test[3]:
            self.motor_test = None
            self.text(Severity.INFO, "finished motor test")

    @COMMANDS(M.MAV_CMD_DO_MOTOR_TEST)
    def _cmd_motor_test(self, p, ch, post) -> MavResult:
        if not self.land_complete:
            self.text(Severity.CRITICAL, "Motor Test: vehicle not landed")
            return MavResult.FAILED
        if not all(math.isfinite(x) for x in p[:5]):
            return MavResult.FAILED
        seq, kind, value, timeout_s, count = int(p[0]), int(p[1]), float(p[2]), float(p[3]), max(int(p[4]), 1)
        low, high = int(self.params.get("MOT_PWM_MIN", 1000)), int(self.params.get("MOT_PWM_MAX", 2000))
        if kind == 1:  # PWM
            pwm = int(value)
        elif kind == 2:  # pilot's throttle passes through
            pwm = int(self.rc.pwm(3, self.params, self.now_us))
        else:  # percent (and compass calibration's)
            pwm = int(low + (high - low) * min(max(value, 0.0), 100.0) * 0.01)
        step_us = int(min(max(timeout_s, 0.0), MOTOR_TEST_MAX_S) * 1e6)
        if self.motor_test is None:
            self.text(Severity.INFO, "starting motor test")  # (armed shows in the next 1 Hz HEARTBEAT)
        self._motor_test_start_us, self._motor_test_step_us = self.now_us, step_us
        self.motor_test = (seq, count, pwm, self.now_us + step_us * count)
        return MavResult.ACCEPTED

    # ---- calibration, termination, reboot ----

    @COMMANDS(M.MAV_CMD_PREFLIGHT_CALIBRATION)
    def _cmd_preflight_calibration(self, p, ch, post) -> MavResult:
        if self.armed or self.motor_test is not None:
            self.text(Severity.NOTICE, "Disarm to allow calibration")
            return MavResult.FAILED
        if p[0] == 1.0 or p[4] == 4.0:  # gyro, simple accel: SITL's loop blocks, its keep-alive text
            self.text(Severity.INFO, "Initialising ArduPilot", at_once=True)  # before the ACK (measured)
            return MavResult.ACCEPTED
        if p[2] == 1.0:
            self.text(Severity.INFO, "Updating barometer calibration")
            self.text(Severity.INFO, "Barometer calibration complete")
            return MavResult.ACCEPTED
        if p[4] == 2.0:
            return MavResult.TEMPORARILY_REJECTED  # board level (measured on SITL)
        return MavResult.UNSUPPORTED

    @COMMANDS(M.MAV_CMD_DO_FLIGHTTERMINATION)
    def _cmd_flight_termination(self, p, ch, post) -> MavResult:
        if not p[0] > 0.5:
            return MavResult.FAILED
        self.disarm(force=True)  # AP_Arming::Method::TERMINATION: in the air it falls
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN)
    def _cmd_reboot(self, p, ch, post) -> MavResult:
        if self.armed and p[3] != _REBOOT_FORCE:
            return MavResult.FAILED
        return MavResult.UNSUPPORTED  # (the mock does not restart)
