"""Energy of a multicopter as ArduCopter SITL's quad spends it: current from what the UAVs do, what is left.

Pure and vectorised (numpy only, no I/O): whole fleets per call, for the in-process engine. The
only state is a memo of the last few answers by their exact inputs (a fleet that holds still, a
static layout on station and the spares on the ground, asks the same question at every step).
The physics is the bundled mock's (``mock_autopilot/energy.py``: SITL's SIM_Frame current
``power_factor * thrust / V`` with its body and momentum drag, one copy for both sides), so a run
in process and a sitl run against the mocks spend the same energy for the same flight.

Units: speeds m/s, accelerations m/s^2 (NED, z down), currents A, charges mAh, energies Wh,
voltages V, times s.
"""

from __future__ import annotations

import numpy as np

# The one copy of the SITL quad's energy physics, owned by the mock (it imports nothing of survnet).
from mock_autopilot.energy import ARMED_IDLE_A, MAX_VOLTAGE_V, current_a, motor_thrust_n

__all__ = ["current_from_motion_a", "current_from_speed_a", "discharge_mah", "remaining_pct", "endurance_s"]


def current_from_motion_a(velocity_ned_m_s: np.ndarray, accel_ned_m_s2: np.ndarray | None = None,
                          wind_ned_m_s: np.ndarray | None = None, voltage_v: float = MAX_VOLTAGE_V,
                          airborne: np.ndarray | bool = True, armed: np.ndarray | bool = True) -> np.ndarray:
    """Battery current (A, ``(n,)``) of ``n`` UAVs from their motion.

    Args:
        velocity_ned_m_s: ``(n, 3)`` ground velocity (m/s, NED).
        accel_ned_m_s2: ``(n, 3)`` acceleration (m/s^2, NED); None = steady flight (zeros).
        wind_ned_m_s: ``(3,)`` or ``(n, 3)`` wind, the direction it blows towards (m/s); None = still air.
        voltage_v: pack voltage (V; SITL's quad holds SIM_BATT_VOLTAGE, 12.6).
        airborne: ``(n,)`` or scalar; on the ground an armed UAV draws the idle current.
        armed: ``(n,)`` or scalar; disarmed draws 0.
    """
    v = np.asarray(velocity_ned_m_s, dtype=np.float64).reshape(-1, 3)
    key = (v.tobytes(), _key(accel_ned_m_s2), _key(wind_ned_m_s), _key(voltage_v), _key(airborne), _key(armed))
    amps = _MEMO.get(key)
    if amps is None:
        amps = _current_a(v, accel_ned_m_s2, wind_ned_m_s, voltage_v, airborne, armed)
        if len(_MEMO) >= _MEMO_SIZE:
            _MEMO.clear()
        _MEMO[key] = amps
    return amps.copy()


#: :func:`current_from_motion_a`'s answers by their exact inputs (bytes), at most this many
_MEMO: dict[tuple, np.ndarray] = {}
_MEMO_SIZE = 8


def _key(x) -> tuple | bool | None:
    """An argument of :func:`current_from_motion_a` as a memo key part: its exact value."""
    if x is None or x is True or x is False:
        return x
    arr = np.asarray(x)
    return arr.dtype.str, arr.shape, arr.tobytes()


def _current_a(v: np.ndarray, accel_ned_m_s2, wind_ned_m_s, voltage_v, airborne, armed) -> np.ndarray:
    """:func:`current_from_motion_a` computed (``v`` already ``(n, 3)`` float64)."""
    a = np.zeros_like(v) if accel_ned_m_s2 is None else np.asarray(accel_ned_m_s2, dtype=np.float64).reshape(-1, 3)
    air = v if wind_ned_m_s is None else v - np.asarray(wind_ned_m_s, dtype=np.float64)
    if airborne is True and armed is True:  # every UAV flying (no mask: the same numbers, fewer calls)
        return current_a(motor_thrust_n(a, air), voltage_v)
    flying = np.asarray(airborne, dtype=bool)
    # one flag per UAV (np.broadcast_to costs more than the physics on a fleet of a few)
    if flying.shape != (v.shape[0],):
        flying = np.full(v.shape[0], bool(flying)) if flying.ndim == 0 else np.broadcast_to(flying, (v.shape[0],))
    amps = current_a(motor_thrust_n(a, air, flying), voltage_v, armed)
    on_ground = np.asarray(armed, dtype=bool) & ~flying
    return np.where(on_ground, ARMED_IDLE_A, amps)


def current_from_speed_a(speed_h_m_s: np.ndarray | float, climb_m_s: np.ndarray | float = 0.0,
                         voltage_v: float = MAX_VOLTAGE_V) -> np.ndarray:
    """Steady-flight current (A) at horizontal speed ``speed_h_m_s`` and climb rate ``climb_m_s``
    (m/s, up positive), in still air; broadcasts like numpy."""
    s, c = np.broadcast_arrays(np.asarray(speed_h_m_s, dtype=np.float64), np.asarray(climb_m_s, dtype=np.float64))
    vel = np.stack([s.ravel(), np.zeros(s.size), -c.ravel()], axis=1)
    return current_from_motion_a(vel, voltage_v=voltage_v).reshape(s.shape)


def discharge_mah(current: np.ndarray, dt_s: float) -> np.ndarray:
    """Charge drawn in ``dt_s`` seconds at ``current`` A (mAh): ``I dt / 3.6``, as AP_BattMonitor integrates."""
    return np.asarray(current, dtype=np.float64) * (float(dt_s) / 3.6)


def remaining_pct(consumed_mah: np.ndarray, capacity_mah: float) -> np.ndarray:
    """AP_BattMonitor's remaining capacity (%, float, clipped to 0-100) of BATT_CAPACITY ``capacity_mah``."""
    cap = max(float(capacity_mah), 1e-9)
    return np.clip(100.0 * (cap - np.asarray(consumed_mah, dtype=np.float64)) / cap, 0.0, 100.0)


def endurance_s(capacity_mah: float, current: np.ndarray | float) -> np.ndarray:
    """Seconds a full ``capacity_mah`` pack lasts at a steady ``current`` (A)."""
    return float(capacity_mah) * 3.6 / np.maximum(np.asarray(current, dtype=np.float64), 1e-9)
