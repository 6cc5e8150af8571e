"""Pure, vectorised multicopter translational dynamics, fitted to ArduCopter 4.7 in GUIDED.

This module is the numeric core shared by the mock autopilot (over MAVLink) and by the
in-process engine (called directly). It has no I/O and no hidden state: every function takes
the state and returns a new one; randomness, where used, comes from an explicit
``np.random.Generator``.

Model (per vehicle, NED frame, float64), integrated at ``params.physics_rate_hz``:

1. **Command**: a velocity setpoint ``v_cmd`` (m/s). In position mode (a finite row in
   ``Target.position_ned_m``) ``v_cmd`` is the feed-forward velocity plus a sqrt controller on
   the position error (ArduPilot's ``sqrt_controller`` shape), limited to the target's speed.
2. **Speed limits**: horizontal speed is capped by the tilt ceiling of ``ANGLE_MAX``
   (10.3 m/s at 30 deg, 15.2 m/s at 45 deg, as measured), vertical by ``speed_max_z_m_s``.
3. **Dead time**: ``v_cmd`` passes through a ring buffer of ``delay_s`` (measured ~0.33 s).
4. **Shaper**: a jerk- and acceleration-limited tracker (like ArduPilot's ``shape_vel_accel``):
   ``a_des = clip(k_v (v_cmd - v_s), a_max)``, ``a_s`` slews towards ``a_des`` at ``jerk_max``,
   ``v_s += a_s dt``. Horizontal limits act on the NE vector norm, vertical separately.
5. **Plant**: a velocity loop (shaped acceleration feed-forward plus ``vel_kp_1_s`` times
   the velocity error) commands an acceleration that the vehicle reaches through a
   first-order lag ``tau_s`` (attitude and thrust response); velocity and position
   integrate it. Optional disturbance acceleration (gusts).
6. **Ground**: below ``ground_z_m`` (z is down) with a non-climbing command the vehicle sits:
   z clamps to the ground and all velocities, accelerations and shaper states are zeroed.

Public API (stable; the in-process engine imports it):

- ``DynamicsParams`` (frozen dataclass) with ``DynamicsParams.from_defaults()`` and
  ``DynamicsParams.from_arducopter(param_dict)`` (ArduCopter names: WPNAV_ACCEL cm/s^2,
  ANGLE_MAX cdeg, ...).
- ``DynamicsState`` (dataclass of arrays, struct-of-arrays over ``n`` vehicles) and
  ``initial_state(position_ned_m, yaw_rad=None, params=None)``.
- ``Target`` (dataclass) and ``velocity_target(velocity_ned_m_s)`` /
  ``position_target(position_ned_m, ...)`` helpers.
- ``step(state, target, dt_s, params, rng=None) -> DynamicsState``: one call, ``dt_s`` is
  rounded to whole physics substeps (at least one).
- ``advance(state, target, duration_s, params, rng=None) -> DynamicsState``: integrate
  ``round(duration_s * physics_rate_hz)`` substeps in one compiled call (a few microseconds
  for 4 vehicles x 50 substeps).
- ``attitude_rad(state, params) -> (roll_rad (n,), pitch_rad (n,))``: the tilt that produces
  the current acceleration plus drag, for ATTITUDE telemetry.

Fitted defaults (see benchmarks/mock_step_response.py for the comparison with the measured
ArduCopter step responses).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numba
import numpy as np

GRAVITY_M_S2 = 9.80665
#: Quadratic drag of a falling vehicle (1/m): SITL's quad, disarmed at 5 m, hits the ground at
#: 9.1 m/s ("SIM Hit ground at 9.114562 m/s", measured 2026-12-22; free fall would be 9.9 m/s).
FALL_DRAG_PER_M = 0.035

# The measured speed ceiling of a velocity setpoint above the tilt limit: 10.3 m/s at
# ANGLE_MAX 30 deg and 15.2 m/s at 45 deg. A power law in tan(angle) passes through both.
_SPEED_AT_45_DEG_M_S = 15.2
_SPEED_TILT_EXPONENT = math.log(10.3 / 15.2) / math.log(math.tan(math.radians(30.0)))


def speed_ceiling_m_s(angle_max_deg: float) -> float:
    """Horizontal speed at which drag balances the tilt limit (m/s), fitted to two SITL points."""
    angle_deg = min(max(float(angle_max_deg), 10.0), 80.0)
    return _SPEED_AT_45_DEG_M_S * math.tan(math.radians(angle_deg)) ** _SPEED_TILT_EXPONENT


@dataclass(frozen=True)
class DynamicsParams:
    """Parameters of the translational model. Units are in the field names.

    Attributes:
        physics_rate_hz: integration rate of ``advance`` (substeps per second).
        delay_s: command dead time (ring buffer length = round(delay_s * rate)).
        tau_s: first-order lag of the vehicle acceleration behind its command (attitude).
        vel_kp_1_s: velocity loop P gain, m/s^2 per m/s of error (like PSC_VELXY_P).
        kv_1_s: shaper gain, desired acceleration per m/s of velocity error.
        accel_max_m_s2: horizontal acceleration limit (WPNAV_ACCEL / 100).
        jerk_max_m_s3: horizontal jerk limit.
        accel_z_max_m_s2: vertical acceleration limit.
        jerk_z_max_m_s3: vertical jerk limit.
        speed_max_h_m_s: horizontal speed ceiling (ANGLE_MAX tilt/drag balance).
        speed_max_z_m_s: vertical speed ceiling.
        pos_kp_1_s: position controller P gain (sqrt controller linear region).
        pos_accel_m_s2: deceleration assumed by the horizontal position sqrt controller.
        pos_accel_z_m_s2: same, vertical (gentle, like ArduCopter's takeoff/altitude approach).
        yaw_slew_rad_s: yaw rate limit towards a yaw target.
        ground_z_m: NED z of the ground (0 = EKF origin height).
        gust_std_m_s2: std of a random disturbance acceleration per call (0 = off).
        drag_per_m: quadratic horizontal drag (1/m: deceleration drag * v * |v|) that the velocity
            loop does not feed forward, so a velocity setpoint first settles below its command
            and the integral term then closes the gap slowly (PX4 SIH: 5 m/s reaches 3.9 in 3 s,
            4.5 in 10 s); 0 = none (ArduCopter).
        vel_ki_1_s2: velocity loop integral gain (m/s^2 per m of accumulated velocity error,
            like MPC_XY_VEL_I_ACC); 0 = none (ArduCopter).
        int_max_m_s2: horizontal acceleration limit of the PI velocity loop (m/s^2, PX4's tilt
            limit; the integral unwinds while it is reached).
        alt_couple_s: altitude change (m, up) per m/s of horizontal speed gained or lost in
            velocity mode (PX4 SIH's altitude wanders 0.7-2.0 m in a velocity step); 0 = none.
        speed_max_dn_m_s: descent ceiling when it differs from the climb's (PX4: MPC_Z_VEL_MAX_DN);
            NaN = ``speed_max_z_m_s`` both ways (ArduCopter).
        kv_z_1_s: the vertical shaper's gain when it differs from ``kv_1_s`` (PX4 shapes only
            its vertical setpoints); NaN = ``kv_1_s``.
    """

    physics_rate_hz: float = 50.0
    # Fitted (scipy Nelder-Mead on the MEASURED figures of step_response.py).
    delay_s: float = 0.18
    tau_s: float = 0.183
    vel_kp_1_s: float = 2.11
    kv_1_s: float = 2.34
    accel_max_m_s2: float = 2.27
    jerk_max_m_s3: float = 16.1
    accel_z_max_m_s2: float = 2.5
    jerk_z_max_m_s3: float = 5.0
    speed_max_h_m_s: float = 10.3
    speed_max_z_m_s: float = 5.2
    pos_kp_1_s: float = 1.0
    pos_accel_m_s2: float = 1.25
    pos_accel_z_m_s2: float = 0.5
    yaw_slew_rad_s: float = math.radians(60.0)
    ground_z_m: float = 0.0
    gust_std_m_s2: float = 0.0
    drag_per_m: float = 0.0
    vel_ki_1_s2: float = 0.0
    int_max_m_s2: float = 0.0
    alt_couple_s: float = 0.0
    speed_max_dn_m_s: float = math.nan
    kv_z_1_s: float = math.nan

    @classmethod
    def from_defaults(cls) -> "DynamicsParams":
        """The defaults fitted to ArduCopter 4.7 SITL with default parameters."""
        return cls()

    @classmethod
    def from_arducopter(cls, params: dict[str, float], base: "DynamicsParams | None" = None
                        ) -> "DynamicsParams":
        """Derive the model from ArduCopter parameters (names and units as ArduCopter's).

        Uses WPNAV_ACCEL (cm/s^2), ANGLE_MAX (cdeg), SIM_PHYS_RATE (Hz), SIM_VEL_DELAY (s),
        SIM_VEL_TAU (s), SIM_JERK (m/s^3), SIM_GUST_STD (m/s^2) where present.
        """
        b = base or cls.from_defaults()
        changes: dict[str, float] = {}
        if "WPNAV_ACCEL" in params:
            # The shaper limit sits below WPNAV_ACCEL because the velocity loop adds to it:
            # the fitted 2.27 m/s^2 gives the measured ~2.5 m/s^2 peak at WPNAV_ACCEL 250.
            changes["accel_max_m_s2"] = max(float(params["WPNAV_ACCEL"]) / 100.0, 0.5) * (
                2.27 / 2.5)
        if "ANGLE_MAX" in params:
            changes["speed_max_h_m_s"] = speed_ceiling_m_s(float(params["ANGLE_MAX"]) / 100.0)
        for name, attr, lo in (("SIM_PHYS_RATE", "physics_rate_hz", 5.0),
                               ("SIM_VEL_DELAY", "delay_s", 0.0),
                               ("SIM_VEL_TAU", "tau_s", 0.01),
                               ("SIM_JERK", "jerk_max_m_s3", 0.5),
                               ("SIM_GUST_STD", "gust_std_m_s2", 0.0)):
            if name in params:
                changes[attr] = max(float(params[name]), lo)
        return dataclasses.replace(b, **changes)

    @classmethod
    def from_px4(cls, params: dict[str, float]) -> "DynamicsParams":
        """The PX4 profile's model from PX4 parameter names (mock_autopilot.px4.flight)."""
        from mock_autopilot.px4.flight import px4_dynamics  # noqa: PLC0415 - PX4's fit lives with PX4

        return px4_dynamics(params)

    @property
    def dt_s(self) -> float:
        """Physics substep (s)."""
        return 1.0 / self.physics_rate_hz

    @property
    def delay_steps(self) -> int:
        """Ring buffer length: the dead time in whole substeps plus one (1 = no delay)."""
        return max(int(round(self.delay_s * self.physics_rate_hz)), 0) + 1

    def as_array(self) -> np.ndarray:
        """Pack the scalars the compiled kernel needs, in its fixed order."""
        return np.array([self.tau_s, self.kv_1_s, self.accel_max_m_s2, self.jerk_max_m_s3,
                         self.accel_z_max_m_s2, self.jerk_z_max_m_s3, self.speed_max_h_m_s,
                         self.speed_max_z_m_s, self.pos_kp_1_s, self.pos_accel_m_s2,
                         self.yaw_slew_rad_s, self.ground_z_m, self.vel_kp_1_s,
                         self.pos_accel_z_m_s2, self.drag_per_m, self.vel_ki_1_s2,
                         self.alt_couple_s, self.speed_max_dn_m_s, self.int_max_m_s2,
                         self.kv_z_1_s],
                        dtype=np.float64)


@dataclass
class DynamicsState:
    """State of ``n`` vehicles as struct-of-arrays (NED, float64).

    Attributes:
        position_ned_m: (n, 3) position relative to the EKF origin.
        velocity_ned_m_s: (n, 3) vehicle velocity.
        accel_ned_m_s2: (n, 3) vehicle acceleration (for attitude telemetry).
        shaped_velocity_ned_m_s: (n, 3) shaper output velocity.
        shaped_accel_ned_m_s2: (n, 3) shaper acceleration.
        yaw_rad: (n,) heading, 0 = north, positive clockwise.
        delay_buffer_m_s: (n, K, 3) ring buffer of past velocity commands.
        delay_head: (n,) int64 index of the newest entry.
        vel_integral_m_s: (n, 3) the velocity loop's accumulated error (zero without vel_ki_1_s2).
    """

    position_ned_m: np.ndarray
    velocity_ned_m_s: np.ndarray
    accel_ned_m_s2: np.ndarray
    shaped_velocity_ned_m_s: np.ndarray
    shaped_accel_ned_m_s2: np.ndarray
    yaw_rad: np.ndarray
    delay_buffer_m_s: np.ndarray
    delay_head: np.ndarray
    vel_integral_m_s: np.ndarray

    @property
    def n(self) -> int:
        """Number of vehicles."""
        return int(self.position_ned_m.shape[0])

    def copy(self) -> "DynamicsState":
        """Deep copy (all arrays)."""
        return DynamicsState(*(np.array(getattr(self, f.name), copy=True)
                               for f in dataclasses.fields(self)))


@dataclass
class Target:
    """Setpoints for ``n`` vehicles, held constant over one ``step``/``advance`` call.

    Attributes:
        velocity_ned_m_s: (n, 3) velocity setpoint, or feed-forward in position mode.
        position_ned_m: (n, 3) position setpoint; a row with any NaN means velocity mode.
        yaw_rad: (n,) heading target; NaN = no heading target (use ``yaw_rate_rad_s``).
        yaw_rate_rad_s: (n,) yaw rate when ``yaw_rad`` is NaN.
        speed_limit_m_s: (n,) horizontal speed limit in position mode (inf = model ceiling).
        climb_limit_m_s: (n,) or None; climb rate limit in position mode (inf = ceiling).
        descent_limit_m_s: (n,) or None; descent rate limit in position mode.
        motors_off: (n,) bool or None; True: no thrust, the vehicle falls (disarmed in the air).
        disturbance_m_s2: (n, 3) or None; an acceleration the vehicle does not command (wind).
    """

    velocity_ned_m_s: np.ndarray
    position_ned_m: np.ndarray
    yaw_rad: np.ndarray
    yaw_rate_rad_s: np.ndarray
    speed_limit_m_s: np.ndarray
    climb_limit_m_s: np.ndarray | None = None
    descent_limit_m_s: np.ndarray | None = None
    motors_off: np.ndarray | None = None
    disturbance_m_s2: np.ndarray | None = None


def velocity_target(velocity_ned_m_s: np.ndarray) -> Target:
    """A velocity-only target (the GUIDED velocity path), heading held."""
    v = np.ascontiguousarray(np.asarray(velocity_ned_m_s, dtype=np.float64).reshape(-1, 3))
    n = v.shape[0]
    return Target(v, np.full((n, 3), np.nan), np.full(n, np.nan), np.zeros(n),
                  np.full(n, np.inf))


def position_target(position_ned_m: np.ndarray, velocity_ned_m_s: np.ndarray | None = None,
                    speed_limit_m_s: float | np.ndarray = np.inf) -> Target:
    """A position target with optional feed-forward velocity and speed limit (m/s)."""
    p = np.ascontiguousarray(np.asarray(position_ned_m, dtype=np.float64).reshape(-1, 3))
    n = p.shape[0]
    v = np.zeros((n, 3)) if velocity_ned_m_s is None else \
        np.ascontiguousarray(np.asarray(velocity_ned_m_s, dtype=np.float64).reshape(n, 3))
    lim = np.broadcast_to(np.asarray(speed_limit_m_s, dtype=np.float64), (n,)).copy()
    return Target(v, p, np.full(n, np.nan), np.zeros(n), lim)


def initial_state(position_ned_m: np.ndarray, yaw_rad: np.ndarray | float | None = None,
                  params: DynamicsParams | None = None) -> DynamicsState:
    """Vehicles at rest at ``position_ned_m`` ((n, 3) or (3,), m) with heading ``yaw_rad``."""
    p = np.array(position_ned_m, dtype=np.float64).reshape(-1, 3)
    n = p.shape[0]
    prm = params or DynamicsParams.from_defaults()
    yaw = np.zeros(n) if yaw_rad is None else \
        np.broadcast_to(np.asarray(yaw_rad, dtype=np.float64), (n,)).copy()
    z3 = lambda: np.zeros((n, 3))  # noqa: E731 - fresh arrays, never shared
    return DynamicsState(p, z3(), z3(), z3(), z3(), yaw,
                         np.zeros((n, prm.delay_steps, 3)), np.zeros(n, dtype=np.int64), z3())


@numba.njit(cache=True)
def _sqrt_controller(error: float, kp: float, accel: float) -> float:
    """ArduPilot's sqrt_controller: linear near zero, constant-deceleration shape far away."""
    if accel <= 0.0:
        return kp * error
    if kp <= 0.0:
        mag = math.sqrt(2.0 * accel * abs(error))
        return mag if error > 0.0 else -mag
    linear_dist = accel / (kp * kp)
    if error > linear_dist:
        return math.sqrt(2.0 * accel * (error - linear_dist / 2.0))
    if error < -linear_dist:
        return -math.sqrt(2.0 * accel * (-error - linear_dist / 2.0))
    return kp * error


@numba.njit(cache=True)
def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True)
def _kernel(pos, vel, acc, vs, as_, yaw, buf, head, integ, t_vel, t_pos, t_yaw, t_yaw_rate,
            t_speed, t_up, t_dn, off, dist, nsteps, dt, p, d_steps):  # pragma: no cover - compiled
    tau, kv, a_max, j_max, az_max, jz_max, vmax_h, vmax_z, kp, pos_acc, yaw_slew, ground_z = (
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11])
    kpv = p[12]
    pos_acc_z = p[13]
    drag, ki, couple = p[14], p[15], p[16]
    vmax_dn = p[17] if math.isfinite(p[17]) else vmax_z
    int_max = p[18]
    kvz = p[19] if math.isfinite(p[19]) else kv
    n = pos.shape[0]
    k_len = buf.shape[1]
    alpha = dt / (tau + dt)
    cmd = np.zeros(3)
    for _ in range(nsteps):
        for i in range(n):
            if off[i]:
                _fall(i, pos, vel, acc, vs, as_, buf, head, dt, ground_z)
                continue
            # 1. command (velocity or position mode)
            pos_mode = not (math.isnan(t_pos[i, 0]) or math.isnan(t_pos[i, 1])
                            or math.isnan(t_pos[i, 2]))
            for k in range(3):
                cmd[k] = t_vel[i, k]
            if pos_mode:
                en = t_pos[i, 0] - pos[i, 0]
                ee = t_pos[i, 1] - pos[i, 1]
                dh = math.sqrt(en * en + ee * ee)
                if dh > 1e-9:
                    sh = _sqrt_controller(dh, kp, pos_acc)
                    cmd[0] += sh * en / dh
                    cmd[1] += sh * ee / dh
                cmd[2] += _sqrt_controller(t_pos[i, 2] - pos[i, 2], kp, pos_acc_z)
                lim = t_speed[i]
                hh = math.sqrt(cmd[0] * cmd[0] + cmd[1] * cmd[1])
                if hh > lim:
                    cmd[0] *= lim / hh
                    cmd[1] *= lim / hh
                if cmd[2] < -t_up[i]:
                    cmd[2] = -t_up[i]
                elif cmd[2] > t_dn[i]:
                    cmd[2] = t_dn[i]
            # 2. speed ceilings (also sanitises non-finite commands to zero)
            for k in range(3):
                if not math.isfinite(cmd[k]):
                    cmd[k] = 0.0
            hh = math.sqrt(cmd[0] * cmd[0] + cmd[1] * cmd[1])
            if hh > vmax_h:
                cmd[0] *= vmax_h / hh
                cmd[1] *= vmax_h / hh
            if cmd[2] > vmax_dn:
                cmd[2] = vmax_dn
            elif cmd[2] < -vmax_z:
                cmd[2] = -vmax_z
            # 3. dead time: write the newest command, read the one written K-1 steps ago
            h = head[i]
            buf[i, h, 0] = cmd[0]
            buf[i, h, 1] = cmd[1]
            buf[i, h, 2] = cmd[2]
            head[i] = (h + 1) % k_len
            h = (h - d_steps) % k_len          # the command written d_steps substeps ago
            d0 = buf[i, h, 0]
            d1 = buf[i, h, 1]
            d2 = buf[i, h, 2]
            # 4. shaper, horizontal on the vector norm
            an = kv * (d0 - vs[i, 0])
            ae = kv * (d1 - vs[i, 1])
            am = math.sqrt(an * an + ae * ae)
            if am > a_max:
                an *= a_max / am
                ae *= a_max / am
            jn = an - as_[i, 0]
            je = ae - as_[i, 1]
            jm = math.sqrt(jn * jn + je * je)
            jlim = j_max * dt
            if jm > jlim:
                jn *= jlim / jm
                je *= jlim / jm
            as_[i, 0] += jn
            as_[i, 1] += je
            az = kvz * (d2 - vs[i, 2])
            if az > az_max:
                az = az_max
            elif az < -az_max:
                az = -az_max
            jz = az - as_[i, 2]
            jzl = jz_max * dt
            if jz > jzl:
                jz = jzl
            elif jz < -jzl:
                jz = -jzl
            as_[i, 2] += jz
            for k in range(3):
                vs[i, k] += as_[i, k] * dt
            # 5. plant: the velocity loop (feed-forward shaped accel + P on the velocity
            #    error) drives the acceleration through a first-order attitude/thrust lag;
            #    this second-order loop gives the small measured overshoot.
            p_n0 = pos[i, 0]
            p_e0 = pos[i, 1]
            v_n0 = vel[i, 0]
            v_e0 = vel[i, 1]
            v_d0 = vel[i, 2]
            vh = math.sqrt(v_n0 * v_n0 + v_e0 * v_e0)
            if ki > 0.0:
                _pi_loop(i, vs, vel, as_, integ, acc, kpv, ki, int_max, alpha, dt)
            for k in range(3):
                if ki <= 0.0:
                    a_cmd = as_[i, k] + kpv * (vs[i, k] - vel[i, k])
                    acc[i, k] += alpha * (a_cmd - acc[i, k])
                if drag > 0.0 and k < 2:
                    vel[i, k] += (acc[i, k] - drag * vel[i, k] * vh + dist[i, k]) * dt
                else:
                    vel[i, k] += (acc[i, k] + dist[i, k]) * dt
                pos[i, k] += vel[i, k] * dt
            if ki > 0.0:
                # the vertical integral counts the velocity the height moved with (the error was
                # taken before this step's acceleration): otherwise it drifts from the height by
                # the acceleration x dt^2 each step, and the altitude coupling's one-signed kicks
                # ratcheted a level flight down (10.7 -> 3.6 m in 900 s of changing velocities)
                integ[i, 2] -= (vel[i, 2] - v_d0) * dt
            if couple > 0.0 and not pos_mode:
                # PX4 SIH's altitude wanders up while the horizontal speed changes: a climb the
                # vertical velocity loop then stops, about alt_couple_s m per m/s of change
                dvn = vel[i, 0] - v_n0
                dve = vel[i, 1] - v_e0
                vel[i, 2] -= kpv * couple * math.sqrt(dvn * dvn + dve * dve)
            # 6. ground contact: sitting unless commanded to climb
            if pos[i, 2] >= ground_z and d2 >= 0.0:
                pos[i, 0] = p_n0
                pos[i, 1] = p_e0
                pos[i, 2] = ground_z
                for k in range(3):
                    vel[i, k] = 0.0
                    acc[i, k] = 0.0
                    vs[i, k] = 0.0
                    as_[i, k] = 0.0
                    integ[i, k] = 0.0
            # yaw: slew to target, or follow the commanded rate
            if math.isnan(t_yaw[i]):
                r = t_yaw_rate[i]
                if not math.isfinite(r):
                    r = 0.0
                yaw[i] = _wrap_pi(yaw[i] + max(min(r, yaw_slew), -yaw_slew) * dt)
            else:
                err = _wrap_pi(t_yaw[i] - yaw[i])
                stepmax = yaw_slew * dt
                yaw[i] = _wrap_pi(yaw[i] + max(min(err, stepmax), -stepmax))


