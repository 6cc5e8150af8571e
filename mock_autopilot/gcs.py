"""GCS_MAVLink: what the vehicle does with each received message and command.

Mixed into :class:`mock_autopilot.vehicle.Vehicle` (methods use its state); every handler
is registered in :mod:`mock_autopilot.dispatch` by pymavlink message id or MAV_CMD.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot import codec
from mock_autopilot import dynamics as dyn
from mock_autopilot.arming import MAGIC_FORCE_ARM, MAGIC_FORCE_DISARM
from mock_autopilot.channel import Channel
from mock_autopilot.dispatch import COMMANDS, INCOMING
from mock_autopilot.modes import TAKEOFF_MODES, CopterMode, MavResult, Severity
from mock_autopilot.params import INDEX_BY_NAME, ParamError
from mock_autopilot.rc import decode_override
from mock_autopilot.telemetry import STREAMABLE, is_known_message

M = mavlink2


class GcsLink:
    """Message and command handlers (GCS_MAVLINK / GCS_MAVLINK_Copter)."""

    def handle(self, msg, ch: Channel) -> None:
        """Process one decoded message from ``ch`` (never raises)."""
        if not self._powered():
            return              # not powered up: nobody reads the port yet
        try:
            handler = INCOMING.get(msg.get_msgId())
            if handler is not None:
                handler(self, msg, ch)
        except (ValueError, OverflowError, TypeError, ZeroDivisionError, ParamError):
            # Out-of-range input: dropped, as ArduPilot drops what it cannot decode.
            return
        except Exception:  # noqa: BLE001 - a vehicle must never die on input; count it
            self.handler_errors += 1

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
        p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._command(int(msg.command), p, msg, ch)

    @INCOMING(M.MAVLINK_MSG_ID_COMMAND_INT)
    def _on_command_int(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        p = [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
             float(msg.z)]
        self._command(int(msg.command), p, msg, ch)

    def _command(self, command: int, p: list[float], msg, ch: Channel) -> None:
        handler = COMMANDS.get(command)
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
            name = _param_name(msg.param_id)
            if name not in INDEX_BY_NAME:
                return
            idx = INDEX_BY_NAME[name]
            spec, value = self.params.by_index(idx)
        ch.send(ch.packer.param_value(spec.name, value, spec.ptype, n, idx))

    @INCOMING(M.MAVLINK_MSG_ID_PARAM_SET)
    def _on_param_set(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        name = _param_name(msg.param_id)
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

    @INCOMING(M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST)
    def _on_mission_request_list(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        mtype = int(getattr(msg, "mission_type", 0))
        # ArduCopter's mission always holds home as item 0; fence/rally lists are empty.
        count = 1 if mtype == 0 else 0
        ch.send(ch.packer.pack(M.MAVLink_mission_count_message(
            msg.get_srcSystem(), msg.get_srcComponent(), count, mtype)))

    @INCOMING(M.MAVLINK_MSG_ID_MISSION_REQUEST_INT, M.MAVLINK_MSG_ID_MISSION_REQUEST)
    def _on_mission_request_int(self, msg, ch: Channel) -> None:
        if not self._for_us(msg) or int(msg.seq) != 0 or int(getattr(msg, "mission_type", 0)):
            return
        lat, lon = codec.ned_to_latlon_e7(self.origin, float(self.home_ned_m[0]),
                                          float(self.home_ned_m[1]))
        ch.send(ch.packer.pack(M.MAVLink_mission_item_int_message(
            msg.get_srcSystem(), msg.get_srcComponent(), 0, M.MAV_FRAME_GLOBAL, 16, 0, 1,
            0, 0, 0, 0, lat, lon, float(self.home_alt_amsl_m), 0)))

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
        if not is_known_message(mid):
            self.text(Severity.INFO, f"No ap_message for mavlink id ({mid})")
            return MavResult.DENIED

        def send_once() -> None:
            data = self.build(mid, ch.packer) if mid in STREAMABLE else None
            if data is not None:
                ch.send(data)
        post.append(send_once)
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

    @COMMANDS(M.MAV_CMD_SET_MESSAGE_INTERVAL)
    def _cmd_set_interval(self, p, ch, post) -> MavResult:
        return self.set_message_interval(ch, p[0], p[1])

    @COMMANDS(M.MAV_CMD_GET_MESSAGE_INTERVAL)
    def _cmd_get_interval(self, p, ch, post) -> MavResult:
        return self.get_message_interval(ch, p[0])


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]
