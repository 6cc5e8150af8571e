"""Flight modes: mode changes (GCS, RC switch, failsafes), GUIDED setpoints, takeoff, LAND,
RTL, the land detector, and the dynamics target each mode writes.

Mixed into :class:`mock_autopilot.vehicle.Vehicle`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mock_autopilot import codec
from mock_autopilot.modes import POSITION_MODES, CopterMode, GuidedSubmode, RtlPhase, Severity
from mock_autopilot.rc import six_pos_position

#: ArduPilot's land detector needs ~1 s of landed conditions (LAND_DETECTOR_TRIGGER_SEC).
LAND_DETECT_US = 1_000_000
#: Measured: LAND disarms 2.9 s after touchdown (land detector, then spool-down).
LAND_DISARM_US = 2_900_000
#: Read-only rows written into the target (a row assignment copies them): no velocity, no position.
_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False
_NAN3 = np.full(3, np.nan)
_NAN3.flags.writeable = False
#: Mode sets tested every tick, built once (an enum member lookup costs more than the test).
_RTL_MODES = frozenset({CopterMode.RTL, CopterMode.SMART_RTL, CopterMode.AUTO_RTL})
#: Modes whose altitude follows the pilot's throttle stick (get_pilot_desired_climb_rate).
_PILOT_CLIMB_MODES = frozenset({CopterMode.ALT_HOLD, CopterMode.LOITER, CopterMode.POSHOLD, CopterMode.SPORT})
_LAND, _GUIDED, _AUTO, _RTL_LAND = CopterMode.LAND, CopterMode.GUIDED, CopterMode.AUTO, RtlPhase.LAND


@dataclass
class Guided:
    """GUIDED setpoint memory (ModeGuided's guided_pos/vel/accel targets)."""

    submode: GuidedSubmode = GuidedSubmode.STOP
    pos_ned_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    vel_ned_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acc_ned_m_s2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_rad: float = math.nan
    yaw_rate_rad_s: float = 0.0
    update_us: int = 0
    type_mask: int = 0
    speed_xy_m_s: float | None = None
    #: CONDITION_YAW with a turn rate: the signed turn still to go (rad), its rate (rad/s, signed)
    #: and the heading last seen; 0 = none (the heading target ``yaw_rad`` holds)
    yaw_turn_rad: float = 0.0
    yaw_turn_rate_rad_s: float = 0.0
    yaw_turn_last_rad: float = 0.0


class FlightModes:
    """Mode logic; ``_write_target`` turns the current mode into the dynamics target row."""

    def set_mode_checked(self, custom_mode: float) -> bool:
        """Mode change from a GCS: unknown numbers fail with ArduCopter's text."""
        mode = CopterMode.parse(custom_mode) if math.isfinite(custom_mode) else None
        if mode is None:
            shown = int(custom_mode) if math.isfinite(custom_mode) else 0
            self.text(Severity.WARNING, f"No such mode {shown}")
            return False
        return self.set_mode(mode)

    def set_mode(self, mode: CopterMode) -> bool:
        """Enter ``mode``; an extra HEARTBEAT goes out on change, after the handling message's
        answer (:meth:`flush_heartbeat`)."""
        if self.armed:
            if mode in POSITION_MODES and not self.ekf_ok:
                self.text(Severity.WARNING, f"Mode change to {mode.name} failed: requires position")
                return False
            if mode == CopterMode.AUTO and self.mode != CopterMode.AUTO and not self.auto_init_checks():
                self.text(Severity.WARNING, "Mode change to AUTO failed: init failed")
                return False
        changed = mode != self.mode
        if not changed and mode == CopterMode.AUTO:
            return True  # Copter::set_mode: the same mode is not entered again (the mission goes on)
        if self.mode == CopterMode.AUTO:
            self._auto_exit()
        self.mode = mode
        self._enter_mode(mode)
        if changed:
            # GCS::send_message(MSG_HEARTBEAT) is deferred: a COMMAND_ACK for the change goes out
            # first (measured), so a client reading the mode right after the ACK still sees the old one
            self.heartbeat_pending = True
        return True

    def flush_heartbeat(self) -> None:
        """Send the HEARTBEAT a mode change asked for, once the message or tick that changed it is done."""
        if self.heartbeat_pending:
            self.heartbeat_pending = False
            self.send_heartbeat()

    def _enter_mode(self, mode: CopterMode) -> None:
        self.hold_ned_m = self._stopping_point()
        self.braking = True
        self.touchdown_us = None
        if mode == CopterMode.GUIDED:
            self.guided = Guided(submode=GuidedSubmode.STOP, pos_ned_m=self.hold_ned_m.copy(),
                                 update_us=self.now_us)
            self.guided_paused = False  # ModeGuided::init clears the pause
        elif mode == CopterMode.AUTO:
            self._auto_enter()
        elif mode in (CopterMode.RTL, CopterMode.SMART_RTL, CopterMode.AUTO_RTL):
            self._start_rtl()
        # A takeoff belongs to the mode that started it.
        self.takeoff_climb_us = None

    def _start_rtl(self) -> None:
        """ModeRTL::init: climb first (to RTL_ALT, or RTL_CLIMB_MIN above here), or land if landed."""
        self.rtl_phase = RtlPhase.LAND if self.land_complete else RtlPhase.CLIMB
        self.rtl_phase_us = self.now_us
        alt = -float(self._pos()[2] - self.home_ned_m[2])
        self.rtl_alt_m = max(alt + self.params["RTL_CLIMB_MIN"] / 100.0,
                             self.params["RTL_ALT"] / 100.0)

    def _read_mode_switch(self) -> None:
        """rc().read_mode_switch(): a debounced new position sets FLTMODE<pos+1>, silently."""
        position = self.mode_switch.update(self._mode_switch_position(), self.now_us)
        if position is None:
            return
        number = self.params[f"FLTMODE{position + 1}"]
        mode = CopterMode.parse(number)
        if mode is None:
            self.text(Severity.WARNING, f"No such mode {int(number)}")
            return
        self.set_mode(mode)

    def _mode_switch_position(self) -> int | None:
        """Position 0..5 of the FLTMODE_CH switch now, None without a (valid) channel."""
        chan = int(self.params["FLTMODE_CH"])
        if not 1 <= chan <= 16:
            return None
        return six_pos_position(self.rc.pwm(chan, self.params, self.now_us))

    def start_takeoff(self, alt_m: float) -> None:
        self.takeoff_alt_m = alt_m
        self.takeoff_climb_us = self.now_us + int(self.params["SIM_TKOFF_DELAY"] * 1e6)
        self.hold_ned_m = self._pos().copy()
        self.landed_since_us = self.now_us
        self.auto_armed = True  # Mode::do_user_takeoff / auto takeoff: set_auto_armed(true)
        if self.mode == CopterMode.GUIDED:
            self.guided.submode = GuidedSubmode.TAKEOFF
            self.guided.update_us = self.now_us

    def guided_stop(self) -> None:
        """ModeGuided::init(true): hold at the stopping point."""
        self.guided = Guided(submode=GuidedSubmode.STOP, pos_ned_m=self._stopping_point(),
                             update_us=self.now_us, speed_xy_m_s=self.guided.speed_xy_m_s)
        self.braking = True
        self.takeoff_climb_us = None

    def apply_setpoint(self, sp: codec.LocalSetpoint) -> None:
        """SET_POSITION_TARGET_* as ArduCopter's GCS_MAVLINK_Copter handles it."""
        if self.mode != CopterMode.GUIDED:
            return
        mask = sp.type_mask
        pos_ignore = bool(mask & codec.POS_IGNORE)
        vel_ignore = bool(mask & codec.VEL_IGNORE)
        acc_ignore = bool(mask & codec.ACC_IGNORE)
        yaw_ignore = bool(mask & codec.YAW_IGNORE)
        rate_ignore = bool(mask & codec.YAW_RATE_IGNORE)
        if sp.frame not in codec.LOCAL_FRAMES:
            self.guided_stop()
            return
        # GCS_MAVLINK_Copter::handle_message_set_position_target_local_ned/_global_int (4.7):
        # "Force inputs are not supported": only force_set && !acc_ignore is refused, with
        # mode_guided.init(true) (a stop). With the acceleration ignored the force bit is
        # meaningless and the setpoint is used (MAVProxy's `velocity`, mask 4039, flies).
        if mask & codec.FORCE_SET and not acc_ignore:
            self.guided_stop()
            return
        values = [v.tolist() for v, ign in ((sp.position_m, pos_ignore), (sp.velocity_m_s, vel_ignore),
                                            (sp.accel_m_s2, acc_ignore)) if not ign]
        # sane_vel_or_acc_vector: velocity components must be numbers below 1000 m/s (NaN is not).
        if (not vel_ignore and not all(abs(x) <= 1000.0 for x in sp.velocity_m_s.tolist())) or \
                any(not math.isfinite(x) or abs(x) > 1e6 for v in values for x in v) or \
                (not yaw_ignore and not math.isfinite(sp.yaw_rad)) or \
                (not rate_ignore and not math.isfinite(sp.yaw_rate_rad_s)):
            self.guided_stop()
            return
        body = sp.frame in codec.BODY_FRAMES
        yaw_now = float(self._state().yaw_rad[self.index]) if body else 0.0
        rot = _rotate_body(yaw_now) if body else None
        pos = sp.position_m.copy()
        vel = sp.velocity_m_s.copy()
        acc = sp.accel_m_s2.copy()
        if rot is not None:
            pos[:2] = rot @ pos[:2]
            vel[:2] = rot @ vel[:2]
            acc[:2] = rot @ acc[:2]
        if not pos_ignore and sp.frame in codec.OFFSET_FRAMES:
            pos = pos + self._pos()
        yaw = math.nan
        if not yaw_ignore:
            yaw = sp.yaw_rad + (yaw_now if body else 0.0)
        rate = 0.0 if rate_ignore else sp.yaw_rate_rad_s
        if not pos_ignore and not vel_ignore:
            sub = GuidedSubmode.POSVEL
        elif pos_ignore and not vel_ignore:
            sub = GuidedSubmode.VEL
        elif pos_ignore and vel_ignore and not acc_ignore:
            sub = GuidedSubmode.ACCEL
            vel = self._vel().copy() if self.guided.submode != GuidedSubmode.ACCEL \
                else self.guided.vel_ned_m_s
        elif not pos_ignore and vel_ignore and acc_ignore:
            sub = GuidedSubmode.POS
            vel = np.zeros(3)
        else:
            self.guided_stop()
            return
        self.takeoff_climb_us = None
        self.guided = Guided(submode=sub, pos_ned_m=pos, vel_ned_m_s=vel,
                             acc_ned_m_s2=acc if not acc_ignore else np.zeros(3),
                             yaw_rad=yaw, yaw_rate_rad_s=rate, update_us=self.now_us,
                             type_mask=mask, speed_xy_m_s=self.guided.speed_xy_m_s)

    def _stopping_point(self) -> np.ndarray:
        pos, vel = self._pos(), self._vel()
        a = max(self.params["WPNAV_ACCEL"] / 100.0, 0.5)
        stop = pos + vel * np.abs(vel) / (2.0 * a)
        stop[2] = pos[2] + vel[2] * abs(vel[2]) / 2.0
        return stop

    def _sim_ground_contact(self) -> None:
        """SITL's "SIM Hit ground at V m/s" (SIM_Aircraft: on touching down after more than 1 s
        off the ground, V the descent speed at contact), from this tick's samples."""
        st, i = self._state(), self.index
        z = float(st.position_ned_m[i, 2])
        if z < -0.02:
            if self.sim_airborne_us is None:
                self.sim_airborne_us = self.now_us
            if z > -2.0:  # the last samples before a touchdown (at most 1 m in a tick's fall)
                off = self.target.motors_off
                self._sim_last = (-z, float(st.velocity_ned_m_s[i, 2]), bool(off is not None and off[i]))
            return
        if self.sim_airborne_us is not None and self.now_us - self.sim_airborne_us > 1_000_000:
            height, v, falling = self._sim_last
            if falling:  # the last 0.1 s of a fall, from the sample before contact
                v = math.sqrt(max(v, 0.0) ** 2 + 2.0 * 9.80665 * height)
            self.text(Severity.INFO, f"SIM Hit ground at {v:f} m/s")
        self.sim_airborne_us = None

    def _land_detector(self) -> None:
        st = self._state()
        on_ground = st.position_ned_m[self.index, 2] >= -0.02 and \
            float(np.linalg.norm(st.velocity_ned_m_s[self.index])) < 0.15
        if not self.armed:
            self.land_complete = True
            self.touchdown_us = None
            return
        if self.takeoff_climb_us is not None and self.now_us >= self.takeoff_climb_us:
            self.land_complete = False
            self.touchdown_us = None
            return
        if on_ground and not self.land_complete and self.takeoff_climb_us is None:
            if self.touchdown_us is None:
                self.touchdown_us = self.now_us
            if self.now_us - self.touchdown_us >= LAND_DETECT_US:
                self.land_complete = True
                self.landed_since_us = self.now_us
        elif not on_ground and not self.land_complete:
            self.touchdown_us = None
        landing = self.mode == _LAND or (self.mode in _RTL_MODES and self.rtl_phase == _RTL_LAND) or \
            (self.mode == _AUTO and self.auto_landing())
        if landing and on_ground and self.touchdown_us is None:
            self.touchdown_us = self.now_us
        if landing and self.touchdown_us is not None and \
                self.now_us - self.touchdown_us >= LAND_DISARM_US:
            self.land_complete = True
            self.disarm(force=True)

    def _write_target(self) -> None:
        i = self.index
        tg = self.target
        vel, pos = _ZERO3, _NAN3  # row assignments below copy them
        yaw, rate = math.nan, 0.0
        params = self.params
        speed = params["WPNAV_SPEED"] / 100.0
        up = params["WPNAV_SPEED_UP"] / 100.0
        dn = params["WPNAV_SPEED_DN"] / 100.0
        airborne = self.armed and not self.land_complete
        if self.armed and self.takeoff_climb_us is not None:
            if self.now_us >= self.takeoff_climb_us:
                pos = self.hold_ned_m.copy()
                pos[2] = self.home_ned_m[2] - self.takeoff_alt_m
                up = self.params["PILOT_SPEED_UP"] / 100.0
                if abs(self._pos()[2] - pos[2]) < 0.1:
                    self._takeoff_done(pos)
        elif airborne:
            m = self.mode
            if m == _GUIDED and self.guided_paused:
                vel = _ZERO3  # ModeGuided::pause_control_run: zero velocity, the target kept for resume
            elif m == _GUIDED:
                vel, pos, yaw, rate, speed = self._guided_target(speed)
            elif m in _RTL_MODES:
                vel, pos, speed, dn = self._rtl_target()
            elif m == _LAND:
                pos, dn = self._land_target(self.hold_ned_m)
            elif m == _AUTO:
                vel, pos, speed, dn = self._auto_target(speed, dn)
            else:
                vel, pos = self._brake_then_hold()
                climb = self._pilot_climb_rate() if m in _PILOT_CLIMB_MODES else 0.0
                if climb:  # the pilot's throttle stick moves the altitude; the hold follows it
                    vel, pos = np.array([0.0, 0.0, -climb]), _NAN3
                    self.hold_ned_m[2] = self._pos()[2]
                    up = dn = params["PILOT_SPEED_UP"] / 100.0
        tg.velocity_ned_m_s[i] = vel
        tg.position_ned_m[i] = pos
        # disarmed above the ground (a forced disarm, a flight termination): no thrust, it falls
        if tg.motors_off is not None:
            tg.motors_off[i] = not self.armed and self._pos()[2] < -0.05
        tg.speed_limit_m_s[i] = speed
        tg.climb_limit_m_s[i] = up
        tg.descent_limit_m_s[i] = dn
        if math.isnan(yaw) and airborne and int(params["WP_YAW_BEHAVIOR"]) != 0:
            # Default auto-yaw: face the direction of travel once moving (WP_YAW_BEHAVIOR).
            vn, ve, _ = self._vel().tolist()
            if math.hypot(vn, ve) > 1.0 and rate == 0.0:
                yaw = math.atan2(ve, vn)
        tg.yaw_rad[i] = yaw
        tg.yaw_rate_rad_s[i] = rate

    def _takeoff_done(self, pos: np.ndarray) -> None:
        self.takeoff_climb_us = None
        self.hold_ned_m = pos.copy()
        if self.mode == CopterMode.GUIDED:
            self.guided = Guided(submode=GuidedSubmode.POS, pos_ned_m=pos.copy(),
                                 update_us=self.now_us, speed_xy_m_s=self.guided.speed_xy_m_s)

    def _guided_target(self, speed: float):
        g = self.guided
        timeout_us = self.params["GUID_TIMEOUT"] * 1e6
        timed_out = self.now_us - g.update_us > timeout_us
        if g.speed_xy_m_s is not None:
            speed = g.speed_xy_m_s
        nan3 = _NAN3  # only ever copied into the target row
        if g.submode == GuidedSubmode.VEL:
            return (_ZERO3 if timed_out else g.vel_ned_m_s), nan3, *self._guided_yaw(g), speed
        if g.submode == GuidedSubmode.ACCEL:
            if timed_out:
                return _ZERO3, nan3, *self._guided_yaw(g), speed
            g.vel_ned_m_s = g.vel_ned_m_s + g.acc_ned_m_s2 * 0.1
            g.vel_ned_m_s = np.clip(g.vel_ned_m_s, -30.0, 30.0)
            return g.vel_ned_m_s, nan3, *self._guided_yaw(g), speed
        if g.submode == GuidedSubmode.POSVEL:
            ff = np.zeros(3) if timed_out else g.vel_ned_m_s
            if not timed_out:
                # The position target moves with the feed-forward velocity (ArduCopter
                # advances guided_pos_target by guided_vel_target each loop).
                g.pos_ned_m = g.pos_ned_m + g.vel_ned_m_s * 0.1
            return ff, g.pos_ned_m, *self._guided_yaw(g), max(speed, float(
                np.linalg.norm(ff[:2])))
        if g.submode == GuidedSubmode.STOP:
            vel, pos = self._brake_then_hold()
            g.pos_ned_m = self.hold_ned_m
            return vel, pos, *self._guided_yaw(g), speed
        return np.zeros(3), g.pos_ned_m, *self._guided_yaw(g), speed

    def _guided_yaw(self, g: Guided) -> tuple[float, float]:
        """``(yaw target, yaw rate)`` for the dynamics: a CONDITION_YAW turn at its rate (the way
        it was asked, the long way too) until one tick from its heading, then the heading."""
        if g.yaw_turn_rad == 0.0:
            return g.yaw_rad, g.yaw_rate_rad_s
        yaw = float(self._state().yaw_rad[self.index])
        step = math.atan2(math.sin(yaw - g.yaw_turn_last_rad), math.cos(yaw - g.yaw_turn_last_rad))
        g.yaw_turn_last_rad = yaw
        g.yaw_turn_rad -= step
        if g.yaw_turn_rad * math.copysign(1.0, g.yaw_turn_rate_rad_s) <= abs(g.yaw_turn_rate_rad_s) * 0.1:
            g.yaw_turn_rad = 0.0
            return g.yaw_rad, 0.0
        return math.nan, g.yaw_turn_rate_rad_s

    def _brake_then_hold(self) -> tuple[np.ndarray, np.ndarray]:
        """Stop: command zero velocity until slow, then hold the position reached.

        ArduCopter aims at a stopping point computed from its own jerk/accel limits; a
        constant-deceleration guess would overshoot here because of the dead time, so the
        mock brakes first and pins the hold point where the vehicle actually stops.
        """
        if self.braking:
            if float(np.linalg.norm(self._vel())) < 0.1:
                self.braking = False
                self.hold_ned_m = self._pos().copy()
            else:
                return np.zeros(3), np.full(3, np.nan)
        return np.zeros(3), self.hold_ned_m

    def _pilot_climb_rate(self) -> float:
        """Copter::get_pilot_desired_climb_rate (m/s, up positive) from the throttle channel.

        SITL's throttle stick sits at its minimum (RC 3 = 1000), so ArduCopter SITL in LOITER or
        ALT_HOLD descends at PILOT_SPEED_DN (0: PILOT_SPEED_UP, 2.5 m/s) and lands (measured).
        """
        # RC3 1000..2000 us as the channel's control_in, 0..1000 (RC3_MIN/RC3_MAX at their defaults)
        throttle = min(max(float(self.rc.pwm(3, self.params, self.now_us)) - 1000.0, 0.0), 1000.0)
        deadzone = min(max(float(self.params.get("THR_DZ", 100.0)), 0.0), 400.0)
        bottom, top = 500.0 - deadzone, 500.0 + deadzone
        up = self.params["PILOT_SPEED_UP"] / 100.0
        down = self.params["PILOT_SPEED_DN"] / 100.0 or up
        if throttle < bottom:
            return down * (throttle - bottom) / bottom
        if throttle > top:
            return up * (throttle - top) / (1000.0 - top)
        return 0.0

    def _land_target(self, xy: np.ndarray) -> tuple[np.ndarray, float]:
        alt = -float(self._pos()[2] - self.home_ned_m[2])
        if alt > self.params["LAND_ALT_LOW"] / 100.0:
            high = self.params["LAND_SPEED_HIGH"]
            speed = (high if high > 0 else self.params["WPNAV_SPEED_DN"]) / 100.0
        else:
            speed = self.params["LAND_SPEED"] / 100.0
        pos = np.array([xy[0], xy[1], self.home_ned_m[2] + 50.0])
        return pos, max(speed, 0.1)

    def _rtl_target(self):
        home = self.home_ned_m
        pos = self._pos()
        rtl_speed = self.params["RTL_SPEED"] or self.params["WPNAV_SPEED"]
        speed = rtl_speed / 100.0
        dn = self.params["WPNAV_SPEED_DN"] / 100.0
        ret_z = home[2] - self.rtl_alt_m
        if self.rtl_phase == RtlPhase.CLIMB:
            tgt = np.array([self.hold_ned_m[0], self.hold_ned_m[1], ret_z])
            if abs(pos[2] - ret_z) < 0.3:
                self._rtl_next(RtlPhase.RETURN)
            return np.zeros(3), tgt, speed, dn
        if self.rtl_phase == RtlPhase.RETURN:
            tgt = np.array([home[0], home[1], ret_z])
            if math.hypot(pos[0] - home[0], pos[1] - home[1]) < 0.5 and \
                    float(np.linalg.norm(self._vel())) < 0.3:
                self._rtl_next(RtlPhase.LOITER)
            return np.zeros(3), tgt, speed, dn
        if self.rtl_phase == RtlPhase.LOITER:
            tgt = np.array([home[0], home[1], ret_z])
            if self.now_us - self.rtl_phase_us >= self.params["RTL_LOIT_TIME"] * 1000:
                final = self.params["RTL_ALT_FINAL"] / 100.0
                self._rtl_next(RtlPhase.DESCEND if final > 0 else RtlPhase.LAND)
            return np.zeros(3), tgt, speed, dn
        if self.rtl_phase == RtlPhase.DESCEND:
            tgt = np.array([home[0], home[1], home[2] - self.params["RTL_ALT_FINAL"] / 100.0])
            return np.zeros(3), tgt, speed, dn
        tgt, dn = self._land_target(home)
        return np.zeros(3), tgt, speed, dn

    def _rtl_next(self, phase: RtlPhase) -> None:
        self.rtl_phase = phase
        self.rtl_phase_us = self.now_us


def _rotate_body(yaw_rad: float) -> np.ndarray:
    """2x2 rotation from body forward/right to north/east."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s], [s, c]])
