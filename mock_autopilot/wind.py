"""Wind as ArduPilot SITL makes it (SIM_WIND_SPD, SIM_WIND_DIR, SIM_WIND_TURB, SIM_WIND_T, SIM_WIND_T_ALT).

Mixed into :class:`mock_autopilot.vehicle.Vehicle` (the ArduPilot profile); run at its 10 Hz tick.

* The wind (``Aircraft::update_wind``): SIM_WIND_SPD m/s blowing *from* SIM_WIND_DIR degrees
  (180: from the south, towards the north), scaled below SIM_WIND_T_ALT m by
  ``sqrt(height / SIM_WIND_T_ALT)`` (SIM_WIND_T 0, the square-law profile; 1: none; 2: linear with
  SIM_WIND_T_COEF) as ``SITL_State::_update_sitl_input`` does.
* Turbulence (SIM_WIND_TURB ``T``, m/s; :func:`draw_gusts`), as ``update_wind`` makes it at SITL's
  physics rate (SIM_RATE_HZ, 1200 Hz), only in the air: a horizontal and a vertical speed, each an
  IIR ``x = 0.98 x + 10 T n (1 - 0.98)`` on a standard normal ``n`` (``rand_normal(0, 1)``), whose
  steady standard deviation is ``0.2 T / sqrt(1 - 0.98^2) = 1.005 T`` with a correlation time of
  50 physics steps (0.04 s); the horizontal one blows towards ``turbulence_azimuth``, which
  ``+= 2 * rand()`` (degrees; glibc's rand() is 0..2^31-1 and the int product wraps) moves by a
  whole random number of degrees every step: uniform and independent from step to step, drawn
  here as uniform. So the horizontal gust is white at 1200 Hz (each axis ``T / sqrt(2)``) and the
  vertical one is red. This mock ticks at 10 Hz: each tick draws its 120 physics steps' gusts
  (the IIR carried from tick to tick, frozen on the ground) and pushes with the mean of their
  drag (:func:`gust_push_m_s2`), not with the drag of one held sample: a white gust held for a
  whole tick would shake the copter ~5 times as hard horizontally as SITL's (measured, docs/MODEL.md).
* What it does: the frame's drag acts on the airspeed (``velocity_air_ef = velocity_ef - wind``),
  so the wind adds ``drag(v - wind) - drag(v)`` (:func:`mock_autopilot.energy.drag_n`) to the
  forces the velocity loop already balances. ArduCopter's velocity PI (PSC_VELXY_P 2, _I 1;
  vertical through PSC_ACCZ P 0.5, I 1) pushes back with an integral that reaches the steady push
  in about P/I seconds (2 s horizontal, 0.5 s vertical): a step of wind first carries the copter off
  its commanded velocity, then the copter holds it again, tilted into the wind.
* The tilt limit is on airspeed: a velocity setpoint whose airspeed would pass the ANGLE_MAX
  ceiling (10.3 m/s at 30 deg) is flown at the ceiling's airspeed, so a 10 m/s setpoint into an
  8 m/s headwind makes ~2.3 m/s over the ground.
* Energy: the battery (:mod:`mock_autopilot.battery`) draws for the thrust at the airspeed (the
  steady wind plus the tick's mean gust).

All off (no draw from the random stream, no change to any number) while SIM_WIND_SPD and
SIM_WIND_TURB are 0.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from mock_autopilot import energy

#: Time for ArduCopter's velocity integral to take up a steady push (s): PSC_VELXY_P / PSC_VELXY_I,
#: and the vertical loop's PSC_ACCZ_P / PSC_ACCZ_I.
_INTEGRAL_S = np.array([2.0, 2.0, 0.5])
#: SITL's physics rate (SIM_RATE_HZ's default on the SITL board, Hz): the rate its turbulence is drawn at
SITL_PHYSICS_HZ = 1200.0
#: ``update_wind``'s turbulence filter: ``x = IIR x + SCALE T n (1 - IIR)``
TURB_IIR, TURB_SCALE = 0.98, 10.0


class WindModel:
    """SITL's wind on one vehicle: the disturbance row of the dynamics target and the airspeed limit."""

    def _wind_init(self) -> None:
        self.wind_gust_ned_m_s = np.zeros(3)   # the tick's mean turbulence (m/s, NED), redrawn each tick
        self.wind_turb_iir_m_s = np.zeros((1, 2))   # SITL's turbulence speeds (horizontal, vertical), kept
        self.wind_comp_m_s2 = np.zeros(3)      # the velocity loop's integral against the wind

    def wind_on(self) -> bool:
        return self.params["SIM_WIND_SPD"] > 0.0 or self.params["SIM_WIND_TURB"] > 0.0

    def wind_ned_m_s(self) -> np.ndarray:
        """The wind where the vehicle is (m/s, NED, the direction it blows towards), the tick's mean gust included."""
        if not self.wind_on():
            return np.zeros(3)
        return self._steady_wind_ned_m_s() + self.wind_gust_ned_m_s

    def _steady_wind_ned_m_s(self) -> np.ndarray:
        p = self.params
        height = max(-float(self._pos()[2]) + float(self.home_ned_m[2]), 0.0)
        return wind_at_height_ned(float(p["SIM_WIND_SPD"]), float(p["SIM_WIND_DIR"]), height, int(p["SIM_WIND_T"]),
                                  float(p["SIM_WIND_T_ALT"]), float(p["SIM_WIND_T_COEF"]))

    def _wind_tick(self, dt_us: int) -> None:
        """Draw this tick's gusts, update the loop's integral, write the disturbance row, cap airspeed."""
        row = self.target.disturbance_m_s2
        if row is None:
            return
        if not self.wind_on() or not self.armed or self.land_complete:
            row[self.index] = 0.0
            self.wind_comp_m_s2[:] = 0.0
            self.wind_gust_ned_m_s[:] = 0.0     # SITL adds none on the ground (its IIR stays as it was)
            return
        steady = self._steady_wind_ned_m_s()
        vel = np.asarray(self._vel(), dtype=np.float64).reshape(1, 3)
        turb = float(self.params["SIM_WIND_TURB"])
        if turb > 0.0:
            gusts = draw_gusts(self.wind_turb_iir_m_s, turb, physics_steps(dt_us * 1e-6), (self.rng,))
            self.wind_gust_ned_m_s[:] = gusts[0].mean(axis=0)
            push = gust_push_m_s2(vel, steady.reshape(1, 3), gusts)[0]
        else:
            self.wind_gust_ned_m_s[:] = 0.0    # SIM_WIND_TURB set back to 0 in flight: no gust left over
            push = wind_push_m_s2(vel, steady + self.wind_gust_ned_m_s)[0]   # (+ its zeros: as ever, to the bit)
        integral_step(self.wind_comp_m_s2, push, dt_us * 1e-6)
        row[self.index] = push - self.wind_comp_m_s2
        self._airspeed_ceiling(steady + self.wind_gust_ned_m_s)

    def _airspeed_ceiling(self, wind: np.ndarray) -> None:
        """Scale a velocity setpoint so that its airspeed stays within the tilt ceiling."""
        i = self.index
        if not math.isnan(float(self.target.position_ned_m[i, 0])):
            return                                      # position modes: their own speed limit
        v = self.target.velocity_ned_m_s[i, :2]
        self.target.velocity_ned_m_s[i, :2] = v * airspeed_scale(v, wind[:2], self.dyn_params.speed_max_h_m_s)


