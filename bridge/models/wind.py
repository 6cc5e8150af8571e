"""The wind on a whole fleet, as the bundled mock flies it (``world.wind_m_s``, ``world.wind_dir_deg``).

The physics is the mock's (:mod:`mock_autopilot.wind`: ArduPilot SITL's SIM_WIND_* steady wind and
height profile, the frame's drag on the airspeed as a push, ArduCopter's velocity integral taking
it up, the tilt ceiling on airspeed), one copy for both sides; this class only holds the fleet's
state between ticks (the integral, ``(U, 3)``) and calls it per UAV. The height profile is given
(the in-process engine passes the mock's SIM_WIND_T, SIM_WIND_T_ALT and SIM_WIND_T_COEF defaults).
No gusts (SIM_WIND_TURB 0).

Units: m/s, m/s^2, m, s; NED (z down), the direction the wind blows towards.
"""

from __future__ import annotations

import math

import numpy as np

from mock_autopilot.wind import airspeed_scale, integral_step, wind_at_height_ned, wind_push_m_s2

#: heights whose wind :meth:`FleetWind.at` keeps (then it starts again)
_AT_CACHE = 256


class FleetWind:
    """SITL's steady wind on ``n`` UAVs.

    Args:
        speed_m_s: ``world.wind_m_s``.
        from_deg: ``world.wind_dir_deg`` (where it blows from, as SIM_WIND_DIR).
        n: number of UAVs.
        profile: ``(SIM_WIND_T, SIM_WIND_T_ALT m, SIM_WIND_T_COEF 1/s)``, the height profile.
    """

    def __init__(self, speed_m_s: float, from_deg: float, n: int, profile: tuple[int, float, float]) -> None:
        self.speed_m_s, self.from_deg = float(speed_m_s), float(from_deg)
        self._profile = (int(profile[0]), float(profile[1]), float(profile[2]))
        self.comp_m_s2 = np.zeros((n, 3))
        # the wind at each height asked for lately: UAVs on station (kinematic), on the ground and
        # climbing share a few heights step after step; emptied when it grows (multicopters' vary)
        self._at: dict[float, np.ndarray] = {}

    @property
    def on(self) -> bool:
        return self.speed_m_s > 0.0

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
        """``(n, 3)`` the disturbance row for this tick (push less the loop's integral; 0 on the ground)."""
        push = wind_push_m_s2(vel_ned_m_s, wind_ned_m_s)
        integral_step(self.comp_m_s2, push, dt_s)
        ground = ~np.asarray(airborne, dtype=bool)
        self.comp_m_s2[ground] = 0.0
        out = push - self.comp_m_s2
        out[ground] = 0.0
        return out

    @staticmethod
    def cap(command_ned_m_s: np.ndarray, wind_ned_m_s: np.ndarray, vmax_m_s: float) -> None:
        """Scale each horizontal setpoint (in place) so that its airspeed stays within the tilt ceiling."""
        # airspeed_scale's own first test, on plain floats: a setpoint within the ceiling (nearly
        # every one, every tick) is flown as it is (its scale is 1.0)
        for i, (v, w) in enumerate(zip(command_ned_m_s[:, :2].tolist(), wind_ned_m_s[:, :2].tolist())):
            if math.hypot(v[0] - w[0], v[1] - w[1]) > vmax_m_s:
                command_ned_m_s[i, :2] *= airspeed_scale(command_ned_m_s[i, :2], wind_ned_m_s[i, :2], vmax_m_s)
