"""Energy of ArduCopter SITL's simulated quad, as pure vectorised functions (no I/O, no state).

ArduCopter SITL (``--model quad``, no frame JSON) draws its battery current from the thrust its
motors make: ``SIM_Motor::calculate_forces`` sets ``current = power_factor * |motor_thrust| / V``
with ``power_factor = refCurrent * refVoltage / (mass * g)`` (``SIM_Frame::init``), so hovering
costs ``refCurrent * refVoltage / V`` and anything that needs more thrust (climbing, accelerating,
the tilt that balances drag in cruise or in a headwind) costs more in proportion. Drag is the
frame's body drag (``areaCd``, fitted in ``SIM_Frame::init`` from the reference test: 15.08 m/s at
45 deg) plus each rotor's momentum drag (``mdrag_coef``, linear in airspeed, ``sqrt(thrust)``).

The quad's default model has ``battCapacityAh = 0``: SITL's battery then holds SIM_BATT_VOLTAGE
(12.6 V) whatever it has given (``SIM_Battery::set_current``), and only AP_BattMonitor's
integrated mAh against BATT_CAPACITY runs down. With a capacity (a frame JSON's battCapacityAh;
here SIM_BATT_CAP_AH) the resting voltage follows SIM_Battery's state-of-charge table, less
``current * 0.01 ohm``.

Both the mock (per vehicle, at its battery monitor's 10 Hz) and the in-process engine
(``bridge/models/energy.py``, whole fleets at once) call these functions: one model.
"""

from __future__ import annotations

import math

import numpy as np

GRAVITY_M_S2 = 9.80665

# SIM_Frame's default model (SITL/SIM_Frame.h, struct Model), the "quad" frame.
MASS_KG = 3.0
REF_SPEED_M_S = 15.08
REF_ANGLE_DEG = 45.0
REF_VOLTAGE_V = 12.09
REF_CURRENT_A = 29.3
REF_ALT_M = 593.0
BATT_RESISTANCE_OHM = 0.01        # refBatRes
MAX_VOLTAGE_V = 4.2 * 3           # maxVoltage, also SIM_BATT_VOLTAGE's default
DISC_AREA_M2 = 0.385
MDRAG_COEF = 0.2
NUM_MOTORS = 4
#: Home altitude of survnet's and ArduPilot's default SITL location (CMAC, m AMSL).
HOME_ALT_M = 584.0

HOVER_THRUST_N = MASS_KG * GRAVITY_M_S2
#: W per N of motor thrust (SIM_Frame::init power_factor): 12.04.
POWER_PER_N = REF_CURRENT_A * REF_VOLTAGE_V / HOVER_THRUST_N


def air_density_kg_m3(alt_amsl_m: float) -> float:
    """ISA troposphere density (kg/m^3) at ``alt_amsl_m`` (AP_Baro::get_air_density_for_alt_amsl)."""
    temp_k = 288.15 - 0.0065 * alt_amsl_m
    return 1.225 * (temp_k / 288.15) ** 4.2559


def _area_cd_m2() -> float:
    """SIM_Frame::init: the body drag area that, with momentum drag, balances 45 deg at 15.08 m/s."""
    rho = air_density_kg_m3(REF_ALT_M)
    cos_tilt = math.cos(math.radians(REF_ANGLE_DEG))
    drag_force = MASS_KG * GRAVITY_M_S2 * math.tan(math.radians(REF_ANGLE_DEG))
    ref_thrust = MASS_KG * GRAVITY_M_S2 / cos_tilt
    momentum = cos_tilt * MDRAG_COEF * REF_SPEED_M_S * cos_tilt * math.sqrt(ref_thrust * rho * DISC_AREA_M2)
    return (drag_force - momentum) / (0.5 * rho * REF_SPEED_M_S ** 2)


#: Body drag area times Cd (m^2): 0.1745.
AREA_CD_M2 = _area_cd_m2()
#: Fitted to ArduCopter SITL's measured current (benchmarks/battery_vs_ardupilot.py, 2026-12-23:
#: 28.33 A at 5 m/s, 30.32 at 10, 29.03 hovering in 8 m/s of wind, 30.62 at 10.3 m/s airspeed):
#: the drag those currents imply is 0.87 of SIM_Frame's body drag and 0.41 of the momentum drag
#: as this module sums them (SITL applies it per motor, in body axes, on the tilted rotors).
BODY_DRAG_FIT = 0.87
MOMENTUM_DRAG_FIT = 0.41