@numba.njit(cache=True)
def _pi_loop(i, vs, vel, as_, integ, acc, kpv, ki, a_lim, alpha, dt):  # pragma: no cover - compiled
    """PX4's velocity loop (PositionControl::_velocityControl): shaped acceleration + P + I, the
    horizontal acceleration limited to ``a_lim`` (the tilt limit) with anti-windup (the integral
    is fed the error less 2/P times the acceleration cut off), through the attitude lag."""
    e = np.empty(3)
    a = np.empty(3)
    for k in range(3):
        e[k] = vs[i, k] - vel[i, k]
        a[k] = as_[i, k] + kpv * e[k] + ki * integ[i, k]
    ah = math.sqrt(a[0] * a[0] + a[1] * a[1])
    if ah > a_lim:
        arw = 2.0 / kpv
        for k in range(2):
            cut = a[k] * (1.0 - a_lim / ah)
            e[k] -= arw * cut
            a[k] -= cut
    for k in range(3):
        integ[i, k] += e[k] * dt
        acc[i, k] += alpha * (a[k] - acc[i, k])


@numba.njit(cache=True)
def _fall(i, pos, vel, acc, vs, as_, buf, head, dt, ground_z):  # pragma: no cover - compiled
    """Vehicle ``i`` with its motors stopped: gravity and quadratic drag, until the ground.

    The dead-time buffer still advances (with zero commands) and the shaper follows the vehicle,
    so nothing jumps if thrust comes back."""
    h = head[i]
    for k in range(3):
        buf[i, h, k] = 0.0
    head[i] = (h + 1) % buf.shape[1]
    speed = math.sqrt(vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1] + vel[i, 2] * vel[i, 2])
    for k in range(3):
        a = -FALL_DRAG_PER_M * vel[i, k] * speed + (GRAVITY_M_S2 if k == 2 else 0.0)
        acc[i, k] = a
        vel[i, k] += a * dt
        pos[i, k] += vel[i, k] * dt
        vs[i, k] = vel[i, k]
        as_[i, k] = 0.0
    if pos[i, 2] >= ground_z:
        pos[i, 2] = ground_z
        for k in range(3):
            vel[i, k] = 0.0
            acc[i, k] = 0.0
            vs[i, k] = 0.0


