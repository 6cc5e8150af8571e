"""The wind on a whole fleet, as the bundled mock flies it (``world.wind_m_s``, ``world.wind_dir_deg``,
``world.wind_turb_m_s``).

The physics is the mock's (:mod:`mock_autopilot.wind`: ArduPilot SITL's SIM_WIND_* steady wind and
height profile, its SIM_WIND_TURB turbulence, the frame's drag on the airspeed as a push,
ArduCopter's velocity integral taking it up, the tilt ceiling on airspeed), one copy for both sides;
this class only holds the fleet's state between ticks (the integral, ``(U, 3)``; the turbulence's
two IIR speeds, ``(U, 2)``; each UAV's gust stream) and calls it per UAV. The height profile is
given (the in-process engine passes the mock's SIM_WIND_T, SIM_WIND_T_ALT and SIM_WIND_T_COEF
defaults).

Gusts (``turb_m_s`` > 0): each tick draws SITL's turbulence at its 1200 Hz physics rate for every
airborne UAV from that UAV's own stream (:func:`gust_rngs`: ``SeedSequence(seed, spawn_key=(6,))``,
one child per UAV, so one seed fixes the whole run and a UAV's gusts do not depend on the others')
and pushes with the mean drag of those gusts (:func:`mock_autopilot.wind.draw_gusts`,
:func:`~mock_autopilot.wind.gust_push_m_s2`), exactly as the mock's tick does; the tilt ceiling
takes the tick's mean gust. At ``turb_m_s`` 0 nothing is drawn and every number is as without it.

Units: m/s, m/s^2, m, s; NED (z down), the direction the wind blows towards.
"""

from __future__ import annotations

import math

import numpy as np

from mock_autopilot.wind import (
    airspeed_scale,
    draw_gusts,
    gust_push_m_s2,
    integral_step,
    physics_steps,
    wind_at_height_ned,
    wind_push_m_s2,
)

#: heights whose wind :meth:`FleetWind.at` keeps (then it starts again)
_AT_CACHE = 256
#: spawn_key of the gusts' streams: the seventh child of the run's SeedSequence (0-3: bridge.run.streams'
#: roles, 4: the sitl path's, 5: the operation's losses and relief radio)
GUST_STREAMS_KEY = 6


