"""PX4's navigator and flight tasks: what each nav state flies, written into the dynamics target.

Mixed into :class:`mock_autopilot.px4.vehicle.Px4Vehicle`. Follows PX4 v1.15.2 (upstream
4817c061): ``navigator/takeoff.cpp`` (altitude param7 AMSL, else here + MIS_TAKEOFF_ALT; never
down; done within NAV_MC_ALT_RAD, then AUTO.LOITER), ``FlightTaskAuto`` (takeoff climb below
MPC_LAND_ALT1 at MPC_TKO_SPEED with the acceleration MPC_TKO_SPEED / MPC_TKO_RAMP_T, after
COM_SPOOLUP_TIME from arming; landing from MPC_Z_VEL_MAX_DN at MPC_LAND_ALT1 to MPC_LAND_SPEED at
MPC_LAND_ALT2, MPC_LAND_CRWL below MPC_LAND_ALT3, slowed by PositionSmoothing's time stretch),
``PositionControl`` (the loops act on EKF2's estimate: :meth:`Navigator._fly_on_estimate`),
``rtl.cpp`` / ``rtl_direct.cpp`` (return altitude with RTL_CONE_ANG, climb, return at
MPC_XY_CRUISE, down to RTL_DESCEND_ALT, land), ``FlightModeManager`` (POSCTL/ALTCTL
without sticks fail, and the Descend task flies instead: MPC_LAND_SPEED down, no horizontal
control) and the offboard path of ``mavlink_receiver.cpp`` (trajectory setpoints only in
OFFBOARD; NaN components are not controlled).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mock_autopilot.px4.modes import NavState

_NAN3 = np.full(3, np.nan)
_NAN3.flags.writeable = False
_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False
_LOGIC_DT_S = 0.1
#: NAV_CMD_IDLE on the ground / position-hold states the vehicle holds a point in.
_HOLD_STATES = frozenset({NavState.AUTO_LOITER, NavState.AUTO_MISSION, NavState.AUTO_FOLLOW_TARGET,
                          NavState.ORBIT})
_DESCEND_STATES = frozenset({NavState.POSCTL, NavState.POSITION_SLOW, NavState.ALTCTL, NavState.STAB,
                             NavState.MANUAL, NavState.ACRO, NavState.DESCEND})


@dataclass
class Offboard:
    """The last SET_POSITION_TARGET_* (offboard_control_mode and trajectory_setpoint)."""

    last_us: int | None = None          # offboard_control_mode timestamp (any nav state)
    position: bool = False              # which parts it carried
    velocity: bool = False
    acceleration: bool = False
    sp_us: int | None = None            # trajectory_setpoint (published only in OFFBOARD)
    pos_ned_m: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    vel_ned_m_s: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    acc_ned_m_s2: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    yaw_rad: float = math.nan
    yaw_rate_rad_s: float = math.nan


@dataclass
class Climb:
    """A 1-D vertical plan (takeoff): height above the start (m) and climb rate (m/s)."""

    start_z_m: float
    target_z_m: float
    xy_m: np.ndarray
    request_us: int = 0     # when the takeoff was asked for
    h_m: float = 0.0
    v_m_s: float = 0.0


class Navigator:
    """Flight of each nav state (state on the vehicle)."""

    def _enter_nav_state(self, nav: NavState) -> None:
        """A new nav state: set up what it flies (hold point, takeoff plan, RTL)."""
        prev, self.nav_state = self.nav_state, nav
        self.nav_state_us = self.now_us
        pos = self._est_pos()
        if nav == NavState.AUTO_TAKEOFF:
            self._start_takeoff()
        elif nav in _HOLD_STATES:
            if prev == NavState.AUTO_TAKEOFF and self.climb is not None:
                # Takeoff::on_active: loiter at the takeoff setpoint; the rest of the climb closes
                # gently (measured: ~0.6 of the remaining height per second)
                self.hold_ned_m = np.array([*self.climb.xy_m, self.climb.target_z_m])
                self.braking, self.approach = False, True
            else:
                self.hold_ned_m, self.braking = pos, True
        elif nav == NavState.AUTO_RTL:
            self._start_rtl()
        elif nav == NavState.AUTO_LAND:
            # Land::on_activation (set_land_item): the land point is where the mode began, and
            # FlightTaskAuto's land setpoints descend from the first tick while the position loop
            # takes the vehicle back to it (real PX4 v1.15.2 SIH at 2.3 m/s: descending within
            # 0.2 s, LAND to disarm from 10 m in 25-26 s); no brake to a stop first
            self.hold_ned_m, self.braking = pos, False
        if nav != NavState.AUTO_TAKEOFF:
            self.climb = None
        if nav not in _HOLD_STATES:
            self.approach = False

    # ---- takeoff -----------------------------------------------------------------------

    def takeoff_request(self, alt_amsl_m: float, lat_e7: float | None, lon_e7: float | None) -> None:
        """VEHICLE_CMD_NAV_TAKEOFF's triplet (navigator_main.cpp): param7 AMSL (NaN: none),
        param5/6 a location when both are finite."""
        self.takeoff_alt_amsl_m = alt_amsl_m
        self.takeoff_latlon = None if lat_e7 is None or lon_e7 is None else (lat_e7, lon_e7)
        if self.nav_state == NavState.AUTO_TAKEOFF:
            self._start_takeoff()  # rep->current.valid: the takeoff position is reset

    def _start_takeoff(self) -> None:
        """Takeoff::set_takeoff_position: the altitude asked for, or MIS_TAKEOFF_ALT above here;
        never below the current altitude ("Already higher than takeoff altitude")."""
        pos = self._est_pos()
        here_amsl = self.origin.alt_m - float(pos[2])
        alt = self.takeoff_alt_amsl_m
        if not math.isfinite(alt):
            alt = here_amsl + float(self.params["MIS_TAKEOFF_ALT"])
            self.text(6, f"Using default takeoff altitude: {self.params['MIS_TAKEOFF_ALT']:.1f} m\t")
        if alt < here_amsl:
            alt = here_amsl
            self.text(2, "Already higher than takeoff altitude\t")
        xy = pos[:2].copy()
        if self.takeoff_latlon is not None:
            xy = np.array(self.latlon_to_ne(*self.takeoff_latlon))
        self.climb = Climb(float(pos[2]), self.origin.alt_m - alt, xy, self.now_us)
        self.takeoff_alt_amsl_m, self.takeoff_latlon = math.nan, None

    def takeoff_detect_us(self) -> float:
        """When the takeoff's thrust ramp makes PX4's land detector say airborne: 0.7 s after the
        ramp starts (the spool-up's end or the request, whichever is later); measured."""
        spooled_us = (self.armed_us or 0) + self.params["COM_SPOOLUP_TIME"] * 1e6
        return max(spooled_us, self.climb.request_us) + 0.7e6

    def _climb_target(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(position, velocity feed-forward, climb limit) of the takeoff plan, advanced one tick.

        TakeoffHandling: the motors spool up for COM_SPOOLUP_TIME after arming, then thrust ramps
        (MPC_TKO_RAMP_T) and the vehicle lifts off SIM_TKO_LIFT s after the request or the
        spool-up, whichever is later (measured: 4.1-4.4 s after a NAV_TAKEOFF sent just after
        arming); then it climbs at most MPC_TKO_SPEED with MPC_TKO_SPEED / MPC_TKO_RAMP_T
        acceleration below MPC_LAND_ALT1 (MPC_Z_V_AUTO_UP above), stopping at the altitude."""
        c, p = self.climb, self.params
        spooled_us = (self.armed_us or 0) + p["COM_SPOOLUP_TIME"] * 1e6
        lift_us = max(spooled_us, c.request_us) + p["SIM_TKO_LIFT"] * 1e6
        goal = c.start_z_m - c.target_z_m           # metres to climb
        if self.armed_us is not None and self.now_us >= lift_us and goal > 0.0:
            low = c.h_m < p["MPC_LAND_ALT1"]
            v_max = p["MPC_TKO_SPEED"] if low else p["MPC_Z_V_AUTO_UP"]
            a_max = p["MPC_TKO_SPEED"] / max(p["MPC_TKO_RAMP_T"], 0.1) if low else 4.0
            left = goal - c.h_m
            v_stop = math.sqrt(max(2.0 * a_max * max(left, 0.0), 0.0))
            v_want = min(v_max, v_stop)
            dv = max(min(v_want - c.v_m_s, a_max * _LOGIC_DT_S), -a_max * _LOGIC_DT_S)
            c.v_m_s = max(c.v_m_s + dv, 0.0)
            c.h_m = min(c.h_m + c.v_m_s * _LOGIC_DT_S, goal)
        z = c.start_z_m - c.h_m
        return np.array([c.xy_m[0], c.xy_m[1], z]), np.array([0.0, 0.0, -c.v_m_s]), p["MPC_TKO_SPEED"] + 0.5

    def _takeoff_reached(self) -> bool:
        """Takeoff's mission item reached: airborne and within NAV_MC_ALT_RAD of the altitude."""
        c = self.climb
        return c is not None and not self.landed and \
            float(self._est_pos()[2]) <= c.target_z_m + self.params["NAV_MC_ALT_RAD"]

    # ---- RTL ---------------------------------------------------------------------------

    def _start_rtl(self) -> None:
        """RTL::calculate_return_alt_from_cone_half_angle (RTL_MIN_DIST 10 m) for a return home."""
        pos, home = self._est_pos(), self.home_ned_m
        dist = math.hypot(float(pos[0] - home[0]), float(pos[1] - home[1]))
        acc_rad, p = float(self.params["NAV_ACC_RAD"]), self.params
        alt = float(p["RTL_RETURN_ALT"])
        if p["RTL_CONE_ANG"] > 0:
            if dist <= acc_rad:
                alt = 2.0 * dist
            else:
                if dist <= 10.0:
                    cone = math.radians(min(max(float(p["RTL_CONE_ANG"]), 1.0), 89.0))
                    alt = min(dist / math.tan(cone), alt)
                alt = max(alt, 2.0 * acc_rad)
        here = -float(pos[2] - home[2])
        self.rtl_alt_m = max(alt, here)
        self.rtl_phase = "climb"

    def _rtl_target(self) -> tuple[np.ndarray, float, float]:
        """(position target, horizontal speed limit, descent limit) of the RTL phase."""
        pos, home, p = self._est_pos(), self.home_ned_m, self.params
        z_ret = float(home[2]) - self.rtl_alt_m
        if self.rtl_phase == "climb":
            if float(pos[2]) <= z_ret + 0.5:
                self.rtl_phase = "return"
            return np.array([self.hold_ned_m[0], self.hold_ned_m[1], z_ret]), 0.5, p["MPC_Z_V_AUTO_DN"]
        if self.rtl_phase == "return":
            if math.hypot(float(pos[0] - home[0]), float(pos[1] - home[1])) < 1.0:
                self.rtl_phase = "descend"
            return np.array([home[0], home[1], z_ret]), p["MPC_XY_CRUISE"], p["MPC_Z_V_AUTO_DN"]
        if self.rtl_phase == "descend":
            z_desc = float(home[2]) - min(float(p["RTL_DESCEND_ALT"]), self.rtl_alt_m)
            if float(pos[2]) >= z_desc - 0.5:
                self.rtl_phase = "land"
            return np.array([home[0], home[1], z_desc]), p["MPC_XY_CRUISE"], p["MPC_Z_V_AUTO_DN"]
        target, dn = self._land_target(home)
        return target, p["MPC_XY_CRUISE"], dn

    def _land_target(self, xy: np.ndarray) -> tuple[np.ndarray, float]:
        """FlightTaskAuto::_prepareLandSetpoints: the descent interpolated on the distance to the
        ground (SIH's distance sensor: the true height, flat ground) from MPC_LAND_SPEED at
        MPC_LAND_ALT2 to MPC_Z_VEL_MAX_DN at MPC_LAND_ALT1, MPC_LAND_CRWL below MPC_LAND_ALT3,
        and the trajectory smoother's limit MPC_Z_V_AUTO_DN on top."""
        p = self.params
        h = -float(self._pos()[2] - self.home_ned_m[2])
        hi, lo = float(p["MPC_LAND_ALT1"]), float(p["MPC_LAND_ALT2"])
        fast, slow = float(p["MPC_Z_VEL_MAX_DN"]), float(p["MPC_LAND_SPEED"])
        if h <= float(p["MPC_LAND_ALT3"]):
            speed = float(p["MPC_LAND_CRWL"])
        elif h >= hi:
            speed = fast
        elif h <= lo or hi <= lo:
            speed = slow
        else:
            speed = slow + (fast - slow) * (h - lo) / (hi - lo)
        speed = max(min(speed, float(p["MPC_Z_V_AUTO_DN"])), 0.1)
        # PositionSmoothing::_generateTrajectory: the trajectory's clock runs at 1 - (horizontal
        # error / MPC_XY_ERR_MAX) while the vehicle's estimate is off the land point (its xy
        # trajectory is at rest there, so the drone is never "ahead"): the descent slows with it.
        # Measured on PX4 SIH: the trajectory's z advanced at 0.79-0.95 of its vz setpoint over
        # 9 landings, as this predicts from the logged error to within 0.1
        err_max = float(p["MPC_XY_ERR_MAX"])
        if err_max > 0.0:
            est = self._pos()[:2] + self.xy_wander.at(self.now_us)
            err = math.hypot(float(xy[0] - est[0]), float(xy[1] - est[1]))
            speed *= 1.0 - min(err / err_max, 1.0)
        return np.array([xy[0], xy[1], float(self.home_ned_m[2]) + 50.0]), speed

    # ---- the target row ----------------------------------------------------------------

    def _brake_then_hold(self) -> tuple[np.ndarray, np.ndarray]:
        """Zero velocity until slow, then hold the point reached (as the ArduPilot profile)."""
        if self.braking:
            if float(np.linalg.norm(self._vel())) < 0.1:
                self.braking = False
                self.hold_ned_m = self._est_pos()
            else:
                return _ZERO3, _NAN3
        return _ZERO3, self.hold_ned_m

    def _offboard_target(self) -> tuple[np.ndarray, np.ndarray, float, float]:
        """(velocity, position, yaw, yaw rate) of the last trajectory setpoint: position control
        where all of x, y, z are given (velocity as feed-forward), else velocity control, a given
        z held by a P loop (MPC_Z_P) on a velocity command; acceleration only integrates."""
        o = self.offboard
        if o.sp_us is None:
            vel, pos = self._brake_then_hold()
            return vel, pos, math.nan, 0.0
        vel = np.nan_to_num(o.vel_ned_m_s, nan=0.0)
        if not np.isnan(o.pos_ned_m).any():
            pos = o.pos_ned_m
        else:
            pos = _NAN3
            if math.isfinite(o.pos_ned_m[2]) and math.isnan(o.vel_ned_m_s[2]):
                # (on the estimate: _fly_on_estimate takes its vz error off afterwards)
                vel[2] = 1.0 * (float(o.pos_ned_m[2]) - float(self._est_pos()[2]))
            if np.isnan(o.vel_ned_m_s).all() and not np.isnan(o.acc_ned_m_s2).all():
                vel = self._vel() + np.nan_to_num(o.acc_ned_m_s2, nan=0.0) * _LOGIC_DT_S
        yaw = o.yaw_rad if math.isfinite(o.yaw_rad) else math.nan
        rate = o.yaw_rate_rad_s if math.isfinite(o.yaw_rate_rad_s) and math.isnan(yaw) else 0.0
        return vel, pos, yaw, rate

    def _fly_on_estimate(self, vel: np.ndarray, pos: np.ndarray, up: float, dn: float,
                         nav: NavState) -> tuple[np.ndarray, np.ndarray, float, float]:
        """The target the vehicle itself flies: PX4's position and velocity loops
        (PositionControl) act on EKF2's estimate, not on the truth, so the vehicle flies the
        setpoint less the estimate's height error (:class:`HeightWander`; reported = truth +
        error). A held height (loiter, takeoff, RTL, a given z) is held in the estimate while the
        truth is off by its error; a vertical velocity (OFFBOARD vz, the landing's and Descend's
        descent, which PX4 gives as a velocity with z free) is flown less the estimate's vz error,
        so the true height walks (measured on PX4 v1.15.2 SIH, groundtruth in its ulog: 180 s of
        OFFBOARD vz = 0 from 10.2 m wandered 5.4-11.0 m, estimate within 1.4 m of it; a landing
        from 10 m took 13.5-20.3 s to "Landing detected" with the estimate's vz 0.14 m/s fast or
        0.03 m/s slow). A landing or Descend never climbs for it (on the ground PX4's position
        control limits the thrust going up). Nothing changes with SIM_HGT_WANDER 0."""
        ez, evz = self.height_wander.at(self.now_us)
        if ez == 0.0 and evz == 0.0:
            return vel, pos, up, dn
        vel = vel.copy()
        descending = nav == NavState.AUTO_LAND or (nav == NavState.AUTO_RTL and self.rtl_phase == "land")
        if math.isnan(pos[2]):
            if nav in _DESCEND_STATES:
                vel[2] = max(vel[2] - evz, 0.0)
            else:
                vel[2] -= evz
            return vel, pos, up, dn
        # position mode: est = truth + error, so the true target is the setpoint less the error,
        # and the speed limits (on the estimate's vz) shift by the vz error
        pos = pos.copy()
        pos[2] -= ez
        vel[2] -= evz
        up, dn = up + evz, dn - evz
        if descending:
            dn = max(dn, 0.0)
        return vel, pos, up, dn

    def _write_target(self) -> None:
        """The dynamics target row for this tick (position or velocity mode, limits, yaw)."""
        i, tg, p, nav = self.index, self.target, self.params, self.nav_state
        vel, pos, yaw, rate = _ZERO3, _NAN3, math.nan, 0.0
        speed, up, dn = float(p["MPC_XY_VEL_MAX"]), float(p["MPC_Z_V_AUTO_UP"]), float(p["MPC_Z_V_AUTO_DN"])
        airborne = self.armed and not self.landed
        if not self.armed:
            pass                                    # motors off (on the ground: it sits)
        elif nav == NavState.AUTO_TAKEOFF and self.climb is not None:
            pos, vel, up = self._climb_target()
        elif nav == NavState.OFFBOARD:
            vel, pos, yaw, rate = self._offboard_target()
        elif not airborne:
            pass                                    # armed on the ground: idle until a takeoff
        elif nav in _HOLD_STATES or nav == NavState.AUTO_TAKEOFF:
            vel, pos = self._brake_then_hold()
            if self.approach and not np.isnan(pos).any():
                # (> 0: below the hold point; on the estimate, as PX4 flies it)
                err = float(self._est_pos()[2]) - float(pos[2])
                up = max(float(p["SIM_TKO_APPR"]) * abs(err), 0.05)
                self.approach = abs(err) > 0.03
        elif nav == NavState.AUTO_LAND:
            pos, dn = self._land_target(self.hold_ned_m)
        elif nav == NavState.AUTO_RTL:
            pos, speed, dn = self._rtl_target()
        elif nav in _DESCEND_STATES:
            # FlightTaskDescend: MPC_LAND_SPEED down, level (no horizontal control)
            vel = np.array([0.0, 0.0, float(p["MPC_LAND_SPEED"])])
        self.sp_pos_ned_m, self.sp_vel_ned_m_s = pos, vel
        lifting = nav == NavState.AUTO_TAKEOFF and (self.climb is None or self.climb.h_m <= 0.0)
        if airborne and not lifting:        # (on the ground PX4's land detector holds it down)
            vel, pos, up, dn = self._fly_on_estimate(vel, pos, up, dn, nav)
        elif lifting and not math.isnan(pos[2]):
            pos = pos.copy()                # the plan starts where the estimate is: the ground
            pos[2] -= self.height_wander.at(self.now_us)[0]
        tg.velocity_ned_m_s[i] = vel
        tg.position_ned_m[i] = pos
        if tg.motors_off is not None:
            tg.motors_off[i] = not self.armed and self._pos()[2] < -0.05
        tg.speed_limit_m_s[i] = speed
        tg.climb_limit_m_s[i] = up
        tg.descent_limit_m_s[i] = dn
        tg.yaw_rad[i] = yaw
        tg.yaw_rate_rad_s[i] = rate