def _disturbance(state: DynamicsState, params: DynamicsParams, rng: np.random.Generator | None,
                 held: np.ndarray | None = None) -> np.ndarray:
    base = np.zeros((state.n, 3)) if held is None else np.array(held, dtype=np.float64).reshape(state.n, 3)
    if rng is None or params.gust_std_m_s2 <= 0.0:
        return base
    return base + rng.normal(0.0, params.gust_std_m_s2, size=(state.n, 3))


def _motors_off(values: np.ndarray | None, n: int) -> np.ndarray:
    if values is None:
        return np.zeros(n, dtype=np.bool_)
    return np.ascontiguousarray(values, dtype=np.bool_)


def _limit(values: np.ndarray | None, n: int) -> np.ndarray:
    if values is None:
        return np.full(n, np.inf)
    return np.ascontiguousarray(values, dtype=np.float64)


def advance(state: DynamicsState, target: Target, duration_s: float, params: DynamicsParams,
            rng: np.random.Generator | None = None) -> DynamicsState:
    """Integrate ``round(duration_s * physics_rate_hz)`` substeps with ``target`` held.

    Args:
        state: current state of n vehicles (not modified).
        target: setpoints, arrays of leading size n.
        duration_s: simulated time to advance (s); 0 or less returns a copy.
        params: model parameters.
        rng: source of the optional disturbance (only drawn when gust_std_m_s2 > 0).

    Returns:
        The new state (fresh arrays).
    """
    new = state.copy()
    advance_in_place(new, target, duration_s, params, rng)
    return new


