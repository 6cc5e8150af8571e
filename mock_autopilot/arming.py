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


class Arming:
    """Arming state changes and the checks in front of them."""

    def prearm_failures(self, mode: CopterMode | None = None) -> list[str]:
        """Failing pre-arm checks for ``mode`` (default: the current one), worded as
        ArduCopter's, in its order; empty when arming would pass."""
        mode = self.mode if mode is None else mode
        if not self.booted:
            return ["System not initialised"]
        times = self.boot_times()
        t_s = self.uptime_us * 1e-6
        if self.uptime_us < round(times.arm_s * 1e6):
            since_ready = t_s - times.ready_s
            for end_s, texts in self.boot.settling_checks:
                if end_s is None or since_ready < end_s:
                    return list(texts)
            return ["Need Position Estimate"]
        if mode in POSITION_MODES and not self.ekf_ok:
            return ["Need Position Estimate"]
        return []

    def arm(self, force: bool = False) -> bool:
        if self.mode in NOT_ARMABLE_MODES:
            self.text(Severity.CRITICAL, "Arm: Mode not armable")
            return False
        if not force and int(self.params["ARMING_CHECK"]) != 0:
            failures = self.prearm_failures()
            for failure in failures:
                self.text(Severity.CRITICAL, f"Arm: {failure}")
            if failures:
                return False
        self.armed = True
        self.land_complete = True
        self.landed_since_us = self.now_us
        self.touchdown_us = None
        if self.home_set:
            # ArduCopter moves home to the arming position and re-sends home and origin.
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
        if self.armed or not self.booted or int(self.params["ARMING_CHECK"]) == 0:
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
