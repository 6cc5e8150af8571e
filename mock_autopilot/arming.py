"""AP_Arming / AP_Arming_Copter: pre-arm checks, arming, disarming, auto-disarm.

Mixed into :class:`mock_autopilot.vehicle.Vehicle`.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot.modes import NOT_ARMABLE_MODES, POSITION_MODES, CopterMode, Severity

M = mavlink2
MAGIC_FORCE_ARM = 2989.0
MAGIC_FORCE_DISARM = 21196.0
#: AP_Arming: failing pre-arm checks are shown every PREARM_DISPLAY_PERIOD (30 s), or 4 s
#: after they start failing again (report_immediately).
PREARM_DISPLAY_US = 30_000_000
PREARM_REPORT_US = 4_000_000
#: The sensors' pre-arm failures (INS checks) that ARMING_CHECK 0 skips; the rest are mandatory.
_SENSOR_CHECKS = frozenset({"Accels inconsistent", "Gyros inconsistent"})


class Arming:
    """Arming state changes and the checks in front of them."""

    def prearm_failures(self, mode: CopterMode | None = None, mandatory_only: bool | None = None) -> list[str]:
        """Failing pre-arm checks for ``mode`` (default: the current one), worded as
        ArduCopter's, in its order; empty when arming would pass.

        ``mandatory_only`` (default: ARMING_CHECK is 0): only the checks ArduCopter runs whatever
        ARMING_CHECK says (AP_Arming_Copter::mandatory_checks: initialised, AHRS, and a position
        estimate in a mode that needs one); the sensors' checks (INS) are skipped (measured).
        """
        mode = self.mode if mode is None else mode
        if mandatory_only is None:
            mandatory_only = int(self.params["ARMING_CHECK"]) == 0
        if not self.booted:
            return ["System not initialised"]
        failures: list[str] = []
        times = self.boot_times()
        if self.uptime_us < round(times.arm_s * 1e6):  # the sensors are still settling
            since_ready = self.uptime_us * 1e-6 - times.ready_s
            for end_s, texts in self.boot.settling_checks:
                if end_s is None or since_ready < end_s:
                    failures = list(texts)
                    break
            if mandatory_only:
                failures = [f for f in failures if f not in _SENSOR_CHECKS]
            elif not failures:  # a profile that lists no settling texts
                failures = ["Need Position Estimate"]
        if not failures and mode in POSITION_MODES and not self.ekf_ok:
            failures = ["Need Position Estimate"]
        return failures

    def arm(self, force: bool = False) -> bool:
        if self.mode in NOT_ARMABLE_MODES:
            self.text(Severity.CRITICAL, f"Arm: {self.mode.ardupilot_name} mode not armable")
            return False
        # AP_Arming::arm: ``(forced and mandatory_checks()) or pre_arm_checks()``, so a forced arm
        # still needs the mandatory checks, and when they fail every failure is shown (measured on
        # ArduCopter 4.7: the mandatory ones, then all); ARMING_CHECK 0 runs the mandatory ones only
        failures = self.prearm_failures(mandatory_only=True) if force else self.prearm_failures()
        if failures:
            for failure in failures + (self.prearm_failures() if force else []):
                self.text(Severity.CRITICAL, f"Arm: {failure}")
            return False
        if not force and int(self.params["ARMING_CHECK"]) == 0:
            self.text(Severity.WARNING, "Warning: Arming Checks Disabled")
        self.armed = True
        self.land_complete = True
        self.landed_since_us = self.now_us
        self.touchdown_us = None
        if self.home_set and not self.home_locked:
            # ArduCopter moves home to the arming position (unless a GCS set and locked it) and
            # re-sends home and origin.
            self.home_ned_m = self._pos().copy()
            self.home_ned_m[2] = min(self.home_ned_m[2], 0.0)
            self._send_home_and_origin()
        self.hold_ned_m = self._pos().copy()
        self.text(Severity.INFO, "Arming motors")
        return True

    def disarm(self, force: bool = False) -> bool:
        if not self.armed:
            return True
        if not force and not self.land_complete:
            return False
        self.armed = False
        self.takeoff_climb_us = None
        self.text(Severity.INFO, "Disarming motors")
        return True

    def _send_home_and_origin(self) -> None:
        """AP_AHRS::set_home: GPS_GLOBAL_ORIGIN and HOME_POSITION on every channel (in the
        order measured on SITL)."""
        for mid in (M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, M.MAVLINK_MSG_ID_HOME_POSITION):
            self.broadcast(lambda p, mid=mid: self.build(mid, p) or b"")

    def _show_prearm_failures(self) -> None:
        """AP_Arming::update: "PreArm: ..." every 30 s while disarmed and failing, or 4 s
        after the checks start failing again."""
        if self.armed or not self.booted:  # (ARMING_CHECK 0 shows the mandatory ones: measured)
            return
        failures = self.prearm_failures()
        if failures and self.prearm_passed:
            self.prearm_report_now = True
        self.prearm_passed = not failures
        since = self.uptime_us - self.prearm_shown_us
        if not ((self.prearm_report_now and since > PREARM_REPORT_US)
                or since > PREARM_DISPLAY_US):
            return
        self.prearm_report_now = False
        self.prearm_shown_us = self.uptime_us
        for failure in failures:
            self.text(Severity.CRITICAL, f"PreArm: {failure}")

    def _auto_disarm(self) -> None:
        delay = self.params["DISARM_DELAY"]
        if not self.armed or delay <= 0 or not self.land_complete:
            self.landed_since_us = self.now_us
            return
        if self.takeoff_climb_us is not None:
            self.landed_since_us = self.now_us
            return
        if self.now_us - self.landed_since_us >= delay * 1e6:
            self.disarm(force=True)
