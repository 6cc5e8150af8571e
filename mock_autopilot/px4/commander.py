"""PX4's commander: health checks, arming, the user's intended mode, failsafe fallbacks, the land
detector and the auto-disarm.

Mixed into :class:`mock_autopilot.px4.vehicle.Px4Vehicle`. Follows ``src/modules/commander`` at
PX4 v1.15.2 (upstream 4817c061): ``Commander::arm/disarm``, ``UserModeIntention::change`` (any
mode while disarmed; armed only a mode that can run), ``HealthAndArmingChecks`` (canArm /
canRun from the mode requirements and the failsafe flags), ``failsafe/framework.cpp`` (the
mode fallback when OFFBOARD loses its setpoints: COM_OBL_RC_ACT, then the chain of modes that can
run) and ``land_detector``.
"""

from __future__ import annotations

from dataclasses import dataclass

from mock_autopilot.modes import MavResult, Severity
from mock_autopilot.px4.boot import Px4BootTimes
from mock_autopilot.px4.modes import NAMES, REQUIREMENTS, MavState, NavState, Req

#: Vertical speed (m/s) and height (m) below which the land detector sees ground contact.
_GROUND_Z_VEL_M_S = 0.25   # LNDMC_Z_VEL_MAX
_GROUND_HEIGHT_M = 0.05

#: failsafe framework actions, in their order of severity (FailsafeBase::Action).
#: EKF2's vertical accuracy at rest on SIH (m): home moves with the estimate beyond twice it
HOME_EPV_M = 0.15
ACTIONS = ("none", "warn", "posctl", "altctl", "stab", "hold", "rtl", "land", "descend", "disarm",
           "terminate")
_ACTION_MODE = {"posctl": NavState.POSCTL, "altctl": NavState.ALTCTL, "stab": NavState.STAB,
                "hold": NavState.AUTO_LOITER, "rtl": NavState.AUTO_RTL, "land": NavState.AUTO_LAND,
                "descend": NavState.DESCEND, "terminate": NavState.TERMINATION}
#: COM_OBL_RC_ACT -> action (Failsafe::fromOffboardLossActParam).
_OFFBOARD_LOSS_ACTION = {0: "posctl", 1: "altctl", 2: "stab", 3: "rtl", 4: "land", 5: "hold",
                         6: "terminate", 7: "disarm"}


@dataclass
class Px4Health:
    """The failsafe flags the mock computes (failsafe_flags_s, the parts that change here)."""

    attitude_invalid: bool = True
    local_position_invalid: bool = True
    global_position_invalid: bool = True
    local_altitude_invalid: bool = True
    home_position_invalid: bool = True
    offboard_control_signal_lost: bool = True
    manual_control_signal_lost: bool = True     # no RC or joystick in SITL
    auto_mission_missing: bool = True           # the PX4 profile stores no missions
    checks_pass: bool = False                   # the arming checks of SIH's sensors and estimator

    def failing(self) -> Req:
        """The requirements a mode may have that are not met now."""
        r = Req.NONE
        for flag, req in ((self.attitude_invalid, Req.ATTITUDE),
                          (self.local_position_invalid, Req.LOCAL_POSITION | Req.LOCAL_POSITION_RELAXED),
                          (self.global_position_invalid, Req.GLOBAL_POSITION),
                          (self.local_altitude_invalid, Req.LOCAL_ALT),
                          (self.home_position_invalid, Req.HOME_POSITION),
                          (self.offboard_control_signal_lost, Req.OFFBOARD_SIGNAL),
                          (self.auto_mission_missing, Req.MISSION),
                          (self.manual_control_signal_lost, Req.MANUAL_CONTROL)):
            if flag:
                r |= req
        return r