def _drag_coefs(rho_kg_m3: float) -> tuple[float, float]:
    """The scalar factors of :func:`drag_n`'s two terms at density ``rho_kg_m3``, multiplied in the
    order its expressions multiply them (so the products are the same to the bit): the body drag's
    ``BODY_DRAG_FIT * areaCd * rho/2`` and the momentum drag's ``mdrag_coef * sqrt(rho * A/4) * 2``."""
    body = BODY_DRAG_FIT * AREA_CD_M2 * 0.5 * rho_kg_m3
    momentum = MDRAG_COEF * math.sqrt(rho_kg_m3 * DISC_AREA_M2 / NUM_MOTORS) * 2.0
    return body, momentum


_HOME_RHO_KG_M3 = air_density_kg_m3(HOME_ALT_M)
# asked for at every 10 Hz tick of every vehicle, and at every in-process step: computed once
_HOME_DRAG_COEFS = _drag_coefs(_HOME_RHO_KG_M3)


def drag_n(v_air_ned_m_s: np.ndarray, thrust_n: np.ndarray | float,
           rho_kg_m3: float = _HOME_RHO_KG_M3) -> np.ndarray:
    """Drag force (N, ``(n, 3)``, against the air-relative velocity) of the SITL quad.

    Per axis as SITL applies it (body axes, taken here as the NED axes: the tilt is small):
    ``areaCd * rho/2 * v|v|`` plus the rotors' momentum drag ``mdrag_coef * sqrt(rho * A/4)
    * v * 4 sqrt(T/4)``.

    Args:
        v_air_ned_m_s: ``(n, 3)`` velocity relative to the air (m/s, NED).
        thrust_n: ``(n,)`` or scalar total motor thrust (N) the momentum drag scales with.
        rho_kg_m3: air density.
    """
    v = np.asarray(v_air_ned_m_s, dtype=np.float64).reshape(-1, 3)
    body, momentum = _HOME_DRAG_COEFS if rho_kg_m3 == _HOME_RHO_KG_M3 else _drag_coefs(rho_kg_m3)
    return _drag_at(v, body * v * np.abs(v), momentum, thrust_n)


def _drag_at(v: np.ndarray, body_drag_n: np.ndarray, momentum: float, thrust_n: np.ndarray | float) -> np.ndarray:
    """:func:`drag_n` from its body term (``(n, 3)``, which does not depend on the thrust) and the
    momentum drag's factor: :func:`motor_thrust_n` evaluates the drag twice on one velocity."""
    if isinstance(thrust_n, float) and thrust_n > 0.0:  # one thrust for all (the wind's push: the hover's)
        t = math.sqrt(thrust_n)
    else:
        t = np.sqrt(np.maximum(np.asarray(thrust_n, dtype=np.float64), 0.0)).reshape(-1, 1)
    return body_drag_n + MOMENTUM_DRAG_FIT * (momentum * t * v)