# -- the pure parts, shared with the in-process engine (bridge/models/wind.py): one copy ----------


def wind_at_height_ned(speed_m_s: float, from_deg: float, height_m: float, kind: int = 0, top_m: float = 60.0,
                       coef: float = 0.01) -> np.ndarray:
    """``(3,)`` SITL's steady wind (m/s, NED, where it blows towards) at ``height_m`` above home:
    SIM_WIND_SPD ``speed_m_s`` from SIM_WIND_DIR ``from_deg``, profile SIM_WIND_T ``kind`` below
    SIM_WIND_T_ALT ``top_m`` (SIM_WIND_T_COEF ``coef`` for the linear one)."""
    speed = max(float(speed_m_s), 0.0)
    if kind == 0 and height_m < top_m:
        speed *= math.sqrt(max(height_m / top_m, 0.0)) if top_m > 0 else 1.0
    elif kind == 2:
        speed = max(speed + (height_m - top_m) * coef, 0.0)
    frm = math.radians(float(from_deg))
    return np.array([-math.cos(frm) * speed, -math.sin(frm) * speed, 0.0])


def wind_push_m_s2(vel_ned_m_s: np.ndarray, wind_ned_m_s: np.ndarray) -> np.ndarray:
    """``(n, 3)`` acceleration (m/s^2) the wind adds: the frame's drag on the airspeed less the drag
    the velocity loop already balances, per kg."""
    vel = np.asarray(vel_ned_m_s, dtype=np.float64).reshape(-1, 3)
    push = energy.drag_n(vel, energy.HOVER_THRUST_N) - energy.drag_n(vel - wind_ned_m_s, energy.HOVER_THRUST_N)
    return push / energy.MASS_KG


