"""PX4's parameter table (names, v1.15 defaults, MAVLink types) for the parameters the PX4 profile
reads, plus the mock's own SIM_* knobs (boot timeline and the fitted flight model).

Defaults are PX4 v1.15.2's (``PARAM_DEFINE_*`` at upstream 4817c061) as SITL runs them: the
posix ``rcS`` sets COM_RC_IN_MODE 1 and MAV_SYS_ID = instance + 1.
"""

from __future__ import annotations

from mock_autopilot.params import INT32, REAL32, ParamSpec, ParamTable

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("MAV_SYS_ID", 1, INT32, "MAVLink system id (SITL: instance + 1)"),
    ParamSpec("MAV_COMP_ID", 1, INT32),
    ParamSpec("SYS_AUTOSTART", 10040, INT32, "airframe: SIH quadrotor X"),
    ParamSpec("COM_RC_IN_MODE", 1, INT32, "SITL: 1 (MAVLink joystick only; none here, so no RC)"),
    ParamSpec("COM_OF_LOSS_T", 1.0, REAL32, "s without setpoints before offboard is lost"),
    ParamSpec("COM_OBL_RC_ACT", 0, INT32, "offboard loss: 0 Position, 1 Altitude, 2 Manual, 3 Return, "
                                          "4 Land, 5 Hold, 6 Terminate, 7 Disarm"),
    ParamSpec("COM_DISARM_LAND", 2.0, REAL32, "s landed before the auto-disarm (<= 0 off)"),
    ParamSpec("COM_DISARM_PRFLT", 10.0, REAL32, "s armed on the ground without a takeoff before disarm"),
    ParamSpec("COM_SPOOLUP_TIME", 1.0, REAL32, "s of motor spool-up before a takeoff climbs"),
    ParamSpec("COM_HOME_EN", 1, INT32, "set home automatically"),
    ParamSpec("NAV_DLL_ACT", 0, INT32, "GCS connection loss action (0 disabled)"),
    ParamSpec("NAV_RCL_ACT", 2, INT32, "RC loss action (ignored: no RC at arming)"),
    ParamSpec("MIS_TAKEOFF_ALT", 2.5, REAL32, "m above the ground of a takeoff without altitude"),
    ParamSpec("MPC_TKO_SPEED", 1.5, REAL32, "m/s takeoff climb below MPC_LAND_ALT1"),
    ParamSpec("MPC_TKO_RAMP_T", 3.0, REAL32, "s takeoff ramp (acceleration MPC_TKO_SPEED / this)"),
    ParamSpec("MPC_LAND_SPEED", 0.7, REAL32, "m/s final landing descent (and the failsafe descend)"),
    ParamSpec("MPC_LAND_ALT1", 10.0, REAL32, "m: above, land at MPC_Z_V_AUTO_DN"),
    ParamSpec("MPC_LAND_ALT2", 5.0, REAL32, "m: below, land at MPC_LAND_SPEED"),
    ParamSpec("MPC_LAND_ALT3", 1.0, REAL32, "m: below (SIH has a distance sensor), land at MPC_LAND_CRWL"),
    ParamSpec("MPC_LAND_CRWL", 0.3, REAL32, "m/s the last metre of a landing"),
    ParamSpec("MPC_Z_V_AUTO_UP", 3.0, REAL32, "m/s"),
    ParamSpec("MPC_Z_V_AUTO_DN", 1.5, REAL32, "m/s"),
    ParamSpec("MPC_Z_VEL_MAX_UP", 3.0, REAL32, "m/s"),
    ParamSpec("MPC_Z_VEL_MAX_DN", 1.5, REAL32, "m/s"),
    ParamSpec("MPC_XY_VEL_MAX", 12.0, REAL32, "m/s horizontal speed limit"),
    ParamSpec("MPC_XY_CRUISE", 5.0, REAL32, "m/s in AUTO (RTL)"),
    ParamSpec("MPC_ACC_HOR", 3.0, REAL32, "m/s^2 in AUTO"),
    ParamSpec("MPC_XY_ERR_MAX", 2.0, REAL32, "m: an AUTO trajectory slows as the horizontal error nears this "
                                            "(PositionSmoothing's time stretch)"),
    ParamSpec("MPC_TILTMAX_AIR", 45.0, REAL32, "deg tilt limit"),
    ParamSpec("NAV_ACC_RAD", 10.0, REAL32, "m"),
    ParamSpec("NAV_MC_ALT_RAD", 0.8, REAL32, "m: a takeoff is done this close to its altitude"),
    ParamSpec("LNDMC_TRIG_TIME", 1.0, REAL32, "s of landed conditions (three stages of a third each)"),
    ParamSpec("RTL_RETURN_ALT", 60.0, REAL32, "m above home"),
    ParamSpec("RTL_DESCEND_ALT", 30.0, REAL32, "m above home after the return"),
    ParamSpec("RTL_LAND_DELAY", 0.0, REAL32, "s at RTL_DESCEND_ALT before landing (< 0: never)"),
    ParamSpec("RTL_CONE_ANG", 45, INT32, "deg: near home the return climbs less (0 = always RTL_RETURN_ALT)"),
    # battery (lib/battery, commander; SITL's rcS sets BAT1_N_CELLS 4 and COM_LOW_BAT_ACT 2)
    ParamSpec("BAT1_CAPACITY", -1.0, REAL32, "mAh (-1: unknown, the state of charge from the volts)"),
    ParamSpec("BAT1_N_CELLS", 4, INT32, "cells in series"),
    ParamSpec("BAT1_V_EMPTY", 3.6, REAL32, "V per cell empty"),
    ParamSpec("BAT1_V_CHARGED", 4.05, REAL32, "V per cell full"),
    ParamSpec("BAT1_V_LOAD_DROP", 0.1, REAL32, "V per cell at full throttle (used without a current)"),
    ParamSpec("BAT1_R_INTERNAL", 0.005, REAL32, "ohm per cell (< 0: use BAT1_V_LOAD_DROP)"),
    ParamSpec("BAT_LOW_THR", 0.15, REAL32, "state of charge of the LOW warning"),
    ParamSpec("BAT_CRIT_THR", 0.07, REAL32, "state of charge of the CRITICAL warning"),
    ParamSpec("BAT_EMERGEN_THR", 0.05, REAL32, "state of charge of the EMERGENCY warning"),
    ParamSpec("BAT_AVRG_CURRENT", 15.0, REAL32, "A: the average current's start (time remaining)"),
    ParamSpec("COM_LOW_BAT_ACT", 2, INT32, "battery failsafe: 0 Warning, 2 Land, 3 Return then Land"),
    ParamSpec("COM_FAIL_ACT_T", 5.0, REAL32, "s in Hold before a failsafe action"),
    ParamSpec("SIM_BAT_ENABLE", 1, INT32, "battery simulator"),
    ParamSpec("SIM_BAT_DRAIN", 60.0, REAL32, "s to drain the simulated pack (armed)"),
    ParamSpec("SIM_BAT_MIN_PCT", 50.0, REAL32, "% the simulated pack stops at"),
    # The mock's own knobs (not PX4's): the boot timeline in s of vehicle time (defaults from
    # the boot profile, mock_autopilot/px4/boot.py) ...
    ParamSpec("SIM_MAV_TIME", 1.5, REAL32, "s until MAVLink starts (first HEARTBEAT, EKF origin)"),
    ParamSpec("SIM_HOME_TIME", 2.5, REAL32, "s until home is set (HOME_POSITION)"),
    ParamSpec("SIM_POS_TIME", 34.5, REAL32, "s until EKF2 fuses GPS (attitude, global position)"),
    ParamSpec("SIM_ARM_TIME", 36.0, REAL32, "s until the health checks pass (arming allowed)"),
    # ... and the flight model, fitted to PX4 SIH (docs/MOCK_AUTOPILOT.md, "PX4 profile").
    ParamSpec("SIM_PHYS_RATE", 50, INT32, "Hz physics substeps"),
    ParamSpec("SIM_VEL_DELAY", 0.06, REAL32, "s command dead time (read at start)"),
    ParamSpec("SIM_VEL_TAU", 0.02, REAL32, "s attitude lag"),
    ParamSpec("SIM_VEL_KP", 2.1, REAL32, "1/s velocity loop P gain"),
    ParamSpec("SIM_VEL_KI", 0.34, REAL32, "1/s^2 velocity loop I gain (closes the drag's gap slowly)"),
    ParamSpec("SIM_ACCEL", 6.5, REAL32, "m/s^2 horizontal acceleration limit of the loop (anti-windup)"),
    ParamSpec("SIM_DRAG", 0.11, REAL32, "1/m quadratic drag the velocity loop does not feed forward"),
    ParamSpec("SIM_ALT_COUPLE", 0.4, REAL32, "s: altitude gained per m/s of horizontal speed change"),
    ParamSpec("SIM_LAND_EXTRA", 1.0, REAL32, "s a touchdown takes to be detected beyond LNDMC_TRIG_TIME"),
    ParamSpec("SIM_TKO_LIFT", 3.2, REAL32, "s from a takeoff request (once spooled up) to lift-off"),
    ParamSpec("SIM_TKO_APPR", 0.6, REAL32, "1/s: after a takeoff, the last of the climb closes this fast"),
    ParamSpec("SIM_GUST_STD", 0.0, REAL32, "m/s^2 disturbance (wind turbulence)"),
    ParamSpec("SIM_GPS_NOISE", 0.0, REAL32, "m std of reported position"),
    ParamSpec("SIM_VEL_NOISE", 0.0, REAL32, "m/s std of reported velocity"),
    ParamSpec("SIM_HGT_WANDER", 0.13, REAL32, "m/s: EKF2's height estimate wanders (vz error std; 0 = exact). "
                                             "Measured on PX4 SIH at rest: +-0.7 m, vz +-0.35 m/s"),
    ParamSpec("SIM_XY_WANDER", 0.22, REAL32, "m: EKF2's horizontal estimate about its setpoint (per-axis std; "
                                            "0 = exact). Measured on PX4 SIH in loiter and landing: 0.14-0.45 m mean"),
    ParamSpec("SIM_SEED", 0, INT32, "seed of the noise streams"),
    ParamSpec("SIM_BAT_PHYS", 0, INT32, "mock: 1 = a power module, current from the thrust (the energy "
                                        "model), charge from BAT1_CAPACITY mAh (5000 unset)"),
)

TABLE = ParamTable(SPECS)
SYSID_PARAM = "MAV_SYS_ID"
