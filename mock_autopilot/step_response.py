"""Step-response figures of the dynamics model next to the measured ArduCopter 4.7 figures.

Used by the unit tests (each figure within 10 %) and by benchmarks/mock_step_response.py.
Times are seconds from the moment the new setpoint is first sent (10 Hz stream, hovering).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mock_autopilot import dynamics as dyn

#: Measured on ArduCopter V4.7.0-dev SITL (quad, default params), velocity-only setpoints.
MEASURED: dict[str, float] = {
    "delay_s": 0.33,            # dead time before the response starts
    "t63_5_s": 1.58,            # 0 -> 5 m/s
    "t90_5_s": 2.33,
    "t63_10_s": 2.94,           # 0 -> 10 m/s
    "zero_cross_s": 2.36,       # +5 -> -5 m/s
    "peak_accel_m_s2": 2.5,     # WPNAV_ACCEL 250 cm/s^2
    "overshoot_frac": 0.015,
    "timeout_decel_start_s": 3.3,   # GUID_TIMEOUT 3: last velocity held, then decelerate
    "timeout_below_0p1_s": 5.9,
}


@dataclass(frozen=True)
class Trace:
    """A simulated response: time (s) and north velocity (m/s) and acceleration (m/s^2)."""

    t_s: np.ndarray
    v_m_s: np.ndarray
    a_m_s2: np.ndarray


def simulate_step(params: dyn.DynamicsParams, v_from_m_s: float, v_to_m_s: float,
                  duration_s: float = 12.0, hold_s: float | None = None,
                  sample_hz: float = 50.0) -> Trace:
    """Hover at v_from (settled), then command v_to north at t=0 (and 0 after hold_s)."""
    state = dyn.initial_state(np.array([[0.0, 0.0, -20.0]]), params=params)
    hover = dyn.velocity_target(np.array([[v_from_m_s, 0.0, 0.0]]))
    state = dyn.advance(state, hover, 20.0, params)
    dt = 1.0 / sample_hz
    n = int(round(duration_s * sample_hz))
    t = np.arange(1, n + 1) * dt
    v = np.empty(n)
    a = np.empty(n)
    for k in range(n):
        cmd = v_to_m_s if hold_s is None or t[k] - dt < hold_s else 0.0
        state = dyn.advance(state, dyn.velocity_target(np.array([[cmd, 0.0, 0.0]])), dt, params)
        v[k] = state.velocity_ned_m_s[0, 0]
        a[k] = state.accel_ned_m_s2[0, 0]
    return Trace(t, v, a)


def _first_time(t: np.ndarray, cond: np.ndarray) -> float:
    idx = np.flatnonzero(cond)
    return float(t[idx[0]]) if idx.size else float("nan")


def figures(params: dyn.DynamicsParams) -> dict[str, float]:
    """The model's values for every key of MEASURED."""
    s5 = simulate_step(params, 0.0, 5.0)
    s10 = simulate_step(params, 0.0, 10.0, duration_s=15.0)
    rev = simulate_step(params, 5.0, -5.0)
    # GUID_TIMEOUT: the autopilot holds the last velocity for the timeout, then commands zero;
    # the simulated trace is measured from the last setpoint, as in SITL.
    timeout_s = 3.0
    to = simulate_step(params, 5.0, 5.0, duration_s=10.0, hold_s=timeout_s)
    decel = to.v_m_s < 5.0 - 0.05
    return {
        "delay_s": _first_time(s5.t_s, s5.v_m_s > 0.05),
        "t63_5_s": _first_time(s5.t_s, s5.v_m_s >= 0.632 * 5.0),
        "t90_5_s": _first_time(s5.t_s, s5.v_m_s >= 0.9 * 5.0),
        "t63_10_s": _first_time(s10.t_s, s10.v_m_s >= 0.632 * 10.0),
        "zero_cross_s": _first_time(rev.t_s, rev.v_m_s <= 0.0),
        "peak_accel_m_s2": float(np.max(np.abs(s5.a_m_s2))),
        "overshoot_frac": float(max(np.max(s5.v_m_s) - 5.0, 0.0) / 5.0),
        "timeout_decel_start_s": _first_time(to.t_s, decel),
        "timeout_below_0p1_s": _first_time(to.t_s, (to.t_s > timeout_s) & (to.v_m_s < 0.1)),
    }
