"""PX4's mavlink module: received messages and commands, the stream set of each link, message
intervals, and who hears COMMAND_ACK and STATUSTEXT.

Mixed into :class:`mock_autopilot.px4.vehicle.Px4Vehicle`; handlers are registered in this
profile's own tables (:data:`INCOMING`, :data:`COMMANDS`), the same dispatch mechanism as the
ArduPilot profile's. Follows PX4 v1.15.2 (upstream 4817c061) ``mavlink_receiver.cpp``
(``handle_message_command_both``, ``set_message_interval``, the offboard setpoints),
``mavlink_main.cpp`` (``configure_streams_to_default``: the onboard and normal stream sets;
COMMAND_ACK on every link that has seen the commander; STATUSTEXT only on a link that has a GCS
heartbeat) and ``Commander::handle_command`` (results, mostly TEMPORARILY_REJECTED on refusal).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot import codec
from mock_autopilot.channel import Channel
from mock_autopilot.dispatch import Registry
from mock_autopilot.modes import MavResult
from mock_autopilot.params import param_name
from mock_autopilot.px4.modes import NavState, nav_state_for_set_mode

M = mavlink2
INCOMING = Registry("PX4 message handler")
COMMANDS = Registry("PX4 command handler")
OUTGOING = Registry("PX4 message builder")

#: configure_streams_to_default(): HEARTBEAT 1 Hz on every link, then per mode (Hz; the ones
#: the mock produces). "unlimited" streams (GPS_RAW_INT) go at the GPS's 8 Hz.
ONBOARD_STREAMS: dict[int, float] = {
    M.MAVLINK_MSG_ID_TIMESYNC: 10.0, M.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0, M.MAVLINK_MSG_ID_ATTITUDE: 100.0,
    M.MAVLINK_MSG_ID_ALTITUDE: 10.0, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5, M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 1.0, M.MAVLINK_MSG_ID_GPS_RAW_INT: 8.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5, M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0,
    M.MAVLINK_MSG_ID_SCALED_PRESSURE: 1.0, M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 10.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 5.0, M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 10.0, M.MAVLINK_MSG_ID_VIBRATION: 0.5,
    M.MAVLINK_MSG_ID_ODOMETRY: 30.0, M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
    M.MAVLINK_MSG_ID_DISTANCE_SENSOR: 10.0, M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: 10.0,
}
NORMAL_STREAMS: dict[int, float] = {
    M.MAVLINK_MSG_ID_ALTITUDE: 1.0, M.MAVLINK_MSG_ID_ATTITUDE: 15.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0, M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 0.5, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 1.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0, M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0, M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 1.5,
    M.MAVLINK_MSG_ID_SCALED_PRESSURE: 1.0, M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0, M.MAVLINK_MSG_ID_VFR_HUD: 4.0, M.MAVLINK_MSG_ID_VIBRATION: 0.1,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 2.0, M.MAVLINK_MSG_ID_DISTANCE_SENSOR: 0.5,
    M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: 1.0,
}
#: px4-rc.mavlink raises some of the GCS link's streams (mavlink stream -r 50 -s ... -u 18570+i).
GCS_LINK_STREAMS: dict[int, float] = {**NORMAL_STREAMS, **{
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 50.0, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0, M.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0, M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 50.0}}

#: Stream names PX4 knows (mavlink_messages.cpp) that the mock does not produce: a
#: SET_MESSAGE_INTERVAL for them is ACCEPTED (and nothing comes), as PX4 answers a stream whose
#: topic never updates; any other id FAILED.
KNOWN_SILENT = frozenset(getattr(M, f"MAVLINK_MSG_ID_{n}") for n in (
    "STATUSTEXT", "COMMAND_LONG", "BATTERY_INFO", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3",
    "SCALED_PRESSURE2", "SCALED_PRESSURE3", "GPS2_RAW", "TIME_ESTIMATE_TO_TARGET", "LANDING_TARGET",
    "MAG_CAL_REPORT", "GIMBAL_DEVICE_ATTITUDE_STATUS", "GIMBAL_MANAGER_INFORMATION",
    "GIMBAL_DEVICE_INFORMATION", "GIMBAL_MANAGER_STATUS", "GIMBAL_DEVICE_SET_ATTITUDE",
    "HIL_ACTUATOR_CONTROLS", "RC_CHANNELS",
    "MANUAL_CONTROL", "TRAJECTORY_REPRESENTATION_WAYPOINTS", "OPTICAL_FLOW_RAD", "NAMED_VALUE_FLOAT",
    "DEBUG", "DEBUG_VECT", "DEBUG_FLOAT_ARRAY", "NAV_CONTROLLER_OUTPUT", "CAMERA_TRIGGER",
    "CAMERA_IMAGE_CAPTURED", "ADSB_VEHICLE", "COLLISION", "WIND_COV",
    "MOUNT_ORIENTATION", "HIGH_LATENCY2", "HIL_STATE_QUATERNION", "PING", "ORBIT_EXECUTION_STATUS",
    "OBSTACLE_DISTANCE", "OPEN_DRONE_ID_BASIC_ID", "OPEN_DRONE_ID_LOCATION", "OPEN_DRONE_ID_SYSTEM",
    "ESC_INFO", "ESC_STATUS", "PROTOCOL_VERSION", "FLIGHT_INFORMATION", "GPS_STATUS",
    "LINK_NODE_STATUS", "STORAGE_INFORMATION", "COMPONENT_INFORMATION", "RAW_RPM", "EFI_STATUS",
    "GPS_RTCM_DATA", "UTM_GLOBAL_POSITION", "ACTUATOR_OUTPUT_STATUS", "HYGROMETER_SENSOR")
    if hasattr(M, f"MAVLINK_MSG_ID_{n}"))

#: Commands other modules take (Commander ignores them): no COMMAND_ACK from the mock.
_IGNORED_COMMANDS = frozenset(getattr(M, f"MAV_CMD_{n}") for n in (
    "DO_CHANGE_SPEED", "DO_SET_ROI", "DO_SET_ROI_LOCATION", "DO_SET_ROI_NONE", "DO_MOUNT_CONTROL",
    "DO_MOUNT_CONFIGURE", "DO_DIGICAM_CONTROL", "DO_SET_CAM_TRIGG_DIST", "DO_TRIGGER_CONTROL",
    "DO_LAND_START", "DO_GO_AROUND", "LOGGING_START", "LOGGING_STOP", "NAV_DELAY", "DO_GRIPPER",
    "DO_WINCH", "DO_VTOL_TRANSITION", "PREFLIGHT_SET_SENSOR_OFFSETS", "SET_CAMERA_MODE")
    if hasattr(M, f"MAV_CMD_{n}"))
#: MAV_COMP_ID_ALL / the autopilot's compid, and MAVSDK's / QGC's GCS type.
_GCS_TYPE = M.MAV_TYPE_GCS
_HEARTBEAT_TIMEOUT_US = 2_500_000   # telemetry_status_s::HEARTBEAT_TIMEOUT_US
_INT32_MAX = 2**31 - 1


class CommandParams(list):
    """param1..7 of a command (COMMAND_INT: x, y in degrees, NaN for INT32_MAX; z as sent)."""


def default_streams(ch: Channel, rates_hz: dict[int, float], now_us: int) -> None:
    """Configure a link's unasked streams: HEARTBEAT 1 Hz plus ``rates_hz``."""
    ch.set_interval(M.MAVLINK_MSG_ID_HEARTBEAT, 1_000_000, now_us)
    for mid, hz in rates_hz.items():
        ch.set_interval(mid, int(round(1e6 / hz)), now_us)


