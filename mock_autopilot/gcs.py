"""GCS_MAVLink: what the vehicle does with each received message and command.

Mixed into :class:`mock_autopilot.vehicle.Vehicle` (methods use its state); every handler
is registered in :mod:`mock_autopilot.dispatch` by pymavlink message id or MAV_CMD.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot import codec, mission
from mock_autopilot import dynamics as dyn
from mock_autopilot.arming import MAGIC_FORCE_ARM, MAGIC_FORCE_DISARM
from mock_autopilot.channel import Channel
from mock_autopilot.dispatch import COMMANDS, INCOMING
from mock_autopilot.modes import TAKEOFF_MODES, CopterMode, MavResult, Severity
from mock_autopilot.params import INDEX_BY_NAME, ParamError, param_name
from mock_autopilot.rc import decode_override
from mock_autopilot.telemetry import STREAMABLE, is_known_message

M = mavlink2
#: Location::LOCATION_ALT_MAX_M: the largest altitude a location command may carry (m).
_LOCATION_ALT_MAX_M = 83000.0
#: Commands whose param5..7 are a location (GCS_MAVLINK::command_long_stores_location), and the
#: frame ArduPilot assumes for them over COMMAND_LONG (mav_frame_for_command_long; missing = none).
_LOCATION_COMMANDS = frozenset({M.MAV_CMD_DO_SET_HOME, M.MAV_CMD_DO_SET_ROI, M.MAV_CMD_DO_SET_ROI_LOCATION,
                                M.MAV_CMD_DO_REPOSITION, M.MAV_CMD_EXTERNAL_POSITION_ESTIMATE,
                                48002})  # MAV_CMD_DO_SET_GLOBAL_ORIGIN (newer than this pymavlink)
_LONG_LOCATION_FRAMES = {M.MAV_CMD_DO_SET_HOME: M.MAV_FRAME_GLOBAL,
                         M.MAV_CMD_DO_SET_ROI: M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                         M.MAV_CMD_DO_SET_ROI_LOCATION: M.MAV_FRAME_GLOBAL_RELATIVE_ALT}
#: Mission commands whose x, y, z are a location (AP_Mission::stored_in_location), among those
#: the mock knows: NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF, NAV_LOITER_UNLIM, NAV_RETURN_TO_LAUNCH.
_ITEM_LOCATIONS = frozenset({M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF,
                             M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_RETURN_TO_LAUNCH})
#: SET_POSITION_TARGET type_mask: position only (velocity, acceleration, yaw, yaw rate ignored).
_POSITION_ONLY = codec.VEL_IGNORE | codec.ACC_IGNORE | codec.YAW_IGNORE | codec.YAW_RATE_IGNORE


class CommandParams(list):
    """A command's param1..7 (COMMAND_INT: param1..4, x, y, z) and the frame of the location in
    them (COMMAND_INT's own; the one ArduPilot assumes over COMMAND_LONG; None: no location)."""

    frame: int | None = None


class GcsLink:
    """Message and command handlers (GCS_MAVLINK / GCS_MAVLINK_Copter)."""

    def handle(self, msg, ch: Channel) -> None:
        """Process one decoded message from ``ch`` (never raises)."""
        if not self._powered():
            return              # not powered up: nobody reads the port yet
        self.texts_deferred = []  # texts follow the answer (gcs().send_text queues them)
        try:
            handler = INCOMING.get(msg.get_msgId())
            if handler is not None:
                handler(self, msg, ch)
        except (ValueError, OverflowError, TypeError, ZeroDivisionError, ParamError):
            pass  # out-of-range input: dropped, as ArduPilot drops what it cannot decode
        except Exception:  # noqa: BLE001 - a vehicle must never die on input; count it
            self.handler_errors += 1
        self.flush_deferred()

    def _for_us(self, msg, comp_field: str | None = "target_component") -> bool:
        ts = getattr(msg, "target_system", 0)
        if ts not in (0, self.sysid):
            return False
        if comp_field is None:
            return True
        tc = getattr(msg, comp_field, 0)
        return tc in (0, 1)

    @INCOMING(M.MAVLINK_MSG_ID_HEARTBEAT)
    def _on_heartbeat(self, msg, ch: Channel) -> None:
        if msg.get_srcSystem() == int(self.params["SYSID_MYGCS"]):
            self.gcs_last_seen_us = self.now_us

    @INCOMING(M.MAVLINK_MSG_ID_COMMAND_LONG)
    def _on_command_long(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        command = int(msg.command)
        p = CommandParams([msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                           msg.param7])
        if command in _LOCATION_COMMANDS:
            # try_command_long_as_command_int: a location command needs an assumed frame
            # (DO_REPOSITION has none: COMMAND_INT only), its lat/lon become degE7
            p.frame = _LONG_LOCATION_FRAMES.get(command)
            if p.frame is None:
                self._command(command, p, msg, ch, unsupported=True)
                return
            p[4], p[5] = _long_loc_param(p[4]), _long_loc_param(p[5])
        self._command(command, p, msg, ch)

    @INCOMING(M.MAVLINK_MSG_ID_COMMAND_INT)
    def _on_command_int(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        p = CommandParams([msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
                           float(msg.z)])
        p.frame = int(msg.frame)
        self._command(int(msg.command), p, msg, ch)

    def _command(self, command: int, p: "CommandParams", msg, ch: Channel, unsupported: bool = False) -> None:
        handler = None if unsupported else COMMANDS.get(command)
        post: list[Callable[[], None]] = []
        result = MavResult.UNSUPPORTED if handler is None else handler(self, p, ch, post)
        ch.send(ch.packer.command_ack(command, int(result), msg.get_srcSystem(),
                                      msg.get_srcComponent()))
        for fn in post:
            fn()

    @INCOMING(M.MAVLINK_MSG_ID_SET_MODE)
    def _on_set_mode(self, msg, ch: Channel) -> None:
        if msg.target_system != self.sysid:
            return
        if int(msg.base_mode) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.set_mode_checked(float(msg.custom_mode))

    @INCOMING(M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST)
    def _on_param_request_list(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        n = len(self.params)
        for idx in range(n):
            spec, value = self.params.by_index(idx)
            ch.send(ch.packer.param_value(spec.name, value, spec.ptype, n, idx))

    @INCOMING(M.MAVLINK_MSG_ID_PARAM_REQUEST_READ)
    def _on_param_request_read(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        n = len(self.params)
        if msg.param_index >= 0:
            spec, value = self.params.by_index(int(msg.param_index))
            idx = int(msg.param_index)
        else:
            name = param_name(msg.param_id)
            if name not in INDEX_BY_NAME:
                return
            idx = INDEX_BY_NAME[name]
            spec, value = self.params.by_index(idx)
        ch.send(ch.packer.param_value(spec.name, value, spec.ptype, n, idx))

    @INCOMING(M.MAVLINK_MSG_ID_PARAM_SET)
    def _on_param_set(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        name = param_name(msg.param_id)
        if name not in INDEX_BY_NAME:
            return
        value = float(msg.param_value)
        if not math.isfinite(value):
            return
        stored = self.params.set(name, value)
        spec, _ = self.params.by_index(INDEX_BY_NAME[name])
        if name == "SYSID_THISMAV":
            for c in self.channels:
                c.packer.set_sysid(self.sysid)
        self.dyn_params = dyn.DynamicsParams.from_arducopter(self.params.as_dict())
        n = len(self.params)
        # ArduPilot announces the new value on every channel, index -1 (0xFFFF).
        self.broadcast(lambda pk: pk.param_value(name, stored, spec.ptype, n, -1))

    @INCOMING(M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED)
    def _on_set_position_target_local_ned(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        self.apply_setpoint(codec.decode_local_setpoint(msg))

    @INCOMING(M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT)
    def _on_set_position_target_global_int(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        if self.mode != CopterMode.GUIDED:
            return
        mask = int(msg.type_mask)
        if mask & codec.FORCE_SET and not mask & codec.ACC_IGNORE:
            self.guided_stop()          # "Force inputs are not supported" (before any frame check)
            return
        # ArduCopter checks the altitude frame only when the position is used.
        if not mask & codec.POS_IGNORE and int(msg.coordinate_frame) not in codec.GLOBAL_FRAMES:
            self.guided_stop()
            return
        sp = codec.decode_global_setpoint(msg, self.origin, self.home_alt_amsl_m)
        if mask & codec.POS_IGNORE:
            sp = replace(sp, frame=mavlink2.MAV_FRAME_LOCAL_NED)
        self.apply_setpoint(sp)

    @INCOMING(M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM)
    def _on_request_data_stream(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        self.request_data_stream(ch, int(msg.req_stream_id), int(msg.req_message_rate),
                                 int(msg.start_stop))

    @INCOMING(M.MAVLINK_MSG_ID_TIMESYNC)
    def _on_timesync(self, msg, ch: Channel) -> None:
        if int(msg.tc1) == 0:
            ch.send(ch.packer.timesync(self.now_us * 1000, int(msg.ts1)))

    @INCOMING(M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL)
    def _on_file_transfer_protocol(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        payload = bytes(msg.payload)
        op = codec.ftp_opcode(payload)
        ts, tc = msg.get_srcSystem(), msg.get_srcComponent()
        if op in (codec.FTP_OP_TERMINATE, codec.FTP_OP_RESET):
            ch.send(ch.packer.ftp_ack(payload, ts, tc))
        else:
            # No file system: every open/list/read fails with ENOENT, which makes MAVProxy,
            # MAVSDK and QGC give up on @PARAM/param.pck and use PARAM_REQUEST_LIST at once.
            ch.send(ch.packer.ftp_nak(payload, codec.FTP_ERR_FAIL_ERRNO, codec.ENOENT, ts, tc))

    @INCOMING(M.MAVLINK_MSG_ID_RC_CHANNELS_OVERRIDE)
    def _on_rc_channels_override(self, msg, ch: Channel) -> None:
        # handle_rc_channels_override: only from our GCS (SYSID_MYGCS); it also counts as
        # that GCS being alive.
        if not self._for_us(msg) or msg.get_srcSystem() != int(self.params["SYSID_MYGCS"]):
            return
        for channel, pwm in decode_override(msg):
            self.rc.set_override(channel, pwm, self.now_us)
        self.gcs_last_seen_us = self.now_us

    @INCOMING(M.MAVLINK_MSG_ID_SETUP_SIGNING)
    def _on_setup_signing(self, msg, ch: Channel) -> None:
        # GCS_MAVLINK::handle_setup_signing: refused while armed, else key on every link.
        if not self._for_us(msg):
            return
        if self.armed:
            self.text(Severity.WARNING, "ERROR: Won't setup signing when armed")
            return
        self.signing.setup(bytes(msg.secret_key), int(msg.initial_timestamp))

    @INCOMING(M.MAVLINK_MSG_ID_MISSION_ITEM_INT, M.MAVLINK_MSG_ID_MISSION_ITEM)
    def _on_mission_item(self, msg, ch: Channel) -> None:
        """GCS_MAVLINK::handle_mission_item: ``current`` 2 is a GUIDED-mode waypoint (what
        DroneKit's ``simple_goto`` and MAVProxy's ``guided`` send), 3 an altitude change; any other
        item is part of an upload (mock_autopilot.mission; none open: ERROR)."""
        if not self._for_us(msg):
            return
        mtype = int(getattr(msg, "mission_type", 0))
        current, command = int(msg.current), int(msg.command)
        x, y, result = msg.x, msg.y, M.MAV_MISSION_ACCEPTED
        is_float = msg.get_msgId() == M.MAVLINK_MSG_ID_MISSION_ITEM
        if is_float and (command in _ITEM_LOCATIONS or command in mission.LOCATION_COMMANDS):
            # convert_MISSION_ITEM_to_MISSION_ITEM_INT: degrees checked, then * 1e7 in float32
            result = _check_latlon_deg(x, y)
            if result == M.MAV_MISSION_ACCEPTED:
                x, y = (int(np.float32(v) * np.float32(1e7)) for v in (x, y))
        elif is_float:
            x, y = (int(v) if math.isfinite(v) and abs(v) < 2**31 else 0 for v in (x, y))
        guided = mtype == M.MAV_MISSION_TYPE_MISSION and current in (2, 3)
        params = (msg.param1, msg.param2, msg.param3, msg.param4)
        if result == M.MAV_MISSION_ACCEPTED and not guided:
            self.mission_upload_item(msg, ch, int(msg.seq), command, int(msg.frame), params, x, y, float(msg.z),
                                     is_float)
            return
        if result == M.MAV_MISSION_ACCEPTED:
            result = self._guided_item(current, command, int(msg.frame), x, y, float(msg.z), params)
        ch.send(ch.packer.pack(M.MAVLink_mission_ack_message(
            msg.get_srcSystem(), msg.get_srcComponent(), result, mtype)))

    def _guided_item(self, current: int, command: int, frame: int, lat: int, lon: int, alt: float,
                     params: tuple) -> int:
        """A GUIDED-mode mission item: AP_Mission::mavlink_int_to_mission_cmd, then (current 2)
        ModeAuto::do_guided; returns the MAV_MISSION_RESULT."""
        if command not in _ITEM_LOCATIONS and command != M.MAV_CMD_CONDITION_YAW:
            return M.MAV_MISSION_UNSUPPORTED  # (the mock knows no other mission command)
        if command in _ITEM_LOCATIONS:
            if not abs(lat) <= 90e7:
                return M.MAV_MISSION_INVALID_PARAM5_X
            if not abs(lon) <= 180e7:
                return M.MAV_MISSION_INVALID_PARAM6_Y
            if math.isnan(alt) or abs(alt) >= _LOCATION_ALT_MAX_M:
                return M.MAV_MISSION_INVALID_PARAM7
            if frame not in codec.GLOBAL_FRAMES and frame != M.MAV_FRAME_MISSION:
                return M.MAV_MISSION_UNSUPPORTED_FRAME
        if current == 3:
            return M.MAV_MISSION_ACCEPTED  # an altitude change: in GUIDED nothing moves (measured)
        if self.mode != CopterMode.GUIDED:
            return M.MAV_MISSION_ERROR
        if command == M.MAV_CMD_CONDITION_YAW:
            self._condition_yaw(params[0], params[2], params[3], params[1])
            return M.MAV_MISSION_ACCEPTED
        if command != M.MAV_CMD_NAV_WAYPOINT:
            return M.MAV_MISSION_ERROR  # do_guided: "reject unrecognised command"
        self._set_destination(frame, lat, lon, alt)
        return M.MAV_MISSION_ACCEPTED

    def _set_destination(self, frame: int, lat: float, lon: float, alt_m: float) -> None:
        """ModeGuided::set_destination: hold position at (lat, lon degE7, alt_m), the altitude
        AMSL in the GLOBAL frames, else above home (flat terrain)."""
        north, east = codec.latlon_e7_to_ned(self.origin, float(lat), float(lon))
        amsl = frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_MISSION)
        down = self.origin.alt_m - (alt_m if amsl else self.home_alt_amsl_m + alt_m)
        self.apply_setpoint(codec.LocalSetpoint(M.MAV_FRAME_LOCAL_NED, _POSITION_ONLY,
                                                np.array([north, east, down]), np.zeros(3), np.zeros(3),
                                                0.0, 0.0))

    # ---- commands ----

    @COMMANDS(M.MAV_CMD_COMPONENT_ARM_DISARM)
    def _cmd_arm(self, p, ch, post) -> MavResult:
        if p[0] == 0.0:
            return MavResult.ACCEPTED if self.disarm(force=p[1] == MAGIC_FORCE_DISARM) \
                else MavResult.FAILED
        if p[0] == 1.0:
            if self.armed:
                return MavResult.ACCEPTED
            return MavResult.ACCEPTED if self.arm(force=p[1] == MAGIC_FORCE_DISARM
                                                  or p[1] == MAGIC_FORCE_ARM) \
                else MavResult.FAILED
        return MavResult.UNSUPPORTED

    @COMMANDS(M.MAV_CMD_DO_SET_MODE)
    def _cmd_do_set_mode(self, p, ch, post) -> MavResult:
        # Only the custom-mode bit of param1 counts (p1=129 does not arm); a NaN p1 has no
        # bits. ArduPilot 4.7 SITL dies here on NaN; the mock answers DENIED.
        base = p[0]
        if not math.isfinite(base) or not (int(base) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return MavResult.DENIED
        return MavResult.ACCEPTED if self.set_mode_checked(p[1]) else MavResult.FAILED

    @COMMANDS(M.MAV_CMD_NAV_TAKEOFF)
    def _cmd_takeoff(self, p, ch, post) -> MavResult:
        if p.frame is not None and p.frame != M.MAV_FRAME_GLOBAL_RELATIVE_ALT:
            return MavResult.DENIED  # over COMMAND_INT only this frame (handle_MAV_CMD_NAV_TAKEOFF)
        alt = p[6]
        if (not self.armed or not self.land_complete or self.mode not in TAKEOFF_MODES
                or not math.isfinite(alt) or alt <= 0.0):
            return MavResult.FAILED
        self.start_takeoff(float(alt))
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_NAV_LAND)
    def _cmd_land(self, p, ch, post) -> MavResult:
        return MavResult.ACCEPTED if self.set_mode(CopterMode.LAND) else MavResult.FAILED

    @COMMANDS(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    def _cmd_rtl(self, p, ch, post) -> MavResult:
        return MavResult.ACCEPTED if self.set_mode(CopterMode.RTL) else MavResult.FAILED

    @COMMANDS(M.MAV_CMD_DO_CHANGE_SPEED)
    def _cmd_change_speed(self, p, ch, post) -> MavResult:
        speed = p[1]
        if not math.isfinite(speed) or speed <= 0.0 or self.mode != CopterMode.GUIDED:
            return MavResult.FAILED
        if int(p[0]) in (0, 1):
            self.guided.speed_xy_m_s = float(speed)
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_REQUEST_MESSAGE)
    def _cmd_request_message(self, p, ch, post) -> MavResult:
        if not math.isfinite(p[0]):
            return MavResult.DENIED
        mid = int(p[0])
        if not is_known_message(mid):  # handle_command_request_message: FAILED, no text (measured)
            return MavResult.FAILED

        def send_once() -> None:
            data = self.build(mid, ch.packer) if mid in STREAMABLE else None
            if data is not None:
                ch.send(data)
        post.append(send_once)
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_DO_REPOSITION)
    def _cmd_reposition(self, p, ch, post) -> MavResult:
        """GCS_MAVLINK_Copter::handle_command_int_do_reposition (COMMAND_INT only): fly to
        (x, y, z) in GUIDED, entering GUIDED when param2 has MAV_DO_REPOSITION_FLAGS_CHANGE_MODE.
        Ground speed (param1) and yaw (param4) are not used there either."""
        change_mode = math.isfinite(p[1]) and int(p[1]) & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        if self.mode != CopterMode.GUIDED and not change_mode:
            return MavResult.DENIED
        lat, lon, alt = p[4], p[5], p[6]
        if not (abs(lat) <= 90e7 and abs(lon) <= 180e7):  # check_latlng
            return MavResult.DENIED
        if math.isnan(alt) or abs(alt) > _LOCATION_ALT_MAX_M or p.frame not in codec.GLOBAL_FRAMES:
            return MavResult.DENIED  # location_from_command_t
        relative = p.frame not in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT)
        if (lat == 0 and lon == 0) or (relative and round(alt * 100.0) == 0):
            return MavResult.DENIED  # Location::sanitize changed it: "not valid"
        if self.mode != CopterMode.GUIDED and not self.set_mode(CopterMode.GUIDED):
            return MavResult.FAILED
        self._set_destination(p.frame, lat, lon, alt)
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_CONDITION_YAW)
    def _cmd_condition_yaw(self, p, ch, post) -> MavResult:
        """handle_MAV_CMD_CONDITION_YAW: heading param1 deg (0..360), param2 turn rate deg/s (0: the
        default), param3 direction (-1 ccw, 1 cw, 0 the short way), param4 1 = relative to the
        current heading; in GUIDED the heading is held until the next setpoint. Measured: 90 deg
        at 10 deg/s takes 9 s; 90 -> 0 clockwise at 30 deg/s turns 270 deg."""
        return MavResult.ACCEPTED if self._condition_yaw(p[0], p[2], p[3], p[1]) else MavResult.FAILED

    def _condition_yaw(self, angle: float, direction: float, relative: float, rate_deg_s: float = 0.0) -> bool:
        """Mode::AutoYaw::set_fixed_yaw_rad's target (deg); False for values ArduCopter refuses."""
        if not (0.0 <= angle <= 360.0 and relative in (0.0, 1.0)):
            return False
        if self.mode == CopterMode.GUIDED:
            yaw_now = float(self._state().yaw_rad[self.index])
            if relative:
                turn = math.radians(angle) * (-1.0 if direction < 0 else 1.0)
            else:
                d = math.radians(angle) - yaw_now
                turn = math.atan2(math.sin(d), math.cos(d))  # the short way, unless a direction is asked
                if direction > 0 and turn < 0.0:
                    turn += 2.0 * math.pi
                elif direction < 0 and turn > 0.0:
                    turn -= 2.0 * math.pi
            g = self.guided
            g.yaw_rad = math.atan2(math.sin(yaw_now + turn), math.cos(yaw_now + turn))
            g.yaw_rate_rad_s = 0.0
            rate = math.radians(rate_deg_s) if math.isfinite(rate_deg_s) and rate_deg_s > 0.0 else 0.0
            if rate == 0.0 and abs(turn) > math.pi:
                rate = self.dyn_params.yaw_slew_rad_s  # the long way at the default rate
            g.yaw_turn_rad = turn if rate > 0.0 and turn != 0.0 else 0.0
            g.yaw_turn_rate_rad_s = math.copysign(rate, turn)
            g.yaw_turn_last_rad = yaw_now
        return True

    @COMMANDS(M.MAV_CMD_DO_SET_ROI_NONE)
    def _cmd_roi_none(self, p, ch, post) -> MavResult:
        return MavResult.ACCEPTED  # clears the mount's ROI: the mock has no mount, nothing to clear

    @COMMANDS(M.MAV_CMD_DO_SET_ROI_LOCATION, M.MAV_CMD_DO_SET_ROI)
    def _cmd_roi(self, p, ch, post) -> MavResult:
        # handle_command_do_set_roi: a location is checked, then given to the mount (none here)
        return MavResult.ACCEPTED if abs(p[4]) <= 90e7 and abs(p[5]) <= 180e7 else MavResult.FAILED

    @COMMANDS(M.MAV_CMD_DO_PAUSE_CONTINUE)
    def _cmd_pause_continue(self, p, ch, post) -> MavResult:
        """handle_command_pause_continue: 0 pauses, 1 resumes; only GUIDED can (here: the mock has
        no mission to pause in AUTO). A paused GUIDED stops and stays stopped, new setpoints
        included, until resumed or GUIDED is entered again, as ModeGuided's pause does."""
        what = int(p[0]) & 0xFF if math.isfinite(p[0]) else 0
        if what not in (0, 1):
            return MavResult.DENIED
        if self.mode != CopterMode.GUIDED:
            self.text(Severity.INFO, "Failed to pause" if what == 0 else "Failed to resume")
            return MavResult.FAILED
        self.guided_paused = what == 0
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_NAV_LOITER_UNLIM)
    def _cmd_loiter_unlim(self, p, ch, post) -> MavResult:
        return MavResult.ACCEPTED if self.set_mode(CopterMode.LOITER) else MavResult.FAILED

    @COMMANDS(M.MAV_CMD_DO_SET_SERVO)
    def _cmd_set_servo(self, p, ch, post) -> MavResult:
        """AP_ServoRelayEvents::do_set_servo: a free output takes the PWM (the mock drives no
        servo, so nothing else changes); a motor's output (1-4 on a quad) is refused."""
        channel = int(p[0]) & 0xFF if math.isfinite(p[0]) else 0
        if not 1 <= channel <= 32:
            return MavResult.FAILED
        if channel <= 4:
            self.text(Severity.INFO, f"ServoRelayEvent: Channel {channel} is already in use")
            return MavResult.FAILED
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_DO_SET_HOME)
    def _cmd_set_home(self, p, ch, post) -> MavResult:
        """handle_command_do_set_home: param1 1 (or lat = lon = 0) = the current location, else
        the location given (COMMAND_LONG: AMSL); home is then locked (arming no longer moves it)
        and HOME_POSITION and GPS_GLOBAL_ORIGIN go out, as AP_AHRS::set_home sends them."""
        if p[0] == 1.0 or (p[4] == 0 and p[5] == 0):
            if not self.ekf_ok:
                return MavResult.FAILED  # no location yet
            home = self._pos().copy()
        elif p[0] != 0.0:
            return MavResult.FAILED
        else:
            alt = p[6]
            if math.isnan(alt) or abs(alt) > _LOCATION_ALT_MAX_M or p.frame not in codec.GLOBAL_FRAMES:
                return MavResult.DENIED
            if not self.origin_set or not (abs(p[4]) <= 90e7 and abs(p[5]) <= 180e7):
                return MavResult.FAILED  # Copter::set_home: no EKF origin; AP_AHRS::set_home: check_latlng
            north, east = codec.latlon_e7_to_ned(self.origin, float(p[4]), float(p[5]))
            amsl = p.frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT)
            home = np.array([north, east, self.origin.alt_m - (alt if amsl else self.home_alt_amsl_m + alt)])
        self.home_ned_m, self.home_set, self.home_locked = home, True, True
        post.append(self._send_home_and_origin)
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_MISSION_START)
    def _cmd_mission_start(self, p, ch, post) -> MavResult:
        if p[0] != 0.0 or p[1] != 0.0:  # first/last item: not supported
            return MavResult.DENIED
        # without a mission AUTO's init fails ("Mode change to AUTO failed: init failed")
        if not self.set_mode(CopterMode.AUTO):
            return MavResult.FAILED
        self.auto_armed = True
        if not self.mission_running() and not self.auto_waiting:
            self._start_or_resume()
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_DO_SET_MISSION_CURRENT)
    def _cmd_set_mission_current(self, p, ch, post) -> MavResult:
        # GCS_MAVLINK::handle_command_do_set_mission_current; MISSION_CURRENT to everyone after
        seq = int(p[0]) if math.isfinite(p[0]) and 0 <= p[0] < 2**16 else -1
        if not 0 <= seq < self.mission_count:
            return MavResult.DENIED
        reset = p[1] == 1.0
        if reset:
            self.mission_reset()
        if not self.mission_set_current(seq):
            return MavResult.FAILED
        if reset and self.mode == CopterMode.AUTO and not self.mission_running():
            self._start_or_resume()
        post.append(lambda: self.broadcast(self.build_mission_current))
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES)
    def _cmd_autopilot_caps(self, p, ch, post) -> MavResult:
        post.append(lambda: ch.send(ch.packer.autopilot_version(self.sysid)))
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_GET_HOME_POSITION)
    def _cmd_get_home(self, p, ch, post) -> MavResult:
        # handle_command_get_home_position: FAILED before home, else HOME and ORIGIN.
        if not self.home_set:
            return MavResult.FAILED

        def send() -> None:
            for mid in (M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN):
                data = self.build(mid, ch.packer)
                if data is not None:
                    ch.send(data)
        post.append(send)
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_BATTERY_RESET)
    def _cmd_battery_reset(self, p, ch, post) -> MavResult:
        # param1 battery mask (uint16), param2 percentage left; ACCEPTED as reset_remaining_mask
        return MavResult.ACCEPTED if self.reset_battery(p[0], p[1]) else MavResult.FAILED

    @COMMANDS(M.MAV_CMD_SET_MESSAGE_INTERVAL)
    def _cmd_set_interval(self, p, ch, post) -> MavResult:
        return self.set_message_interval(ch, p[0], p[1])

    @COMMANDS(M.MAV_CMD_GET_MESSAGE_INTERVAL)
    def _cmd_get_interval(self, p, ch, post) -> MavResult:
        return self.get_message_interval(ch, p[0])




def _check_latlon_deg(lat: float, lon: float) -> int:
    """MISSION_ITEM's lat/lon (degrees) as convert_MISSION_ITEM_to_MISSION_ITEM_INT checks them."""
    if not abs(lat) <= 90.0:
        return M.MAV_MISSION_INVALID_PARAM5_X
    if not abs(lon) <= 180.0:
        return M.MAV_MISSION_INVALID_PARAM6_Y
    return M.MAV_MISSION_ACCEPTED


def _long_loc_param(deg: float) -> float:
    """convert_COMMAND_LONG_loc_param: degrees to degE7 in float32, as ArduPilot builds it
    (-fsingle-precision-constant: -35.3630 arrives as -353629984, measured); NaN is 0; a value
    int32 cannot hold comes out as x86's conversion gives it, INT32_MIN."""
    if math.isnan(deg):
        return 0.0
    if not abs(deg) < 214.0:
        return float(-2**31)
    return float(int(np.float32(deg) * np.float32(1e7)))