def advance_in_place(state: DynamicsState, target: Target, duration_s: float, params: DynamicsParams,
                     rng: np.random.Generator | None = None, packed: np.ndarray | None = None) -> None:
    """:func:`advance` writing into ``state``'s own arrays (C-contiguous float64, as
    :func:`initial_state` makes them): for a caller that owns its state and steps it thousands of
    times, where the copies cost more than the physics. ``packed``: ``params.as_array()``, if the
    caller keeps it."""
    nsteps = int(round(float(duration_s) * params.physics_rate_hz))
    if nsteps <= 0 or state.n == 0:
        return
    _kernel(state.position_ned_m, state.velocity_ned_m_s, state.accel_ned_m_s2,
            state.shaped_velocity_ned_m_s, state.shaped_accel_ned_m_s2, state.yaw_rad,
            state.delay_buffer_m_s, state.delay_head, state.vel_integral_m_s,
            np.ascontiguousarray(target.velocity_ned_m_s, dtype=np.float64),
            np.ascontiguousarray(target.position_ned_m, dtype=np.float64),
            np.ascontiguousarray(target.yaw_rad, dtype=np.float64),
            np.ascontiguousarray(target.yaw_rate_rad_s, dtype=np.float64),
            np.ascontiguousarray(target.speed_limit_m_s, dtype=np.float64),
            _limit(target.climb_limit_m_s, state.n), _limit(target.descent_limit_m_s, state.n),
            _motors_off(target.motors_off, state.n), _disturbance(state, params, rng, target.disturbance_m_s2),
            nsteps, params.dt_s,
            params.as_array() if packed is None else packed,
            min(params.delay_steps, state.delay_buffer_m_s.shape[1]) - 1)