def integral_step(comp_m_s2: np.ndarray, push_m_s2: np.ndarray, dt_s: float) -> None:
    """The velocity loop's integral taking up the push over ``dt_s`` (in place, ``(3,)`` or ``(n, 3)``)."""
    comp_m_s2 += (push_m_s2 - comp_m_s2) * np.minimum(dt_s / _INTEGRAL_S, 1.0)


def airspeed_scale(v_xy_m_s: np.ndarray, w_xy_m_s: np.ndarray, vmax_m_s: float) -> float:
    """Factor (0-1) for a horizontal velocity setpoint so its airspeed stays within ``vmax_m_s``."""
    v, w = np.asarray(v_xy_m_s, dtype=np.float64), np.asarray(w_xy_m_s, dtype=np.float64)
    if math.hypot(v[0] - w[0], v[1] - w[1]) <= vmax_m_s:
        return 1.0
    vv, vw, ww = float(v @ v), float(v @ w), float(w @ w)
    disc = vw * vw - vv * (ww - vmax_m_s * vmax_m_s)
    s = (vw + math.sqrt(disc)) / vv if disc >= 0.0 and vv > 0.0 else 0.0
    return min(max(s, 0.0), 1.0)


def physics_steps(tick_s: float) -> int:
    """SITL physics steps (at :data:`SITL_PHYSICS_HZ`) in a tick of ``tick_s`` seconds (at least one)."""
    return max(int(round(tick_s * SITL_PHYSICS_HZ)), 1)


@functools.lru_cache(maxsize=8)
def _iir_weights(steps: int) -> tuple[np.ndarray, np.ndarray]:
    """``(p, q)``, ``(steps,)`` each: ``x = TURB_IIR x + u`` run for ``steps`` steps is
    ``x_k = p_k (x_0 + cumsum(q u)_k)`` with ``p_k = TURB_IIR^k``, ``q_j = TURB_IIR^-j`` (k, j from 1;
    0.98^-120 is 11: no precision lost), an O(steps) sum for a tick's 120 steps."""
    k = np.arange(1, steps + 1, dtype=np.float64)
    return TURB_IIR ** k, TURB_IIR ** -k


def draw_gusts(iir_m_s: np.ndarray, turb_m_s: float, steps: int, rngs) -> np.ndarray:
    """``(n, steps, 3)`` SITL's turbulence (m/s, NED, where it blows towards) on ``n`` vehicles over
    ``steps`` physics steps of SIM_WIND_TURB ``turb_m_s`` (``Aircraft::update_wind``, module doc).

    Args:
        iir_m_s: ``(n, 2)`` each vehicle's horizontal and vertical speed from its last step (m/s);
            updated in place.
        turb_m_s: SIM_WIND_TURB (m/s).
        steps: physics steps (:func:`physics_steps`).
        rngs: ``n`` generators, one per vehicle: each gives ``steps`` uniforms (the azimuths), then
            ``2 * steps`` standard normals (the speeds' inputs), whatever the other vehicles do.
    """
    n = len(rngs)
    az, nrm = np.empty((n, steps)), np.empty((n, 2, steps))
    for i, rng in enumerate(rngs):
        az[i] = rng.uniform(0.0, 2.0 * math.pi, steps)
        nrm[i] = rng.standard_normal((2, steps))
    p, q = _iir_weights(steps)
    u = nrm * (TURB_SCALE * float(turb_m_s) * (1.0 - TURB_IIR))
    x = p * (iir_m_s[:, :, None] + np.cumsum(u * q, axis=-1))        # (n, 2, steps): horizontal, vertical
    iir_m_s[:] = x[:, :, -1]
    h, v = x[:, 0], x[:, 1]
    # update_wind adds (cos az h, sin az h, v) to the wind it then negates (the sense the AHRS wants)
    return -np.stack((np.cos(az) * h, np.sin(az) * h, v), axis=-1)


def gust_push_m_s2(vel_ned_m_s: np.ndarray, steady_ned_m_s: np.ndarray, gusts_ned_m_s: np.ndarray) -> np.ndarray:
    """``(n, 3)`` the mean over a tick's physics steps of the push (:func:`wind_push_m_s2`) of the
    steady wind ``(n, 3)`` plus each step's gust ``(n, steps, 3)``, at velocities ``(n, 3)``."""
    g = np.asarray(gusts_ned_m_s, dtype=np.float64)
    n, steps = g.shape[0], g.shape[1]
    vel = np.asarray(vel_ned_m_s, dtype=np.float64).reshape(n, 1, 3)
    wind = np.asarray(steady_ned_m_s, dtype=np.float64).reshape(n, 1, 3) + g
    push = wind_push_m_s2(np.broadcast_to(vel, g.shape).reshape(-1, 3), wind.reshape(-1, 3))
    return push.reshape(n, steps, 3).mean(axis=1)