class Px4Mavlink:
    """Message and command handling of the PX4 profile."""

    def handle(self, msg, ch: Channel) -> None:
        """One decoded message from ``ch`` (never raises)."""
        if self.uptime_us < self.mavlink_start_us():
            return                              # the mavlink module is not running yet
        self.seen[ch.name].add((msg.get_srcSystem(), msg.get_srcComponent()))
        try:
            handler = INCOMING.get(msg.get_msgId())
            if handler is not None:
                handler(self, msg, ch)
        except (ValueError, OverflowError, TypeError, ZeroDivisionError):
            pass  # out-of-range input: dropped
        except Exception:  # noqa: BLE001 - a vehicle must never die on input; count it
            self.handler_errors += 1

    def gcs_connected(self, ch: Channel) -> bool:
        """Mavlink::is_gcs_connected: a GCS-type HEARTBEAT on this link within 2.5 s."""
        t = self.gcs_heartbeat_us.get(ch.name)
        return t is not None and self.now_us - t <= _HEARTBEAT_TIMEOUT_US

    def text(self, severity: int, text: str) -> None:
        """mavlink_log_*: STATUSTEXT on every link that has a GCS (PX4 sends none otherwise)."""
        for ch in self.channels:
            if ch.active and self.gcs_connected(ch):
                # MavlinkStreamStatustext: one id per text (per link), in chunks of 50 chars
                n = self.text_ids.get(ch.name, 0)
                self.text_ids[ch.name] = (n + 1) & 0xFFFF
                ch.send(ch.packer.statustext(severity, text, text_id=n))

    def _ack(self, command: int, result: int, src: tuple[int, int], ch: Channel | None) -> None:
        """COMMAND_ACK to the sender: on ``ch`` only (mavlink's own answers), or, for Commander's
        (``ch`` None), on every link that has seen the sender (vehicle_command_ack)."""
        for c in [ch] if ch is not None else self.channels:
            if c.active and (ch is not None or src in self.seen[c.name]):
                c.send(c.packer.command_ack(command, int(result), *src))

    @INCOMING(M.MAVLINK_MSG_ID_HEARTBEAT)
    def _on_heartbeat(self, msg, ch: Channel) -> None:
        if int(msg.type) == _GCS_TYPE:
            self.gcs_heartbeat_us[ch.name] = self.now_us

    @INCOMING(M.MAVLINK_MSG_ID_COMMAND_LONG)
    def _on_command_long(self, msg, ch: Channel) -> None:
        p = CommandParams([msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                           msg.param7])
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        lo, hi = np.nextafter(np.float32(_INT32_MAX), np.float32(0)), np.nextafter(np.float32(_INT32_MAX), np.float32(np.inf))
        if lo <= p[4] <= hi and lo <= p[5] <= hi:
            self._ack(msg.command, MavResult.DENIED, src, ch)   # "looks like INT32_MAX in a COMMAND_LONG"
            return
        self._command(int(msg.command), p, msg, ch, src)

    @INCOMING(M.MAVLINK_MSG_ID_COMMAND_INT)
    def _on_command_int(self, msg, ch: Channel) -> None:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.x == 0x7FF80000 and msg.y == 0x7FF80000:
            self._ack(msg.command, MavResult.DENIED, src, ch)   # NaN sent as an int
            return
        if msg.x == _INT32_MAX and msg.y == _INT32_MAX:
            x = y = math.nan
        else:
            x, y = msg.x / 1e7, msg.y / 1e7
        p = CommandParams([msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z])
        self._command(int(msg.command), p, msg, ch, src)

    def _command(self, command: int, p: CommandParams, msg, ch: Channel, src: tuple[int, int]) -> None:
        """handle_message_command_both: the target check, mavlink's own commands, then Commander."""
        ts, tc = int(msg.target_system), int(msg.target_component)
        if command in (M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, M.MAV_CMD_REQUEST_PROTOCOL_VERSION):
            ok = ts in (0, self.sysid)
        else:
            ok = ts == self.sysid and tc in (1, 0)
        if not ok:
            self._ack(command, MavResult.FAILED, src, ch)
            return
        handler = COMMANDS.get(command)
        self.command_src = src
        if handler is not None:
            post: list[Callable[[], None]] = []
            result = handler(self, p, ch, post)
            if result is not None:      # (None: Commander answers nothing)
                self._ack(command, result, src, ch if getattr(handler, "mavlink_own", False) else None)
            for fn in post:
                fn()
        elif command not in _IGNORED_COMMANDS:
            self._ack(command, MavResult.UNSUPPORTED, src, None)

    # ---- messages ----

    @INCOMING(M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED)
    def _on_set_position_target_local_ned(self, msg, ch: Channel) -> None:
        """LOCAL_NED (in this vehicle's EKF frame) or BODY_NED velocities and accelerations; any
        other frame: "coordinate frame N unsupported", nothing changes."""
        if int(msg.target_system) not in (0, self.sysid) or int(msg.target_component) not in (0, 1):
            return
        mask, frame = int(msg.type_mask), int(msg.coordinate_frame)
        pos, vel, acc = (np.full(3, np.nan) for _ in range(3))
        if frame == M.MAV_FRAME_LOCAL_NED:
            for k, (p_v, v_v, a_v) in enumerate(((msg.x, msg.vx, msg.afx), (msg.y, msg.vy, msg.afy),
                                                 (msg.z, msg.vz, msg.afz))):
                pos[k] = np.nan if mask & (1 << k) else p_v
                vel[k] = np.nan if mask & (8 << k) else v_v
                acc[k] = np.nan if mask & (64 << k) else a_v
            pos = pos + self.ekf_origin_ned_m     # the EKF frame to the fleet's
        elif frame == M.MAV_FRAME_BODY_NED:
            yaw = float(self._state().yaw_rad[self.index])
            c, s = math.cos(yaw), math.sin(yaw)
            if not mask & codec.VEL_IGNORE:
                b = [0.0 if mask & (8 << k) else v for k, v in enumerate((msg.vx, msg.vy, msg.vz))]
                vel = np.array([c * b[0] - s * b[1], s * b[0] + c * b[1], b[2]])
            if not mask & codec.ACC_IGNORE:
                b = [0.0 if mask & (64 << k) else v for k, v in enumerate((msg.afx, msg.afy, msg.afz))]
                acc = np.array([c * b[0] - s * b[1], s * b[0] + c * b[1], b[2]])
        else:
            self.text(2, f"SET_POSITION_TARGET_LOCAL_NED coordinate frame {frame} unsupported\t")
            return
        yaw_sp = math.nan if mask & codec.YAW_IGNORE else float(msg.yaw)
        rate_sp = math.nan if mask & codec.YAW_RATE_IGNORE else float(msg.yaw_rate)
        self.offboard_setpoint(pos, vel, acc, yaw_sp, rate_sp, mask)

    def offboard_setpoint(self, pos, vel, acc, yaw: float, yaw_rate: float, mask: int) -> None:
        """offboard_control_mode (any nav state) and, in OFFBOARD, the trajectory setpoint.
        A NaN component counts as not given (as ``isAllNan`` does); none at all: "invalid"."""
        o = self.offboard
        has_p, has_v, has_a = (not np.isnan(x).all() for x in (pos, vel, acc))
        if has_a and mask & codec.FORCE_SET:
            self.text(2, "SET_POSITION_TARGET_LOCAL_NED force not supported\t")
            return
        if not (has_p or has_v or has_a):
            self.text(2, "SET_POSITION_TARGET_LOCAL_NED invalid\t")
            return
        o.last_us, o.position, o.velocity, o.acceleration = self.now_us, has_p, has_v, has_a
        if self.nav_state == NavState.OFFBOARD:
            o.sp_us = self.now_us
            # a non-finite value is not a number the controller can use: it is not controlled
            o.pos_ned_m = np.where(np.isfinite(pos) & (np.abs(pos) < 1e7), pos, np.nan)
            o.vel_ned_m_s = np.where(np.isfinite(vel) & (np.abs(vel) < 1e3), vel, np.nan)
            o.acc_ned_m_s2 = np.where(np.isfinite(acc) & (np.abs(acc) < 1e3), acc, np.nan)
            o.yaw_rad, o.yaw_rate_rad_s = yaw, yaw_rate

    @INCOMING(M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT)
    def _on_set_position_target_global_int(self, msg, ch: Channel) -> None:
        """Global position (needs a global position estimate), NED velocities and accelerations."""
        if int(msg.target_system) not in (0, self.sysid) or int(msg.target_component) not in (0, 1):
            return
        mask = int(msg.type_mask)
        pos = np.full(3, np.nan)
        if not mask & codec.POS_IGNORE:
            if self.health.global_position_invalid:
                return
            n, e = self.latlon_to_ne(float(msg.lat_int), float(msg.lon_int))
            frame = int(msg.coordinate_frame)
            amsl = frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT)
            down = self.origin.alt_m - (float(msg.alt) if amsl else self.home_alt_amsl_m + float(msg.alt))
            pos = np.array([n, e, down])
        vel = np.array([np.nan if mask & (8 << k) else v for k, v in enumerate((msg.vx, msg.vy, msg.vz))])
        acc = np.array([np.nan if mask & (64 << k) else a for k, a in enumerate((msg.afx, msg.afy, msg.afz))])
        self.offboard_setpoint(pos, vel, acc, math.nan if mask & codec.YAW_IGNORE else float(msg.yaw),
                               math.nan if mask & codec.YAW_RATE_IGNORE else float(msg.yaw_rate), mask)

    @INCOMING(M.MAVLINK_MSG_ID_SET_MODE)
    def _on_set_mode(self, msg, ch: Channel) -> None:
        """SET_MODE (deprecated): as DO_SET_MODE from custom_mode's main and sub bytes, no ACK."""
        if int(msg.target_system) != self.sysid:
            return
        custom = int(msg.custom_mode)
        want = nav_state_for_set_mode(int(msg.base_mode) & 0xFF, (custom >> 16) & 0xFF, (custom >> 24) & 0xFF)
        if isinstance(want, NavState):
            self.change_mode(want)

    @INCOMING(M.MAVLINK_MSG_ID_TIMESYNC)
    def _on_timesync(self, msg, ch: Channel) -> None:
        """MavlinkTimesync: a request (tc1 0) is answered with our time in tc1."""
        if int(msg.tc1) == 0:
            ch.send(ch.packer.timesync(self.uptime_us * 1000, int(msg.ts1)))

    @INCOMING(M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST)
    def _on_param_request_list(self, msg, ch: Channel) -> None:
        if int(msg.target_system) not in (0, self.sysid):
            return
        n = len(self.params)
        for idx in range(n):
            spec, value = self.params.by_index(idx)
            ch.send(ch.packer.param_value(spec.name, value, spec.ptype, n, idx))

    @INCOMING(M.MAVLINK_MSG_ID_PARAM_REQUEST_READ)
    def _on_param_request_read(self, msg, ch: Channel) -> None:
        if int(msg.target_system) not in (0, self.sysid):
            return
        table = self.params.table
        if msg.param_index >= 0:
            idx = int(msg.param_index)
        else:
            name = param_name(msg.param_id)
            if name not in table.index_by_name:
                return
            idx = table.index_by_name[name]
        spec, value = self.params.by_index(idx)
        ch.send(ch.packer.param_value(spec.name, value, spec.ptype, len(self.params), idx))

    @INCOMING(M.MAVLINK_MSG_ID_PARAM_SET)
    def _on_param_set(self, msg, ch: Channel) -> None:
        if int(msg.target_system) != self.sysid:
            return
        name = param_name(msg.param_id)
        table = self.params.table
        if name not in table.index_by_name or not math.isfinite(float(msg.param_value)):
            return
        stored = self.params.set(name, float(msg.param_value))
        self.params_changed()
        spec = table.by_name[name]
        ch.send(ch.packer.param_value(name, stored, spec.ptype, len(self.params), table.index_by_name[name]))