def step(state: DynamicsState, target: Target, dt_s: float, params: DynamicsParams,
         rng: np.random.Generator | None = None) -> DynamicsState:
    """One step of ``dt_s`` seconds (rounded to whole substeps, at least one)."""
    duration = max(float(dt_s), params.dt_s)
    return advance(state, target, duration, params, rng)


def attitude_rad(state: DynamicsState, params: DynamicsParams) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch (rad, (n,) each) that produce the acceleration and balance drag.

    The drag term makes the tilt reach ANGLE_MAX at the speed ceiling, as in SITL.
    """
    vmax = max(params.speed_max_h_m_s, 1e-3)
    tilt_at_max = math.tan(math.radians(30.0)) * (vmax / 10.3) ** (1.0 / _SPEED_TILT_EXPONENT)
    k_drag = GRAVITY_M_S2 * tilt_at_max / (vmax * vmax)
    v = state.velocity_ned_m_s
    speed = np.hypot(v[:, 0], v[:, 1])
    a_n = state.accel_ned_m_s2[:, 0] + k_drag * v[:, 0] * speed
    a_e = state.accel_ned_m_s2[:, 1] + k_drag * v[:, 1] * speed
    c, s = np.cos(state.yaw_rad), np.sin(state.yaw_rad)
    fwd = a_n * c + a_e * s
    right = -a_n * s + a_e * c
    pitch = -np.arctan2(fwd, GRAVITY_M_S2)
    roll = np.arctan2(right, GRAVITY_M_S2)
    return roll, pitch
