"""Telemetry: every message the vehicle can send, its streams and their rates.

Mixed into :class:`mock_autopilot.vehicle.Vehicle`. Each message is one builder registered in
:data:`mock_autopilot.dispatch.OUTGOING` by its pymavlink id; streams
(SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM) and REQUEST_MESSAGE use the same builders.
Sensor values come from the vehicle's dynamics row.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot import codec
from mock_autopilot import dynamics as dyn
from mock_autopilot.channel import Channel
from mock_autopilot.dispatch import OUTGOING
from mock_autopilot.modes import CopterMode, GuidedSubmode, LandedState, MavResult, RtlPhase, Severity

M = mavlink2

# SYS_STATUS sensor bits (MAV_SYS_STATUS_SENSOR), the set ArduCopter SITL reports.
_GPS = M.MAV_SYS_STATUS_SENSOR_GPS
_FENCE = M.MAV_SYS_STATUS_GEOFENCE
_PREARM = M.MAV_SYS_STATUS_PREARM_CHECK
_SENSORS_BASE = 0x5771FC2F & ~(_PREARM | _FENCE)

# REQUEST_DATA_STREAM groups: ArduPilot 4.7's STREAM_*_msgs tables (GCS_MAVLink), restricted
# to the messages the mock produces. Not produced: SCALED_IMU3, SCALED_PRESSURE2/3 (one
# simulated IMU pair and baro), GPS_RTK/GPS2_*, FENCE_STATUS, POSITION_TARGET_GLOBAL_INT,
# PID_TUNING, ESC_TELEMETRY, DISTANCE_SENSOR, TERRAIN_REQUEST, MAG_CAL_*.
# EXTENDED_SYS_STATE is a mock addition to EXTRA3 (kept for existing clients).
STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: (M.MAVLINK_MSG_ID_RAW_IMU, M.MAVLINK_MSG_ID_SCALED_IMU2,
                                    M.MAVLINK_MSG_ID_SCALED_PRESSURE),
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_POWER_STATUS,
                                        M.MAVLINK_MSG_ID_MEMINFO, M.MAVLINK_MSG_ID_MISSION_CURRENT,
                                        M.MAVLINK_MSG_ID_GPS_RAW_INT,
                                        M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT),
    M.MAV_DATA_STREAM_RC_CHANNELS: (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, M.MAVLINK_MSG_ID_RC_CHANNELS),
    M.MAV_DATA_STREAM_RAW_CONTROLLER: (),                  # copter: empty
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                 M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_SIMSTATE,
                               M.MAVLINK_MSG_ID_AHRS2),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_AHRS, M.MAVLINK_MSG_ID_WIND,
                               M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_TERRAIN_REPORT,
                               M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
                               M.MAVLINK_MSG_ID_VIBRATION, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE),
}

#: Earth magnetic field (NED, gauss) the simulated compass sees: constant, roughly that of
#: the default home (SITL's CMAC, -35.36 deg).
EARTH_FIELD_NED_GAUSS = np.array([0.232, 0.052, -0.521])
#: Motor outputs (SITL quad defaults): MOT_PWM_MIN/MAX, MOT_SPIN_ARM, hover thrust.
PWM_MIN, PWM_MAX, SPIN_ARM, THST_HOVER = 1000, 2000, 0.10, 0.38


class Telemetry:
    """Message builders and stream control."""

    def build(self, msg_id: int, p: codec.Packer) -> bytes | None:
        """Pack message ``msg_id`` (a MAVLINK_MSG_ID_*) from the current state; None when
        the vehicle has no such message or cannot send it now."""
        builder = OUTGOING.get(msg_id)
        return None if builder is None else builder(self, p)

    def _row(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(position NED m, velocity NED m/s, yaw rad) of this vehicle's dynamics row."""
        st = self._state()
        i = self.index
        return st.position_ned_m[i], st.velocity_ned_m_s[i], float(st.yaw_rad[i])

    # ---- identity and status ---------------------------------------------------------------

    @OUTGOING(M.MAVLINK_MSG_ID_HEARTBEAT)
    def _b_heartbeat(self, p: codec.Packer) -> bytes:
        return p.heartbeat(self.base_mode(), int(self.mode), int(self.system_status()))

    @OUTGOING(M.MAVLINK_MSG_ID_SYS_STATUS)
    def _b_sys_status(self, p: codec.Packer) -> bytes:
        return p.sys_status(*self.sensor_bits(), 200, *self.battery_reading())

    @OUTGOING(M.MAVLINK_MSG_ID_SYSTEM_TIME)
    def _b_system_time(self, p: codec.Packer) -> bytes:
        # SITL's only clock source is its GPS: no fix, no UNIX time (measured: 0).
        no_clock = self.boot.no_gps_before_fix and not self.gps_ok
        return p.system_time(0 if no_clock else self.epoch_unix_us + self.now_us,
                             self.time_boot_ms)

    @OUTGOING(M.MAVLINK_MSG_ID_BATTERY_STATUS)
    def _b_battery_status(self, p: codec.Packer) -> bytes | None:
        # GCS_MAVLINK::send_battery_status: only a monitor whose BATT_MONITOR is the type allocated
        # at boot (none with BATT_MONITOR 0; a type set since waits for a reboot)
        if self.battery_monitor == 0 or int(self.params["BATT_MONITOR"]) != self.battery_monitor:
            return None
        v, a, rem = self.battery_reading()
        return p.battery_status(v, a, self.consumed_mah, self.consumed_wh * 36.0, rem)

    @OUTGOING(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    def _b_autopilot_version(self, p: codec.Packer) -> bytes:
        return p.autopilot_version(self.sysid)

    @OUTGOING(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)
    def _b_extended_sys_state(self, p: codec.Packer) -> bytes:
        return p.extended_sys_state(int(self.landed_state()))

    @OUTGOING(M.MAVLINK_MSG_ID_EKF_STATUS_REPORT)
    def _b_ekf_status_report(self, p: codec.Packer) -> bytes:
        return p.pack(M.MAVLink_ekf_status_report_message(self._ekf_flags(), 0.01, 0.01,
                                                           0.01, 0.01, 0.0, 0.0))

    # ---- attitude, position, home -----------------------------------------------------------

    @OUTGOING(M.MAVLINK_MSG_ID_ATTITUDE)
    def _b_attitude(self, p: codec.Packer) -> bytes:
        st = self._state()
        i = self.index
        roll, pitch = dyn.attitude_rad(st, self.dyn_params)
        return p.attitude(self.time_boot_ms, float(roll[i]), float(pitch[i]), float(st.yaw_rad[i]),
                          float(self.target.yaw_rate_rad_s[i]) if math.isnan(
                              self.target.yaw_rad[i]) else 0.0)

    @OUTGOING(M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
    def _b_gps_global_origin(self, p: codec.Packer) -> bytes | None:
        return p.gps_global_origin(self.origin, self.uptime_us) if self.origin_set else None

    @OUTGOING(M.MAVLINK_MSG_ID_HOME_POSITION)
    def _b_home_position(self, p: codec.Packer) -> bytes | None:
        if not self.home_set:
            return None
        return p.home_position(self.origin, self.home_ned_m, self.home_alt_amsl_m,
                               self.uptime_us)

    @OUTGOING(M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED)
    def _b_position_target_local_ned(self, p: codec.Packer) -> bytes | None:
        if self.mode != CopterMode.GUIDED or not self.ekf_ok:
            return None
        g = self.guided
        return p.position_target_local_ned(self.time_boot_ms, g.type_mask, g.pos_ned_m,
                                           g.vel_ned_m_s, 0.0 if math.isnan(g.yaw_rad)
                                           else g.yaw_rad, g.yaw_rate_rad_s)

    @OUTGOING(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    def _b_global_position_int(self, p: codec.Packer) -> bytes | None:
        if not self.gps_ok:
            # ArduPilot streams its never-set location (all zeros) before any GPS.
            return p.global_position_int_unknown(self.time_boot_ms) \
                if self.boot.no_gps_before_fix else None
        pos, vel, yaw = self._row()
        npos, nvel = self._noisy(pos, vel)
        # Before the EKF uses GPS, AHRS falls back to the GPS position (measured).
        return p.global_position_int(self.time_boot_ms, self.origin, npos, nvel,
                                     self.home_alt_amsl_m, yaw)

    @OUTGOING(M.MAVLINK_MSG_ID_GPS_RAW_INT)
    def _b_gps_raw_int(self, p: codec.Packer) -> bytes:
        if not self.gps_ok:
            if self.boot.no_gps_before_fix:
                return p.gps_raw_int_no_fix()
            return p.gps_raw_int(self.uptime_us, 1, self.origin, 0.0, 0.0, 0.0, 0.0, 0.0, 0)
        pos, vel, _ = self._row()
        npos, nvel = self._noisy(pos, vel)
        return p.gps_raw_int(self.uptime_us, 6, self.origin, float(npos[0]), float(npos[1]),
                             self.origin.alt_m - float(npos[2]),
                             math.hypot(nvel[0], nvel[1]), math.atan2(nvel[1], nvel[0]), 10)

    @OUTGOING(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
    def _b_local_position_ned(self, p: codec.Packer) -> bytes | None:
        if not self.ekf_ok:
            return None     # GCS_MAVLINK::send_local_position: no position, no message
        pos, vel, _ = self._row()
        npos, nvel = self._noisy(pos, vel)
        return p.local_position_ned(self.time_boot_ms, npos, nvel)

    @OUTGOING(M.MAVLINK_MSG_ID_VFR_HUD)
    def _b_vfr_hud(self, p: codec.Packer) -> bytes | None:
        if not self.ekf_ok:
            return None
        pos, vel, yaw = self._row()
        thr = 0 if not self.armed or self.land_complete else 38
        return p.vfr_hud(math.hypot(vel[0], vel[1]), yaw, thr,
                         self.origin.alt_m - float(pos[2]), -float(vel[2]))

    def _ekf_flags(self) -> int:
        """EKF_STATUS_REPORT flags: uninitialised, aligned (0xa7), using GPS (0x33f)."""
        if self.ekf_ok:
            return 0x033F
        flags = 0x0400
        since_ready_s = (self.uptime_us - self._ready_us()) * 1e-6
        for after_s, f in self.boot.ekf_align_flags:
            if self.booted and since_ready_s >= after_s:
                flags = f
        return flags

    def _yaw_rate(self) -> float:
        i = self.index
        if math.isnan(self.target.yaw_rad[i]):
            r = float(self.target.yaw_rate_rad_s[i])
            return r if math.isfinite(r) else 0.0
        return 0.0

    def _imu(self) -> tuple[float, float, float, np.ndarray, np.ndarray, np.ndarray]:
        """(roll, pitch, yaw, specific force body m/s^2, gyro body rad/s, field body gauss)."""
        st = self._state()
        i = self.index
        roll_a, pitch_a = dyn.attitude_rad(st, self.dyn_params)
        roll, pitch, yaw = float(roll_a[i]), float(pitch_a[i]), float(st.yaw_rad[i])
        acc = np.asarray(st.accel_ned_m_s2[i], dtype=np.float64)
        f_ned = acc - np.array([0.0, 0.0, dyn.GRAVITY_M_S2])
        r = _dcm(roll, pitch, yaw)                   # body -> NED
        f_body = r.T @ f_ned
        gyro = np.array([0.0, 0.0, self._yaw_rate()])
        mag = r.T @ EARTH_FIELD_NED_GAUSS
        return roll, pitch, yaw, f_body, gyro, mag

    def _alt_amsl(self) -> float:
        return self.origin.alt_m - float(self._pos()[2])

    def _motor_pwm(self) -> int:
        """Equal output on the four motors: MOT_PWM_MIN disarmed, spin-arm landed, thrust."""
        if not self.armed:
            return PWM_MIN
        if self.land_complete:
            return round(PWM_MIN + SPIN_ARM * (PWM_MAX - PWM_MIN))
        st = self._state()
        up = dyn.GRAVITY_M_S2 - float(st.accel_ned_m_s2[self.index][2])
        _, pitch_a = dyn.attitude_rad(st, self.dyn_params)
        thrust = THST_HOVER * max(up, 0.0) / dyn.GRAVITY_M_S2
        thrust /= max(math.cos(float(pitch_a[self.index])), 0.5)
        thrust = min(max(thrust, SPIN_ARM), 1.0)
        return round(PWM_MIN + thrust * (PWM_MAX - PWM_MIN))

    def _nav_target(self) -> tuple[float, float, float]:
        """(target bearing rad, horizontal distance m, altitude error m) of GUIDED's target."""
        g = self.guided
        if self.mode != CopterMode.GUIDED or g.submode not in (
                GuidedSubmode.POS, GuidedSubmode.POSVEL, GuidedSubmode.TAKEOFF):
            return 0.0, 0.0, 0.0
        pos = self._pos()
        tgt = g.pos_ned_m if g.submode != GuidedSubmode.TAKEOFF else np.array(
            [pos[0], pos[1], float(self.home_ned_m[2]) - self.takeoff_alt_m])
        d = tgt - pos
        if not np.all(np.isfinite(d)):
            return 0.0, 0.0, 0.0
        return (math.atan2(float(d[1]), float(d[0])), math.hypot(float(d[0]), float(d[1])),
                -float(d[2]))

    @OUTGOING(M.MAVLINK_MSG_ID_RAW_IMU)
    def _b_raw_imu(self, p: codec.Packer) -> bytes:
        _, _, _, f, g, mag = self._imu()
        return p.raw_imu(self.uptime_us, f, g, mag, 45.0)

    @OUTGOING(M.MAVLINK_MSG_ID_SCALED_IMU2)
    def _b_scaled_imu2(self, p: codec.Packer) -> bytes:
        _, _, _, f, g, mag = self._imu()
        return p.scaled_imu2(self.time_boot_ms, f, g, mag, 45.0)

    @OUTGOING(M.MAVLINK_MSG_ID_SCALED_PRESSURE)
    def _b_scaled_pressure(self, p: codec.Packer) -> bytes:
        h = self._alt_amsl()
        return p.scaled_pressure(self.time_boot_ms, _isa_pressure_pa(h), _isa_temp_c(h))

    @OUTGOING(M.MAVLINK_MSG_ID_POWER_STATUS)
    def _b_power_status(self, p: codec.Packer) -> bytes:
        return p.power_status(5.0, 0.0, 0)

    @OUTGOING(M.MAVLINK_MSG_ID_MEMINFO)
    def _b_meminfo(self, p: codec.Packer) -> bytes:
        return p.meminfo(131072)

    @OUTGOING(M.MAVLINK_MSG_ID_HWSTATUS)
    def _b_hwstatus(self, p: codec.Packer) -> bytes:
        return p.hwstatus(5.0)

    @OUTGOING(M.MAVLINK_MSG_ID_MISSION_CURRENT)
    def _b_mission_current(self, p: codec.Packer) -> bytes:
        return self.build_mission_current(p)

    @OUTGOING(M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT)
    def _b_nav_controller_output(self, p: codec.Packer) -> bytes:
        roll, pitch, yaw, *_ = self._imu()
        bearing, dist, alt_err = self._nav_target()
        return p.nav_controller_output(roll, pitch, yaw, bearing, dist, alt_err)

    @OUTGOING(M.MAVLINK_MSG_ID_RC_CHANNELS)
    def _b_rc_channels(self, p: codec.Packer) -> bytes:
        # SITL's 8 RC channels (receiver values or GCS overrides), 9-18 unused (0).
        return p.rc_channels(self.time_boot_ms, self.rc.all_pwm(self.params, self.now_us), 255)

    @OUTGOING(M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW)
    def _b_servo_output_raw(self, p: codec.Packer) -> bytes:
        motors = self.motor_test_outputs() or [self._motor_pwm()] * 4
        return p.servo_output_raw(self.uptime_us, motors + [0] * 12)

    @OUTGOING(M.MAVLINK_MSG_ID_AHRS)
    def _b_ahrs(self, p: codec.Packer) -> bytes:
        return p.ahrs(0.002, 0.001)

    @OUTGOING(M.MAVLINK_MSG_ID_SIMSTATE)
    def _b_simstate(self, p: codec.Packer) -> bytes:
        roll, pitch, yaw, f, g, _ = self._imu()
        return p.simstate(roll, pitch, yaw, f, g, self.origin, self._pos())

    @OUTGOING(M.MAVLINK_MSG_ID_AHRS2)
    def _b_ahrs2(self, p: codec.Packer) -> bytes | None:
        if not self.ekf_ok:
            return None
        roll, pitch, yaw, *_ = self._imu()
        return p.ahrs2(roll, pitch, yaw, self.origin, self._pos())

    @OUTGOING(M.MAVLINK_MSG_ID_WIND)
    def _b_wind(self, p: codec.Packer) -> bytes:
        # No wind estimate (copter without airspeed sensor, gusts are zero-mean).
        return p.wind(0.0, 0.0, 0.0)

    @OUTGOING(M.MAVLINK_MSG_ID_VIBRATION)
    def _b_vibration(self, p: codec.Packer) -> bytes:
        level = 0.02 if self.armed and not self.land_complete else 0.003
        return p.vibration(self.uptime_us, (level, level, 1.5 * level))

    @OUTGOING(M.MAVLINK_MSG_ID_TERRAIN_REPORT)
    def _b_terrain_report(self, p: codec.Packer) -> bytes | None:
        if not self.ekf_ok:
            return None
        # Flat terrain at home's altitude, every block available.
        return p.terrain_report(self.origin, self._pos(), self.home_alt_amsl_m, 56)

    def _noisy(self, pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        sp, sv = self.params["SIM_GPS_NOISE"], self.params["SIM_VEL_NOISE"]
        if sp <= 0.0 and sv <= 0.0:
            return pos, vel
        return (pos + self.rng.normal(0.0, max(sp, 0.0), 3),
                vel + self.rng.normal(0.0, max(sv, 0.0), 3))

    @property
    def home_alt_amsl_m(self) -> float:
        return self.origin.alt_m - float(self.home_ned_m[2])

    def sensor_bits(self) -> tuple[int, int, int]:
        """SYS_STATUS present/enabled/health (GPS, prearm and geofence as ArduCopter sets)."""
        checks_on = int(self.params["ARMING_CHECK"]) != 0
        present = _SENSORS_BASE | _PREARM
        # GCS::update_sensor_status_flags: pre-arm enabled only while arming checks are on,
        # healthy when armed or the checks pass (measured: ARMING_CHECK 0 gives present only)
        enabled = _SENSORS_BASE | (_PREARM if checks_on else 0)
        health = _SENSORS_BASE
        if not self.gps_ok:
            health &= ~_GPS
            if self.boot.no_gps_before_fix:
                # No GPS detected yet: not even present (measured 0x5371fc0f -> ...2f).
                present &= ~_GPS
                enabled &= ~_GPS
        if int(self.params["FENCE_TYPE"]) & 0x7:
            present |= _FENCE
            if int(self.params["FENCE_ENABLE"]):
                enabled |= _FENCE
            if not self.fence_breaches:
                health |= _FENCE
        if checks_on and (self.armed or not self.prearm_failures()):
            health |= _PREARM
        return present, enabled, health

    def landed_state(self) -> LandedState:
        if not self.armed or self.land_complete:
            return LandedState.ON_GROUND
        if self.mode == CopterMode.LAND or (self.mode in (CopterMode.RTL, CopterMode.SMART_RTL)
                                            and self.rtl_phase == RtlPhase.LAND):
            return LandedState.LANDING
        if self.mode == CopterMode.GUIDED and self.guided.submode == GuidedSubmode.TAKEOFF:
            return LandedState.TAKEOFF
        return LandedState.IN_AIR

    def send_due_streams(self, ch: Channel, now_us: int) -> None:
        """Send every stream message due on ``ch`` at ``now_us``."""
        quiet = self.boot.streams_wait_for_ready and not self.booted
        due = ch.due(now_us)
        if self.boot_us is None:
            return              # not powered up yet: nothing on the wire
        for msg_id in due:
            if quiet and msg_id != M.MAVLINK_MSG_ID_HEARTBEAT:
                continue    # ArduPilot's scheduler (and its streams) start at "Ready"
            data = self.build(msg_id, ch.packer)
            if data is not None:
                ch.send(data)

    def set_message_interval(self, ch: Channel, msg_id: int, interval_us: float) -> MavResult:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics of ArduPilot 4.7 (measured)."""
        if not math.isfinite(interval_us) or not math.isfinite(msg_id):
            return MavResult.DENIED
        msg_id = int(msg_id)
        if not is_known_message(msg_id):
            self.text(Severity.INFO, f"No ap_message for mavlink id ({msg_id})")
            return MavResult.DENIED
        us = int(interval_us)
        if us == -1:
            ch.set_interval(msg_id, 0, self.now_us)
            return MavResult.ACCEPTED
        if us == 0:
            # "Default rate": only HEARTBEAT has one (1 Hz); SRn_* default to 0 in SITL.
            ch.set_interval(msg_id, 1_000_000 if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT else 0,
                            self.now_us)
            return MavResult.ACCEPTED
        if us < -1:
            return MavResult.DENIED
        interval_ms = max(min(us, 60_000_000) // 1000, 1)
        loop_period_us = 1e6 / max(self.params["SCHED_LOOP_RATE"], 50.0)
        if interval_ms * 1000 < loop_period_us:
            self.text(Severity.WARNING, f"Requested rate for message ID {msg_id} too fast. "
                                        "Increase SCHED_LOOP_RATE")
            return MavResult.DENIED
        ch.set_interval(msg_id, interval_ms * 1000 if msg_id in STREAMABLE else 0, self.now_us)
        if msg_id not in STREAMABLE:
            ch.intervals_us[msg_id] = interval_ms * 1000   # remembered for GET, never sent
        return MavResult.ACCEPTED

    def get_message_interval(self, ch: Channel, msg_id: float) -> MavResult:
        if not math.isfinite(msg_id) or msg_id <= 0 and int(msg_id) != 0:
            return MavResult.FAILED
        mid = int(msg_id)
        if not is_known_message(mid):
            ch.send(ch.packer.message_interval(mid, 0))
            return MavResult.FAILED
        iv = ch.intervals_us.get(mid, 0)
        ch.send(ch.packer.message_interval(mid, iv if iv > 0 else -1))
        return MavResult.ACCEPTED

    def request_data_stream(self, ch: Channel, stream_id: int, rate_hz: int, start: int) -> None:
        """REQUEST_DATA_STREAM: set every message of the group(s); never ACKed."""
        rate = min(max(int(rate_hz), 0), 50) if start else 0
        groups = list(STREAM_GROUPS) if stream_id == M.MAV_DATA_STREAM_ALL else [stream_id]
        for g in groups:
            for mid in STREAM_GROUPS.get(g, ()):
                ch.set_interval(mid, int(1e6 / rate) if rate > 0 else 0, self.now_us)


def _dcm(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Body-to-NED rotation matrix of 3-2-1 Euler angles (ArduPilot's from_euler)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([[cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
                     [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
                     [-sp, sr * cp, cr * cp]])


def _isa_pressure_pa(alt_amsl_m: float) -> float:
    """ISA pressure at an altitude (troposphere), as SITL's baro (AP_Baro SimpleAtmosphere)."""
    h = min(max(alt_amsl_m, -1000.0), 11000.0) if math.isfinite(alt_amsl_m) else 0.0
    return 101325.0 * (1.0 - 2.25577e-5 * h) ** 5.25588


def _isa_temp_c(alt_amsl_m: float) -> float:
    h = min(max(alt_amsl_m, -1000.0), 11000.0) if math.isfinite(alt_amsl_m) else 0.0
    return 15.0 - 0.0065 * h


#: Messages the mock produces (one registered builder each).
STREAMABLE = OUTGOING.keys()
#: Ids ArduPilot has an ap_message for that the mock accepts for SET_MESSAGE_INTERVAL (and
#: reports by GET_MESSAGE_INTERVAL) but does not produce.
KNOWN_SILENT = frozenset({
    M.MAVLINK_MSG_ID_PARAM_VALUE, M.MAVLINK_MSG_ID_SCALED_IMU, M.MAVLINK_MSG_ID_RC_CHANNELS_RAW,
    M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT, M.MAVLINK_MSG_ID_SCALED_IMU3,
    M.MAVLINK_MSG_ID_DISTANCE_SENSOR, M.MAVLINK_MSG_ID_SCALED_PRESSURE2,
    M.MAVLINK_MSG_ID_SCALED_PRESSURE3, M.MAVLINK_MSG_ID_SENSOR_OFFSETS,
    M.MAVLINK_MSG_ID_MOUNT_STATUS, M.MAVLINK_MSG_ID_RANGEFINDER, M.MAVLINK_MSG_ID_AIRSPEED_AUTOCAL,
    M.MAVLINK_MSG_ID_AHRS3, M.MAVLINK_MSG_ID_PID_TUNING, M.MAVLINK_MSG_ID_RPM,
    M.MAVLINK_MSG_ID_ESTIMATOR_STATUS, M.MAVLINK_MSG_ID_MESSAGE_INTERVAL,
    M.MAVLINK_MSG_ID_ADSB_VEHICLE, M.MAVLINK_MSG_ID_STATUSTEXT, M.MAVLINK_MSG_ID_MOUNT_ORIENTATION,
    M.MAVLINK_MSG_ID_ESC_TELEMETRY_1_TO_4}) - STREAMABLE


def is_known_message(msg_id: int) -> bool:
    """True when ArduPilot has an ap_message for ``msg_id`` (produced by the mock or not)."""
    return msg_id in STREAMABLE or msg_id in KNOWN_SILENT