def _row_norms(x: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(x, axis=1)`` of a real ``(n, 3)`` array, computed as numpy computes it
    (``sqrt(add.reduce(x * x, axis=1))``, the same bits) without its checks: called at every tick."""
    return np.sqrt(np.add.reduce(x * x, axis=1))


def motor_thrust_n(accel_ned_m_s2: np.ndarray, v_air_ned_m_s: np.ndarray,
                   airborne: np.ndarray | bool = True) -> np.ndarray:
    """Total motor thrust (N, ``(n,)``) that gives ``accel_ned_m_s2`` against gravity and drag.

    ``m (a - g) + drag``, its norm; the momentum drag evaluated at the thrust without it (one
    fixed-point step: under 0.3% from the converged value up to 10 m/s). 0 where not airborne
    (on the ground the mock's copter sits: the motors' idle draw is :data:`ARMED_IDLE_A`).

    Args:
        accel_ned_m_s2: ``(n, 3)`` vehicle acceleration (m/s^2, NED, z down).
        v_air_ned_m_s: ``(n, 3)`` velocity relative to the air (m/s, NED).
        airborne: ``(n,)`` bool or scalar.
    """
    a = np.asarray(accel_ned_m_s2, dtype=np.float64).reshape(-1, 3)
    need = MASS_KG * a
    need[:, 2] -= HOVER_THRUST_N
    v = np.asarray(v_air_ned_m_s, dtype=np.float64).reshape(-1, 3)
    body, momentum = _HOME_DRAG_COEFS
    body_drag = body * v * np.abs(v)   # drag_n's body term, the same at both thrusts
    t0 = _row_norms(need + _drag_at(v, body_drag, momentum, 0.0))
    t1 = _row_norms(need + _drag_at(v, body_drag, momentum, t0))
    if airborne is True:  # every UAV flying (the usual call): nothing to mask
        return t1
    return np.where(np.asarray(airborne, dtype=bool), t1, 0.0)


#: Armed on the ground the motors spin at MOT_SPIN_ARM: measured on ArduCopter SITL (A).
ARMED_IDLE_A = 0.0


def current_a(thrust_n: np.ndarray, voltage_v: np.ndarray | float, armed: np.ndarray | bool = True
              ) -> np.ndarray:
    """Battery current (A, ``(n,)``): ``POWER_PER_N * thrust / V`` while armed, 0 disarmed."""
    v = np.maximum(np.asarray(voltage_v, dtype=np.float64), 0.1)
    amps = POWER_PER_N * np.asarray(thrust_n, dtype=np.float64) / v
    if armed is True:  # every UAV armed (the usual call): nothing to mask
        return np.maximum(amps, ARMED_IDLE_A)
    return np.where(np.asarray(armed, dtype=bool), np.maximum(amps, ARMED_IDLE_A), 0.0)


# SIM_Battery.cpp soc_table: resting volts per cell against state of charge (%), full cell 4.173 V.
_SOC_VOLT_PER_CELL = np.array([4.173, 4.112, 4.085, 4.071, 4.039, 3.987, 3.943, 3.908, 3.887, 3.854,
                               3.833, 3.801, 3.783, 3.742, 3.715, 3.679, 3.636, 3.588, 3.543, 3.503,
                               3.462, 3.379, 3.296, 3.218, 3.165, 3.091, 2.977, 2.8, 2.7, 2.5, 2.3,
                               2.1, 1.9, 1.6, 1.3, 1.0, 0.6, 0.3, 0.01, 0.001])
_SOC_PCT = np.array([100, 96.15, 92.31, 88.46, 84.62, 80.77, 76.92, 73.08, 69.23, 65.38, 61.54,
                     57.69, 53.85, 50, 46.15, 42.31, 38.46, 34.62, 30.77, 26.92, 23.08, 19.23,
                     15.38, 11.54, 7.69, 3.85, 2.0, 1.5, 1.3, 1.2, 1.1, 1.0, 0.9, 0.8, 0.7, 0.6,
                     0.4, 0.2, 0.01, 0.001])


def resting_voltage_v(charge_pct: np.ndarray | float, max_voltage_v: float = MAX_VOLTAGE_V) -> np.ndarray:
    """SIM_Battery::get_resting_voltage: pack volts at ``charge_pct`` (0-100) of a full pack at
    ``max_voltage_v`` (the table interpolated, scaled from its 4.173 V full cell)."""
    cell = np.interp(np.asarray(charge_pct, dtype=np.float64), _SOC_PCT[::-1], _SOC_VOLT_PER_CELL[::-1])
    return cell / _SOC_VOLT_PER_CELL[0] * max_voltage_v


def pack_voltage_v(remaining_ah: np.ndarray | float, capacity_ah: float, current: np.ndarray | float,
                   set_voltage_v: float = MAX_VOLTAGE_V) -> np.ndarray:
    """SIM_Battery::set_current's voltage before its 10 Hz filter (V): ``set_voltage_v`` when the
    capacity is 0 (unlimited, the SITL quad's default), else the resting voltage at the charge
    left less ``current * 0.01 ohm``."""
    if capacity_ah <= 0.0:
        return np.full(np.shape(current), float(set_voltage_v))
    pct = 100.0 * np.asarray(remaining_ah, dtype=np.float64) / capacity_ah
    return resting_voltage_v(pct, set_voltage_v) - np.asarray(current, dtype=np.float64) * BATT_RESISTANCE_OHM
