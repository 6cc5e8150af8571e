"""The PX4 profile's flight model: PX4 v1.15.2 SIH's velocity response, fitted, on the shared
dynamics core (mock_autopilot.dynamics; ArduCopter's parameters are untouched)."""

from __future__ import annotations

import dataclasses
import math

from mock_autopilot.dynamics import DynamicsParams, speed_ceiling_m_s

#: The PX4 profile's model, fitted (Nelder-Mead) to two 0 -> 5 -> 0 -> 3 m/s OFFBOARD traces of PX4
#: v1.15.2 SIH (benchmarks/mock_vs_px4.py, 2026-12-23): no setpoint shaping, a PI velocity loop
#: (P 2.1, I 0.34 as PX4's MPC_XY_VEL_I_ACC 0.4) with anti-windup at a 6.5 m/s^2 horizontal
#: limit, unmodelled quadratic drag 0.11/m, 0.06 s dead time. DynamicsParams.from_px4 puts the
#: parameters' values on top.
PX4_BASE = DynamicsParams(delay_s=0.06, tau_s=0.02, vel_kp_1_s=2.1, vel_ki_1_s2=0.34, drag_per_m=0.11,
                          int_max_m_s2=6.5, kv_1_s=60.0, accel_max_m_s2=60.0, jerk_max_m_s3=2000.0,
                          accel_z_max_m_s2=3.0, jerk_z_max_m_s3=8.0, kv_z_1_s=2.0,
                          speed_max_h_m_s=12.0, speed_max_z_m_s=3.0, speed_max_dn_m_s=1.5,
                          pos_kp_1_s=0.95, pos_accel_m_s2=3.0, pos_accel_z_m_s2=0.5,
                          yaw_slew_rad_s=math.radians(45.0), alt_couple_s=0.4)


def px4_dynamics(params: dict[str, float]) -> DynamicsParams:
    """The PX4 profile's model from PX4 parameter names (mock_autopilot.px4.params): fitted to
    PX4 v1.15.2 SIH's measured step response (SIM_* knobs), limited by MPC_XY_VEL_MAX,
    MPC_Z_VEL_MAX_UP/DN, MPC_XY_P, MPC_ACC_HOR (m/s^2) and MPC_YAWRAUTO_MAX (deg/s)."""
    def get(name: str, default: float, lo: float = 0.0) -> float:
        return max(float(params.get(name, default)), lo)
    return dataclasses.replace(
        PX4_BASE,
        physics_rate_hz=get("SIM_PHYS_RATE", PX4_BASE.physics_rate_hz, 5.0),
        delay_s=get("SIM_VEL_DELAY", PX4_BASE.delay_s),
        tau_s=get("SIM_VEL_TAU", PX4_BASE.tau_s, 0.01),
        int_max_m_s2=get("SIM_ACCEL", PX4_BASE.int_max_m_s2, 0.5),
        drag_per_m=get("SIM_DRAG", PX4_BASE.drag_per_m),
        vel_kp_1_s=get("SIM_VEL_KP", PX4_BASE.vel_kp_1_s, 0.05),
        vel_ki_1_s2=get("SIM_VEL_KI", PX4_BASE.vel_ki_1_s2, 1e-6),
        alt_couple_s=get("SIM_ALT_COUPLE", PX4_BASE.alt_couple_s),
        gust_std_m_s2=get("SIM_GUST_STD", 0.0),
        speed_max_h_m_s=min(get("MPC_XY_VEL_MAX", 12.0, 0.5),
                            speed_ceiling_m_s(get("MPC_TILTMAX_AIR", 45.0))),
        speed_max_z_m_s=get("MPC_Z_VEL_MAX_UP", 3.0, 0.1),
        speed_max_dn_m_s=get("MPC_Z_VEL_MAX_DN", 1.5, 0.1),
        pos_kp_1_s=get("MPC_XY_P", PX4_BASE.pos_kp_1_s, 0.05),
        pos_accel_m_s2=get("MPC_ACC_HOR", PX4_BASE.pos_accel_m_s2, 0.1),
        yaw_slew_rad_s=math.radians(get("MPC_YAWRAUTO_MAX", 45.0, 1.0)))
