"""PX4's streams: the message builders of the PX4 profile, from the vehicle's dynamics row.

Mixed into :class:`mock_autopilot.px4.vehicle.Px4Vehicle`; every builder is registered in this
profile's :data:`mock_autopilot.px4.mavlink.OUTGOING` and packs through the shared codec. Content
follows PX4 v1.15.2's ``src/modules/mavlink/streams/*.hpp``: positions in this vehicle's own EKF
frame (origin where it booted, GPS_GLOBAL_ORIGIN), SYS_STATUS from the health report (PREARM in
the health bits only), EXTENDED_SYS_STATE from the land detector, HOME_POSITION only when valid,
GPS_GLOBAL_ORIGIN once when the origin is set and when asked for.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot import codec
from mock_autopilot import dynamics as dyn
from mock_autopilot.channel import Channel
from mock_autopilot.modes import LandedState
from mock_autopilot.px4.mavlink import OUTGOING
from mock_autopilot.px4.modes import NavState, base_mode, custom_mode
from mock_autopilot.telemetry import _isa_pressure_pa, _isa_temp_c

M = mavlink2
#: AUTOPILOT_VERSION (Mavlink::send_autopilot_capabilities): MISSION_FLOAT|MISSION_INT|PARAM_FLOAT|
#: COMMAND_INT|PARAM_ENCODE_BYTEWISE|FTP|SET_ATTITUDE_TARGET|SET_POSITION_TARGET_LOCAL_NED|
#: FLIGHT_TERMINATION|MAVLINK2|MISSION_FENCE|MISSION_RALLY; version 1.15.2 (type byte: release).
CAPABILITIES = 59647
FLIGHT_SW_VERSION = 0x010F02FF
# SYS_STATUS as PX4 SIH reports it (measured): present gyro, mag, baro, AHRS and battery (no
# accel), GPS only once the health checks pass; healthy everything PX4 does not flag (GPS included
# before it is present), PREARM when the current mode can arm.
_PRESENT = 0x0220000D
_GPS, _PREARM = M.MAV_SYS_STATUS_SENSOR_GPS, M.MAV_SYS_STATUS_PREARM_CHECK
_HEALTH = 0x2220803F
# ESTIMATOR_STATUS solution flags (measured): vertical velocity, vertical position (absolute and
# above ground) and constant-position mode before EKF2 fuses GPS; then attitude and everything.
_EKF_NO_GPS = 0xE4
_EKF_GPS = 0x37F


#: the height wander's vz error correlation time and the leak that keeps its height bounded (s)
_WANDER_TAU_V_S, _WANDER_TAU_Z_S = 2.0, 6.0


def _ou_step(x, std: float, dt: float, normal):
    """One exact step of an Ornstein-Uhlenbeck process (correlation time _WANDER_TAU_V_S, steady
    standard deviation ``std``) over ``dt`` s, from standard normal draw(s) ``normal``."""
    a = math.exp(-dt / _WANDER_TAU_V_S)
    return x * a + std * math.sqrt(1.0 - a * a) * normal


class HeightWander:
    """EKF2's height estimate error on PX4 SIH, which is not exact like the dynamics: at rest it
    wandered +-0.7 m with vz +-0.35 m/s over ~20 s (measured, 70 s cold; this fit, over 30 seeds:
    0.72 m, 0.30 m/s, std 0.28 m), so a vehicle on the ground reads up to 0.7 m up or down and its
    home altitude follows while disarmed. A vz error
    (Ornstein-Uhlenbeck, ``std_m_s``) integrated with a leak; its own seeded stream, advanced on
    the simulated clock (the same draws in lockstep whatever is asked when)."""

    def __init__(self, std_m_s: float, seed: int, index: int) -> None:
        self.std = float(std_m_s)
        self._rng = np.random.default_rng(np.random.SeedSequence([seed & 0xFFFFFFFF, index, 0x4857]))
        self._us, self.z_m, self.vz_m_s = 0, 0.0, 0.0

    def at(self, now_us: int) -> tuple[float, float]:
        """(height error m, vz error m/s), NED (positive: the estimate below the truth)."""
        if self.std > 0.0 and now_us > self._us:
            dt = min((now_us - self._us) * 1e-6, 1.0)
            self.vz_m_s = _ou_step(self.vz_m_s, self.std, dt, float(self._rng.standard_normal()))
            self.z_m = self.z_m * math.exp(-dt / _WANDER_TAU_Z_S) + self.vz_m_s * dt
            self._us = now_us
        return self.z_m, self.vz_m_s


class HorizontalWander:
    """EKF2's horizontal position estimate about the setpoint it holds, on PX4 SIH: in AUTO.LOITER
    and AUTO.LAND the estimate sat 0.14-0.45 m (mean of |setpoint - estimate| per flight, 9
    flights, ulog 2026-12-24) from the trajectory setpoint, moving on a ~2 s scale (the
    estimate's error about the truth: 0.7-4 s). The truth is flown exactly and the reported
    x, y carry this error, per axis an Ornstein-Uhlenbeck process (``std_m``; the fit: 0.22 m, so
    a mean distance of 0.28 m); its own seeded stream on the simulated clock. It is what PX4's
    landing reads (PositionSmoothing's time stretch, :meth:`Navigator._land_target`)."""

    def __init__(self, std_m: float, seed: int, index: int) -> None:
        self.std = float(std_m)
        self._rng = np.random.default_rng(np.random.SeedSequence([seed & 0xFFFFFFFF, index, 0x5859]))
        self._us, self.xy_m = 0, np.zeros(2)

    def at(self, now_us: int) -> np.ndarray:
        """(north, east) error of the estimate, m."""
        if self.std > 0.0 and now_us > self._us:
            dt = min((now_us - self._us) * 1e-6, 1.0)
            self.xy_m = _ou_step(self.xy_m, self.std, dt, self._rng.standard_normal(2))
            self._us = now_us
        return self.xy_m


class Px4Telemetry:
    """Message builders of the PX4 profile."""

    def build(self, msg_id: int, p: codec.Packer, force: bool = False) -> bytes | None:
        """Pack ``msg_id`` now; None when there is nothing to send. ``force``: a REQUEST_MESSAGE
        (messages sent only on a change are sent anyway)."""
        builder = OUTGOING.get(msg_id)
        return None if builder is None else builder(self, p, force)

    def send_due_streams(self, ch: Channel, now_us: int) -> None:
        """Every stream message due on ``ch`` (nothing before the mavlink module starts)."""
        due = ch.due(now_us)
        if self.uptime_us < self.mavlink_start_us():
            return
        for msg_id in due:
            data = self.build(msg_id, ch.packer)
            if data is not None:
                ch.send(data)

    def _local(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(position in the EKF frame m, velocity m/s, yaw rad) of this vehicle."""
        st, i = self._state(), self.index
        pos, vel = self._noisy(st.position_ned_m[i] - self.ekf_origin_ned_m + self._hgt_err(),
                               st.velocity_ned_m_s[i] + (0.0, 0.0, self.height_wander.at(self.now_us)[1]))
        return pos, vel, float(st.yaw_rad[i])

    def _hgt_err(self) -> np.ndarray:
        """The estimate's error (m, NED) now: horizontal (:class:`HorizontalWander`) and height
        (:class:`HeightWander`)."""
        xy = self.xy_wander.at(self.now_us)
        return np.array((xy[0], xy[1], self.height_wander.at(self.now_us)[0]))

    def _noisy(self, pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        sp, sv = self.params["SIM_GPS_NOISE"], self.params["SIM_VEL_NOISE"]
        if sp <= 0.0 and sv <= 0.0:
            return pos, vel
        return (pos + self.rng.normal(0.0, max(sp, 0.0), 3), vel + self.rng.normal(0.0, max(sv, 0.0), 3))

    def _attitude(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) rad: the tilt of the thrust acceleration (the PX4 model's drag is
        separate, so unlike ArduCopter's no drag term), once per instant for all the messages
        that carry it."""
        cached = self._att_cache
        if cached[0] == self.now_us:
            return cached[1]
        st, i = self._state(), self.index
        a_n, a_e = float(st.accel_ned_m_s2[i, 0]), float(st.accel_ned_m_s2[i, 1])
        yaw = float(st.yaw_rad[i])
        c, s = math.cos(yaw), math.sin(yaw)
        att = (math.atan2(-a_n * s + a_e * c, dyn.GRAVITY_M_S2), -math.atan2(a_n * c + a_e * s, dyn.GRAVITY_M_S2), yaw)
        self._att_cache = (self.now_us, att)
        return att

    @property
    def home_alt_amsl_m(self) -> float:
        """Home's altitude as the estimate had it when home was set (m AMSL)."""
        return self.origin.alt_m - float(self.home_ned_m[2]) - self.home_err_m

    # ---- status ------------------------------------------------------------------------

    @OUTGOING(M.MAVLINK_MSG_ID_HEARTBEAT)
    def _b_heartbeat(self, p: codec.Packer, force: bool = False) -> bytes:
        offboard_active = self.offboard.position or self.offboard.velocity or self.offboard.acceleration
        return p.heartbeat(base_mode(self.nav_state, self.armed, offboard_active), custom_mode(self.nav_state),
                           int(self.system_status()), M.MAV_AUTOPILOT_PX4)

    @OUTGOING(M.MAVLINK_MSG_ID_SYS_STATUS)
    def _b_sys_status(self, p: codec.Packer, force: bool = False) -> bytes:
        return self.sys_status_msg(p, *self.sensor_bits())

    def sensor_bits(self) -> tuple[int, int, int]:
        """SYS_STATUS present / enabled / health as MavlinkStreamSysStatus fills them: GPS and the
        estimator (AHRS) unhealthy while their checks fail; PREARM_CHECK only as a health bit,
        set when the current mode can arm."""
        present = _PRESENT | (_GPS if self.health.checks_pass else 0)
        health = _HEALTH | (_PREARM if self.can_arm() else 0)
        enabled = present | (~health & 0xFFFFFFFF)      # "enabled if present or unhealthy"
        return present, enabled, health

    @OUTGOING(M.MAVLINK_MSG_ID_BATTERY_STATUS)
    def _b_battery_status(self, p: codec.Packer, force: bool = False) -> bytes | None:
        return self.battery_status_msg(p)          # (mock_autopilot.px4.battery)

    @OUTGOING(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)
    def _b_extended_sys_state(self, p: codec.Packer, force: bool = False) -> bytes:
        return p.extended_sys_state(int(self.landed_state()))

    def landed_state(self) -> LandedState:
        """MAV_LANDED_STATE from the land detector and the AUTO setpoint type."""
        if self.landed:
            return LandedState.ON_GROUND
        if self.nav_state == NavState.AUTO_TAKEOFF:
            return LandedState.TAKEOFF
        if self.nav_state == NavState.AUTO_LAND or (self.nav_state == NavState.AUTO_RTL and self.rtl_phase == "land"):
            return LandedState.LANDING
        return LandedState.IN_AIR

    @OUTGOING(M.MAVLINK_MSG_ID_ESTIMATOR_STATUS)
    def _b_estimator_status(self, p: codec.Packer, force: bool = False) -> bytes:
        gps = not self.health.global_position_invalid
        return p.estimator_status(self.uptime_us, _EKF_GPS if gps else _EKF_NO_GPS,
                                  0.4 if gps else 999.0, 0.6)

    @OUTGOING(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    def _b_autopilot_version(self, p: codec.Packer, force: bool = False) -> bytes:
        return p.autopilot_version(self.sysid, CAPABILITIES, FLIGHT_SW_VERSION)

    @OUTGOING(M.MAVLINK_MSG_ID_SYSTEM_TIME)
    def _b_system_time(self, p: codec.Packer, force: bool = False) -> bytes:
        return p.system_time(self.epoch_unix_us + self.now_us, self.time_boot_ms)

    @OUTGOING(M.MAVLINK_MSG_ID_TIMESYNC)
    def _b_timesync(self, p: codec.Packer, force: bool = False) -> bytes:
        return p.timesync(0, self.uptime_us * 1000)   # a request: clients answer with tc1

    # ---- position, home and origin -----------------------------------------------------

    @OUTGOING(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
    def _b_local_position_ned(self, p: codec.Packer, force: bool = False) -> bytes:
        pos, vel, _ = self._local()
        return p.local_position_ned(self.time_boot_ms, pos, vel)

    @OUTGOING(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    def _b_global_position_int(self, p: codec.Packer, force: bool = False) -> bytes | None:
        if self.health.global_position_invalid:
            return None                  # vehicle_global_position is not published yet
        st, i = self._state(), self.index
        pos, vel = self._noisy(st.position_ned_m[i] + self._hgt_err(), st.velocity_ned_m_s[i])
        return p.global_position_int(self.time_boot_ms, self.origin, pos, vel, self.home_alt_amsl_m,
                                     float(st.yaw_rad[i]))

    @OUTGOING(M.MAVLINK_MSG_ID_GPS_RAW_INT)
    def _b_gps_raw_int(self, p: codec.Packer, force: bool = False) -> bytes:
        st, i = self._state(), self.index          # (SIH's GPS has a 3D fix from the start)
        pos, vel = self._noisy(st.position_ned_m[i], st.velocity_ned_m_s[i])
        return p.gps_raw_int(self.uptime_us, 3, self.origin, float(pos[0]), float(pos[1]),
                             self.origin.alt_m - float(pos[2]), math.hypot(vel[0], vel[1]),
                             math.atan2(vel[1], vel[0]), 10)

    @OUTGOING(M.MAVLINK_MSG_ID_HOME_POSITION)
    def _b_home_position(self, p: codec.Packer, force: bool = False) -> bytes | None:
        if not self.home_set:
            return None
        home_est = self.home_ned_m + (0.0, 0.0, self.home_err_m)
        return p.home_position(self.origin, home_est, self.home_alt_amsl_m, self.home_us,
                               local_ned_m=home_est - self.ekf_origin_ned_m, yaw_rad=self.home_yaw_rad)

    @OUTGOING(M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
    def _b_gps_global_origin(self, p: codec.Packer, force: bool = False) -> bytes | None:
        if not force and p in self.origin_sent:
            return None                  # sent again only when the origin changes
        self.origin_sent.add(p)
        return p.gps_global_origin(self.ekf_origin, self.origin_us)

    @OUTGOING(M.MAVLINK_MSG_ID_ALTITUDE)
    def _b_altitude(self, p: codec.Packer, force: bool = False) -> bytes:
        z = float(self._state().position_ned_m[self.index, 2]) + float(self._hgt_err()[2])
        return p.altitude(self.uptime_us, self.origin.alt_m - z, -(z - float(self.ekf_origin_ned_m[2])),
                          -(z - float(self.home_ned_m[2]) - self.home_err_m))

    @OUTGOING(M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED)
    def _b_position_target_local_ned(self, p: codec.Packer, force: bool = False) -> bytes:
        i, tg = self.index, self.target  # (sent disarmed too, measured)
        pos = self.sp_pos_ned_m - self.ekf_origin_ned_m     # the setpoint, in the estimate's frame
        mask = 0 if not np.isnan(pos).any() else codec.POS_IGNORE
        return p.position_target_local_ned(self.time_boot_ms, mask, np.nan_to_num(pos, nan=0.0),
                                           self.sp_vel_ned_m_s, float(np.nan_to_num(tg.yaw_rad[i])),
                                           float(tg.yaw_rate_rad_s[i]))

    # ---- attitude, sensors, outputs ----------------------------------------------------

    @OUTGOING(M.MAVLINK_MSG_ID_ATTITUDE)
    def _b_attitude(self, p: codec.Packer, force: bool = False) -> bytes | None:
        if self.health.attitude_invalid:
            return None                  # vehicle_attitude is not published before EKF2 fuses GPS
        roll, pitch, yaw = self._attitude()
        return p.attitude(self.time_boot_ms, roll, pitch, yaw, self._yaw_rate())

    def _quaternion(self) -> tuple[float, float, float, float]:
        """(w, x, y, z) of the attitude (3-2-1 Euler)."""
        roll, pitch, yaw = self._attitude()
        cr, sr, cp, sp = math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2)
        cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
        return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                cr * cp * sy - sr * sp * cy)

    @OUTGOING(M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION)
    def _b_attitude_quaternion(self, p: codec.Packer, force: bool = False) -> bytes | None:
        if self.health.attitude_invalid:
            return None
        return p.attitude_quaternion(self.time_boot_ms, self._quaternion(), self._yaw_rate())

    @OUTGOING(M.MAVLINK_MSG_ID_ODOMETRY)
    def _b_odometry(self, p: codec.Packer, force: bool = False) -> bytes:
        """ODOMETRY (LOCAL_FRD... as PX4 fills it: pose in the EKF's NED frame, velocity NED)."""
        pos, vel, _ = self._local()
        q = self._quaternion() if not self.health.attitude_invalid else (math.nan,) * 4
        return p.pack(M.MAVLink_odometry_message(
            self.uptime_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD, *[codec._f(x) for x in pos],
            list(q), *[codec._f(x) for x in vel], 0.0, 0.0, codec._f(self._yaw_rate()),
            [math.nan] * 21, [math.nan] * 21, 0, M.MAV_ESTIMATOR_TYPE_NAIVE, 100))

    @OUTGOING(M.MAVLINK_MSG_ID_ATTITUDE_TARGET)
    def _b_attitude_target(self, p: codec.Packer, force: bool = False) -> bytes:
        thrust = 0.0 if not self.armed else (0.1 if self.landed else 0.5)
        q = self._quaternion() if not self.health.attitude_invalid else (1.0, 0.0, 0.0, 0.0)
        return p.pack(M.MAVLink_attitude_target_message(self.time_boot_ms, 0, list(q), 0.0, 0.0,
                                                         codec._f(self._yaw_rate()), thrust))

    @OUTGOING(M.MAVLINK_MSG_ID_DISTANCE_SENSOR)
    def _b_distance_sensor(self, p: codec.Packer, force: bool = False) -> bytes:
        """SIH's downward distance sensor (0.1-40 m): the height above the (flat) ground, cm."""
        h = -(float(self._state().position_ned_m[self.index, 2]) - float(self.home_ned_m[2]))
        cm = int(round(min(max(h, 0.1), 40.0) * 100.0))
        return p.pack(M.MAVLink_distance_sensor_message(self.time_boot_ms, 10, 4000, cm,
                                                         M.MAV_DISTANCE_SENSOR_LASER, 0,
                                                         M.MAV_SENSOR_ROTATION_PITCH_270, 0))

    @OUTGOING(M.MAVLINK_MSG_ID_MISSION_CURRENT)
    def _b_mission_current(self, p: codec.Packer, force: bool = False) -> bytes:
        return p.mission_current(0, 0, M.MISSION_STATE_NO_MISSION, self.nav_state == NavState.AUTO_MISSION)

    @OUTGOING(M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT)
    def _b_position_target_global_int(self, p: codec.Packer, force: bool = False) -> bytes | None:
        """The position setpoint in the air (measured: not sent on the ground)."""
        if not self.armed or self.landed:
            return None
        i, tg = self.index, self.target
        pos = tg.position_ned_m[i]
        if np.isnan(pos).any():
            pos = self._pos()
        lat, lon = codec.ned_to_latlon_e7(self.origin, float(pos[0]), float(pos[1]))
        return p.pack(M.MAVLink_position_target_global_int_message(
            self.time_boot_ms, M.MAV_FRAME_GLOBAL_INT, 0, lat, lon, codec._f(self.origin.alt_m - float(pos[2])),
            *[codec._f(x) for x in tg.velocity_ned_m_s[i]], 0.0, 0.0, 0.0,
            float(np.nan_to_num(tg.yaw_rad[i])), codec._f(tg.yaw_rate_rad_s[i])))

    def _yaw_rate(self) -> float:
        r = float(self.target.yaw_rate_rad_s[self.index])
        return r if math.isnan(self.target.yaw_rad[self.index]) and math.isfinite(r) else 0.0

    @OUTGOING(M.MAVLINK_MSG_ID_VFR_HUD)
    def _b_vfr_hud(self, p: codec.Packer, force: bool = False) -> bytes:
        st, i = self._state(), self.index
        vel = st.velocity_ned_m_s[i]
        thr = 0 if not self.armed else (8 if self.landed else 55)
        return p.vfr_hud(math.hypot(vel[0], vel[1]), float(st.yaw_rad[i]), thr,
                         self.origin.alt_m - float(st.position_ned_m[i, 2]), -float(vel[2]))

    @OUTGOING(M.MAVLINK_MSG_ID_HIGHRES_IMU)
    def _b_highres_imu(self, p: codec.Packer, force: bool = False) -> bytes:
        st, i = self._state(), self.index
        roll, pitch, yaw = self._attitude()
        f = np.asarray(st.accel_ned_m_s2[i]) - np.array([0.0, 0.0, dyn.GRAVITY_M_S2])
        cy, sy = math.cos(yaw), math.sin(yaw)
        fb = (cy * f[0] + sy * f[1], -sy * f[0] + cy * f[1], f[2])   # level-frame approximation
        h = self.origin.alt_m - float(st.position_ned_m[i, 2])
        return p.fields(M.MAVLink_highres_imu_message,
            self.uptime_us, *[codec._f(x) for x in fb], 0.0, 0.0, codec._f(self._yaw_rate()),
            0.21, 0.0, 0.43, codec._f(_isa_pressure_pa(h) / 100.0), 0.0, codec._f(h),
            codec._f(_isa_temp_c(h)), 0x1FFF, 0)

    @OUTGOING(M.MAVLINK_MSG_ID_SCALED_PRESSURE)
    def _b_scaled_pressure(self, p: codec.Packer, force: bool = False) -> bytes:
        h = self.origin.alt_m - float(self._state().position_ned_m[self.index, 2])
        return p.scaled_pressure(self.time_boot_ms, _isa_pressure_pa(h), _isa_temp_c(h))

    @OUTGOING(M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW)
    def _b_servo_output_raw(self, p: codec.Packer, force: bool = False) -> bytes:
        pwm = 900 if not self.armed else (1100 if self.landed else 1500)
        return p.servo_output_raw(self.uptime_us, [pwm] * 4 + [0] * 12)

    @OUTGOING(M.MAVLINK_MSG_ID_VIBRATION)
    def _b_vibration(self, p: codec.Packer, force: bool = False) -> bytes:
        level = 0.02 if self.armed and not self.landed else 0.003
        return p.vibration(self.uptime_us, (level, level, 1.5 * level))
