"""Wind as ArduPilot SITL makes it (SIM_WIND_SPD, SIM_WIND_DIR, SIM_WIND_TURB, SIM_WIND_T, SIM_WIND_T_ALT).

Mixed into :class:`mock_autopilot.vehicle.Vehicle` (the ArduPilot profile); run at its 10 Hz tick.

* The wind (``Aircraft::update_wind``): SIM_WIND_SPD m/s blowing *from* SIM_WIND_DIR degrees
  (180: from the south, towards the north), scaled below SIM_WIND_T_ALT m by
  ``sqrt(height / SIM_WIND_T_ALT)`` (SIM_WIND_T 0, the square-law profile; 1: none; 2: linear with
  SIM_WIND_T_COEF) as ``SITL_State::_update_sitl_input`` does. Turbulence (SIM_WIND_TURB, m/s) adds
  a random horizontal speed in a random direction and a random vertical speed, each with
  standard deviation SIM_WIND_TURB (SITL's IIR with coefficient 0.98 at its physics rate has a
  correlation time of ~0.04 s: white at this 10 Hz), only in the air.
* What it does: the frame's drag acts on the airspeed (``velocity_air_ef = velocity_ef - wind``),
  so the wind adds ``drag(v - wind) - drag(v)`` (:func:`mock_autopilot.energy.drag_n`) to the
  forces the velocity loop already balances. ArduCopter's velocity PI (PSC_VELXY_P 2, _I 1;
  vertical through PSC_ACCZ P 0.5, I 1) pushes back with an integral that reaches the steady push
  in about P/I seconds (2 s horizontal, 0.5 s vertical): a step of wind first carries the copter off
  its commanded velocity, then the copter holds it again, tilted into the wind.
* The tilt limit is on airspeed: a velocity setpoint whose airspeed would pass the ANGLE_MAX
  ceiling (10.3 m/s at 30 deg) is flown at the ceiling's airspeed, so a 10 m/s setpoint into an
  8 m/s headwind makes ~2.3 m/s over the ground.
* Energy: the battery (:mod:`mock_autopilot.battery`) draws for the thrust at the airspeed.

All off (no draw from the random stream, no change to any number) while SIM_WIND_SPD and
SIM_WIND_TURB are 0.
"""

from __future__ import annotations

import math

import numpy as np

from mock_autopilot import energy

#: Time for ArduCopter's velocity integral to take up a steady push (s): PSC_VELXY_P / PSC_VELXY_I,
#: and the vertical loop's PSC_ACCZ_P / PSC_ACCZ_I.
_INTEGRAL_S = np.array([2.0, 2.0, 0.5])


class WindModel:
    """SITL's wind on one vehicle: the disturbance row of the dynamics target and the airspeed limit."""

    def _wind_init(self) -> None:
        self.wind_gust_ned_m_s = np.zeros(3)   # the turbulence part (m/s, NED), redrawn each tick
        self.wind_comp_m_s2 = np.zeros(3)      # the velocity loop's integral against the wind

    def wind_on(self) -> bool:
        return self.params["SIM_WIND_SPD"] > 0.0 or self.params["SIM_WIND_TURB"] > 0.0

    def wind_ned_m_s(self) -> np.ndarray:
        """The wind where the vehicle is (m/s, NED, the direction it blows towards), gusts included."""
        p = self.params
        speed = max(float(p["SIM_WIND_SPD"]), 0.0)
        if speed <= 0.0 and p["SIM_WIND_TURB"] <= 0.0:
            return np.zeros(3)
        height = max(-float(self._pos()[2]) + float(self.home_ned_m[2]), 0.0)
        return wind_at_height_ned(speed, float(p["SIM_WIND_DIR"]), height, int(p["SIM_WIND_T"]),
                                  float(p["SIM_WIND_T_ALT"]), float(p["SIM_WIND_T_COEF"])) + self.wind_gust_ned_m_s

    def _wind_tick(self, dt_us: int) -> None:
        """Draw this tick's gust, update the loop's integral, write the disturbance row, cap airspeed."""
        row = self.target.disturbance_m_s2
        if row is None:
            return
        if not self.wind_on() or not self.armed or self.land_complete:
            row[self.index] = 0.0
            self.wind_comp_m_s2[:] = 0.0
            self.wind_gust_ned_m_s[:] = 0.0
            return
        turb = float(self.params["SIM_WIND_TURB"])
        if turb > 0.0:
            az = self.rng.uniform(0.0, 2.0 * math.pi)
            h, v = self.rng.normal(0.0, turb, 2)
            self.wind_gust_ned_m_s[:] = (math.cos(az) * h, math.sin(az) * h, -v)
        wind = self.wind_ned_m_s()
        vel = np.asarray(self._vel(), dtype=np.float64).reshape(1, 3)
        push = wind_push_m_s2(vel, wind)[0]
        integral_step(self.wind_comp_m_s2, push, dt_us * 1e-6)
        row[self.index] = push - self.wind_comp_m_s2
        self._airspeed_ceiling(wind)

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