class Commander:
    """Arming, modes and failsafes of the PX4 profile (state on the vehicle)."""

    # ---- health -------------------------------------------------------------------------

    def boot_times(self) -> Px4BootTimes:
        return Px4BootTimes.from_params(self.params)

    def _update_health(self) -> None:
        """The checks that run every 100 ms in Commander (boot timeline, offboard recency)."""
        t = self.boot_times()
        up_s = self.uptime_us * 1e-6
        h = self.health
        h.local_altitude_invalid = up_s < t.mavlink_s
        h.attitude_invalid = h.local_position_invalid = h.global_position_invalid = up_s < t.position_s
        h.checks_pass = up_s >= t.arm_s
        if up_s >= t.home_s and not self.home_set and int(self.params["COM_HOME_EN"]):
            self._set_home()          # (SIH: home comes long before EKF2 fuses GPS, measured)
        elif self.home_set and not self.armed and self.landed and int(self.params["COM_HOME_EN"]):
            # HomePosition::update, disarmed and landed: home set again once the estimate has moved
            # more than 2 x epv from it (the height wander moved it every few seconds, measured)
            if abs(self.height_wander.at(self.now_us)[0] - self.home_err_m) > 2.0 * HOME_EPV_M:
                self._set_home()
        h.home_position_invalid = not self.home_set
        # OffboardChecks: a setpoint with a position, velocity or acceleration within COM_OF_LOSS_T
        # (a position setpoint also needs a valid local position)
        last = self.offboard.last_us
        recent = last is not None and self.now_us < last + self.params["COM_OF_LOSS_T"] * 1e6
        h.offboard_control_signal_lost = not (recent and not (self.offboard.position and h.local_position_invalid))

    def can_run(self, nav: NavState, manual_control_counts: bool = True) -> bool:
        """HealthAndArmingChecks::canRun (with manual control, as a mode change checks it) or,
        ``manual_control_counts`` False, FailsafeBase::modeCanRun (the failsafe's own test)."""
        missing = REQUIREMENTS.get(nav, Req.NONE) & self.health.failing()
        if not manual_control_counts:
            missing &= ~Req.MANUAL_CONTROL
        return not missing

    def can_arm(self, nav: NavState | None = None) -> bool:
        """canArm(nav): the checks pass, the mode does not prevent arming and can run."""
        nav = self.nav_state if nav is None else nav
        reqs = REQUIREMENTS.get(nav, Req.NONE)
        return self.health.checks_pass and not reqs & Req.PREVENT_ARMING and self.can_run(nav)

    # ---- arming ------------------------------------------------------------------------

    def arm(self) -> MavResult:
        """Commander::arm for a command (preflight checks run): TEMPORARILY_REJECTED when the
        health checks fail for the current mode ("Arming denied: Resolve system health failures
        first"), else armed (home set to here)."""
        if self.armed:
            return MavResult.ACCEPTED
        if not self.can_arm():
            self.text(Severity.CRITICAL, "Arming denied: Resolve system health failures first\t")
            return MavResult.TEMPORARILY_REJECTED
        self.armed = True
        self.armed_us = self.now_us
        self.taken_off = False
        self.text(Severity.INFO, "Armed by external command\t")
        if int(self.params["COM_HOME_EN"]) and not self.health.global_position_invalid:
            self._set_home()
        self._status_changed()
        return MavResult.ACCEPTED

    def disarm(self, forced: bool = False, reason: str = "external command") -> MavResult:
        """Commander::disarm: refused in the air unless forced ("Disarming denied: not landed")."""
        if not self.armed:
            return MavResult.ACCEPTED
        if not forced and not self.landed:
            self.text(Severity.CRITICAL, "Disarming denied: not landed\t")
            return MavResult.TEMPORARILY_REJECTED
        self.armed = False
        self.armed_us = None
        self.taken_off = False
        self.failsafe_action = "none"
        self.user_intended = self.nav_after_disarm   # UserModeIntention::onDisarm
        self.text(Severity.INFO, f"Disarmed by {reason}\t")
        self._status_changed()
        return MavResult.ACCEPTED

    # ---- modes -------------------------------------------------------------------------

    def change_mode(self, nav: NavState, report: bool = False) -> bool:
        """UserModeIntention::change: any mode while disarmed; armed, only one that can run.
        ``report``: a refusal says so (Commander::printRejectMode, at most once a second)."""
        if self.armed and not self.can_run(nav):
            if report and self.now_us - self.reject_shown_us > 1_000_000:
                self.reject_shown_us = self.now_us
                self.text(Severity.CRITICAL, f"Switching to {NAMES.get(nav, nav.name)} is currently not available\t")
            return False
        self.user_intended = nav
        self.had_mode_change = True            # UserModeIntention::_had_mode_change (same mode too)
        if not REQUIREMENTS.get(nav, Req.NONE) & Req.PREVENT_ARMING:
            self.nav_after_disarm = nav
        self._resolve_nav_state()
        return True

    def _resolve_nav_state(self) -> None:
        """The nav state from the intended mode and the failsafe framework's selected action."""
        action = self._select_action() if self.armed else "none"
        action, note = self._battery_failsafe(action, ACTIONS)   # (mock_autopilot.px4.battery)
        if note is not None:
            self.text(Severity.CRITICAL, note)     # FailsafeBase::notifyUser: mavlink_log_critical
        elif ACTIONS.index(action) > 1 >= ACTIONS.index(self.failsafe_action):
            self.text(Severity.WARNING, "Failsafe activated\t")      # FailsafeBase::notifyUser
        self.failsafe_action = action
        nav = _ACTION_MODE.get(action, self.user_intended)
        if action == "disarm":
            self.disarm(forced=True, reason="failsafe")
            return
        if nav != self.nav_state:
            self._enter_nav_state(nav)
            self._status_changed()

    def _select_action(self) -> str:
        """Failsafe::checkModeFallback, then FailsafeBase::getSelectedAction's chain of modes."""
        intended = self.user_intended
        action = "none"
        if self.health.offboard_control_signal_lost and REQUIREMENTS.get(intended, Req.NONE) & Req.OFFBOARD_SIGNAL:
            action = _OFFBOARD_LOSS_ACTION.get(int(self.params["COM_OBL_RC_ACT"]), "posctl")
            if action == "disarm":
                return action
            intended = _ACTION_MODE[action]
        if not self.can_run(intended, manual_control_counts=False):
            action = "rtl"
        if action in ("none", "disarm"):
            return action
        return self._fallback_chain(action)

    def _fallback_chain(self, action: str) -> str:
        """getSelectedAction's chain: each action falls through to the next one whose mode can run."""
        for candidate in ACTIONS[ACTIONS.index(action):ACTIONS.index("descend") + 1]:
            if self.can_run(_ACTION_MODE[candidate], manual_control_counts=False):
                return candidate
        return "terminate"

    def _status_changed(self) -> None:
        """vehicle_status changed: the next HEARTBEAT (and streams) show it; nothing is sent at once
        (PX4 has no extra HEARTBEAT on a mode change)."""
        self.status_changed_us = self.now_us

    # ---- land detector and auto-disarm -------------------------------------------------

    def _land_detector(self) -> None:
        """MulticopterLandDetector: ground contact, maybe landed and landed, each held for a third
        of LNDMC_TRIG_TIME; airborne at once when off the ground and climbing."""
        st = self._state()
        z = float(st.position_ned_m[self.index, 2])
        vz = float(st.velocity_ned_m_s[self.index, 2])
        on_ground = z >= -_GROUND_HEIGHT_M and abs(vz) < _GROUND_Z_VEL_M_S
        if not self.armed:
            self.landed, self.ground_since_us = True, None
            return
        ramping = self.climb is not None and self.nav_state == NavState.AUTO_TAKEOFF and \
            self.now_us >= self.takeoff_detect_us()
        if not on_ground or ramping:
            # (a takeoff's thrust ramp counts as airborne: measured, "Takeoff detected" about
            # 0.7 s after the spool-up, 2.3-2.7 s before the lift-off)
            self.ground_since_us = None
            if self.landed and (z < -_GROUND_HEIGHT_M or ramping):
                self.landed = False
                self.taken_off = True
                self.text(Severity.INFO, "Takeoff detected\t")
            return
        if self.ground_since_us is None:
            self.ground_since_us = self.now_us
        # ground contact, maybe landed, landed (a third of LNDMC_TRIG_TIME each), and SIH's
        # thrust winding down first (SIM_LAND_EXTRA; measured 1.4-2.3 s in all)
        wait_s = self.params["LNDMC_TRIG_TIME"] + self.params["SIM_LAND_EXTRA"]
        if not self.landed and self.now_us - self.ground_since_us >= wait_s * 1e6:
            self.landed = True
            self.landed_us = self.now_us
            self.text(Severity.INFO, "Landing detected\t")

    def _auto_disarm(self) -> None:
        """Commander: disarm COM_DISARM_LAND s after landing, or COM_DISARM_PRFLT s after arming
        when it never took off (both > 0 to act)."""
        if not self.armed or not self.landed:
            return
        if self.taken_off:
            delay, since = self.params["COM_DISARM_LAND"], self.landed_us
        else:
            delay, since = self.params["COM_DISARM_PRFLT"], self.armed_us
        if delay > 0 and since is not None and self.now_us - since >= delay * 1e6:
            self.disarm(forced=True, reason="landing" if self.taken_off else "auto preflight disarming")

    def system_status(self) -> int:
        """HEARTBEAT system_status: UNINIT until the preflight checks pass, then STANDBY;
        armed ACTIVE, or CRITICAL in a failsafe; FLIGHT_TERMINATION in TERMINATION."""
        if self.nav_state == NavState.TERMINATION:
            return MavState.FLIGHT_TERMINATION
        if self.armed:
            return MavState.CRITICAL if ACTIONS.index(self.failsafe_action) > 1 else MavState.ACTIVE
        return MavState.STANDBY if self.can_arm() else MavState.UNINIT