def gust_rngs(seed: int, n: int) -> list[np.random.Generator]:
    """``n`` UAVs' gust streams of a run with seed ``seed`` (one each; UAV ``i``'s is child ``i``)."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed, spawn_key=(GUST_STREAMS_KEY,)).spawn(n)]


class FleetWind:
    """SITL's wind on ``n`` UAVs.

    Args:
        speed_m_s: ``world.wind_m_s``.
        from_deg: ``world.wind_dir_deg`` (where it blows from, as SIM_WIND_DIR).
        n: number of UAVs.
        profile: ``(SIM_WIND_T, SIM_WIND_T_ALT m, SIM_WIND_T_COEF 1/s)``, the height profile.
        turb_m_s: ``world.wind_turb_m_s`` (SIM_WIND_TURB, m/s); 0: no gusts.
        seed: the run's seed, for the gusts' streams (:func:`gust_rngs`; needed when ``turb_m_s`` > 0).
    """

    def __init__(self, speed_m_s: float, from_deg: float, n: int, profile: tuple[int, float, float],
                 turb_m_s: float = 0.0, seed: int | None = None) -> None:
        self.speed_m_s, self.from_deg = float(speed_m_s), float(from_deg)
        self.turb_m_s = float(turb_m_s)
        self._profile = (int(profile[0]), float(profile[1]), float(profile[2]))
        self.comp_m_s2 = np.zeros((n, 3))
        self.gust_m_s = np.zeros((n, 3))       # each UAV's mean gust over the last tick (0 on the ground)
        self.turb_iir_m_s = np.zeros((n, 2))   # SITL's turbulence speeds (horizontal, vertical), frozen on the ground
        if self.turb_m_s > 0.0 and seed is None:
            raise ValueError("FleetWind: gusts need the run's seed for their streams")
        self._rngs = gust_rngs(seed, n) if self.turb_m_s > 0.0 else []
        # the wind at each height asked for lately: UAVs on station (kinematic), on the ground and
        # climbing share a few heights step after step; emptied when it grows (multicopters' vary)
        self._at: dict[float, np.ndarray] = {}

    @property
    def on(self) -> bool:
        return self.speed_m_s > 0.0 or self.turb_m_s > 0.0

    def at(self, height_m: np.ndarray) -> np.ndarray:
        """``(n, 3)`` the wind at each UAV's height above the base (m)."""
        heights = np.asarray(height_m, dtype=np.float64).reshape(-1).tolist()
        if len(self._at) > _AT_CACHE:
            self._at.clear()
        rows = []
        for h in heights:
            key = h if h != 0.0 else str(h)  # 0.0 and -0.0 are one float key, not one wind (its zeros' sign)
            row = self._at.get(key)
            if row is None:
                row = self._at[key] = wind_at_height_ned(self.speed_m_s, self.from_deg, h, *self._profile)
            rows.append(row)
        return np.array(rows).reshape(-1, 3)

    def tick(self, vel_ned_m_s: np.ndarray, wind_ned_m_s: np.ndarray, airborne: np.ndarray, dt_s: float) -> np.ndarray:
        """``(n, 3)`` the disturbance row for this tick of ``dt_s`` (push less the loop's integral; 0 on
        the ground), the steady wind ``wind_ned_m_s`` (:meth:`at`) plus, with gusts, this tick's."""
        ground = ~np.asarray(airborne, dtype=bool)
        if self.turb_m_s > 0.0:
            push = self._gust_push(vel_ned_m_s, wind_ned_m_s, ~ground, dt_s)
        else:
            push = wind_push_m_s2(vel_ned_m_s, wind_ned_m_s)
        integral_step(self.comp_m_s2, push, dt_s)
        self.comp_m_s2[ground] = 0.0
        out = push - self.comp_m_s2
        out[ground] = 0.0
        return out

    def _gust_push(self, vel: np.ndarray, wind: np.ndarray, air: np.ndarray, dt_s: float) -> np.ndarray:
        """The push with this tick's gusts for the airborne UAVs (their streams drawn, in UAV order)."""
        vel, wind = np.asarray(vel, dtype=np.float64), np.asarray(wind, dtype=np.float64)
        push = wind_push_m_s2(vel, wind)
        self.gust_m_s[:] = 0.0
        rows = np.flatnonzero(air)
        if rows.size:
            iir = self.turb_iir_m_s[rows]
            gusts = draw_gusts(iir, self.turb_m_s, physics_steps(dt_s), [self._rngs[i] for i in rows])
            self.turb_iir_m_s[rows] = iir
            self.gust_m_s[rows] = gusts.mean(axis=1)
            push[rows] = gust_push_m_s2(vel[rows], wind[rows], gusts)
        return push

    def cap(self, command_ned_m_s: np.ndarray, wind_ned_m_s: np.ndarray, vmax_m_s: float) -> None:
        """Scale each horizontal setpoint (in place) so that its airspeed (in the steady wind
        ``wind_ned_m_s`` plus the last tick's mean gust) stays within the tilt ceiling."""
        if self.turb_m_s > 0.0:
            wind_ned_m_s = wind_ned_m_s + self.gust_m_s
        # airspeed_scale's own first test, on plain floats: a setpoint within the ceiling (nearly
        # every one, every tick) is flown as it is (its scale is 1.0)
        for i, (v, w) in enumerate(zip(command_ned_m_s[:, :2].tolist(), wind_ned_m_s[:, :2].tolist())):
            if math.hypot(v[0] - w[0], v[1] - w[1]) > vmax_m_s:
                command_ned_m_s[i, :2] *= airspeed_scale(command_ned_m_s[i, :2], wind_ned_m_s[i, :2], vmax_m_s)
