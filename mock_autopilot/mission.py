"""The mission: AP_Mission's storage and GCS_MAVLink's MissionItemProtocol, for mission type 0.

Mixed into :class:`mock_autopilot.vehicle.Vehicle`. What ArduCopter 4.7 SITL does, measured side by
side (2026-12-22) and read in ``libraries/GCS_MAVLink/MissionItemProtocol*.cpp`` and
``libraries/AP_Mission/AP_Mission.cpp``:

* the mission is empty at boot (MISSION_COUNT 0); once anything is stored, item 0 is home and
  counts (a 6-waypoint upload gives MISSION_COUNT 7, MISSION_CURRENT total 6); item 0 is always read
  back as home (all zeros before home is set), whatever was uploaded as item 0;
* an upload: MISSION_COUNT truncates the stored mission to that length at once, then the vehicle asks
  for each item with MISSION_REQUEST (not _INT), re-asks every 1 s and gives up 8 s after the last
  item received (MISSION_ACK OPERATION_CANCELLED, "Mission upload timeout"); the last item is
  answered MISSION_ACK ACCEPTED and "Flight plan received"; an item out of sequence is
  INVALID_SEQUENCE (the upload goes on), a refused one (unknown command: UNSUPPORTED, latitude or
  longitude out of range: INVALID_PARAM5_X/6_Y) ends the upload with what was stored so far;
* items are stored as AP_Mission packs them, so a download returns that: location frames become
  GLOBAL / GLOBAL_RELATIVE_ALT / GLOBAL_TERRAIN_ALT, the altitude goes through int32 centimetres,
  commands without a location read back in frame 0 with x = y = z = 0, and only the parameters a
  command stores survive (a waypoint keeps its hold time, whole seconds, not its radius);
* during an upload a download (MISSION_REQUEST_LIST / MISSION_REQUEST_INT) is DENIED;
  MISSION_REQUEST (deprecated) is still answered, with MISSION_ITEM and, once per upload, "got
  MISSION_REQUEST; use MISSION_REQUEST_INT!";
* MISSION_CLEAR_ALL empties it (ERROR while AUTO runs it); MISSION_SET_CURRENT answers a valid index
  with MISSION_CURRENT carrying the index asked for, and an invalid one with nothing.

Fence and rally lists stay empty (their downloads answer MISSION_COUNT 0; uploads are UNSUPPORTED
here, a deviation: ArduCopter stores them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot import codec
from mock_autopilot.channel import Channel
from mock_autopilot.dispatch import INCOMING
from mock_autopilot.modes import Severity

M = mavlink2

#: AP_Mission::num_commands_max() on SITL (measured: "Only 650 items are supported").
MAX_ITEMS = 650
#: MissionItemProtocol: upload_timeout_ms, and the re-request period (1000 ms + stream slowdown).
UPLOAD_TIMEOUT_US = 8_000_000
REQUEST_RESEND_US = 1_000_000
#: Commands AP_Mission::mavlink_int_to_mission_cmd accepts in ArduCopter (others: UNSUPPORTED).
ACCEPTED_COMMANDS = frozenset(getattr(M, f"MAV_CMD_{n}") for n in (
    "NAV_WAYPOINT", "NAV_LOITER_UNLIM", "NAV_LOITER_TURNS", "NAV_LOITER_TIME", "NAV_RETURN_TO_LAUNCH",
    "NAV_LAND", "NAV_TAKEOFF", "NAV_CONTINUE_AND_CHANGE_ALT", "NAV_LOITER_TO_ALT", "NAV_SPLINE_WAYPOINT",
    "NAV_GUIDED_ENABLE", "NAV_DELAY", "CONDITION_DELAY", "CONDITION_DISTANCE", "CONDITION_YAW",
    "DO_JUMP", "DO_JUMP_TAG", "JUMP_TAG", "DO_CHANGE_SPEED", "DO_SET_HOME", "DO_SET_RELAY",
    "DO_REPEAT_RELAY", "DO_SET_SERVO", "DO_REPEAT_SERVO", "DO_RETURN_PATH_START", "DO_LAND_START",
    "DO_GO_AROUND", "DO_SET_ROI_LOCATION", "DO_SET_ROI_NONE", "DO_SET_ROI", "DO_DIGICAM_CONFIGURE",
    "DO_DIGICAM_CONTROL", "DO_MOUNT_CONTROL", "DO_SET_CAM_TRIGG_DIST", "DO_FENCE_ENABLE", "DO_AUX_FUNCTION",
    "DO_PARACHUTE", "DO_INVERTED_FLIGHT", "DO_GRIPPER", "DO_GUIDED_LIMITS", "DO_AUTOTUNE_ENABLE",
    "NAV_ALTITUDE_WAIT", "NAV_VTOL_TAKEOFF", "NAV_VTOL_LAND", "DO_VTOL_TRANSITION", "DO_SET_REVERSE",
    "DO_ENGINE_CONTROL", "NAV_PAYLOAD_PLACE", "NAV_SET_YAW_SPEED", "DO_WINCH", "DO_SET_RESUME_REPEAT_DIST",
    "DO_SPRAYER", "DO_SEND_SCRIPT_MESSAGE", "NAV_SCRIPT_TIME", "NAV_ATTITUDE_TIME", "DO_PAUSE_CONTINUE",
    "DO_GIMBAL_MANAGER_PITCHYAW", "IMAGE_START_CAPTURE", "IMAGE_STOP_CAPTURE", "SET_CAMERA_ZOOM",
    "SET_CAMERA_FOCUS", "SET_CAMERA_SOURCE", "VIDEO_START_CAPTURE", "VIDEO_STOP_CAPTURE"))
#: AP_Mission::stored_in_location: these keep x, y, z (and their frame).
LOCATION_COMMANDS = frozenset(getattr(M, f"MAV_CMD_{n}") for n in (
    "NAV_WAYPOINT", "NAV_LOITER_UNLIM", "NAV_LOITER_TURNS", "NAV_LOITER_TIME", "NAV_LAND", "NAV_TAKEOFF",
    "NAV_CONTINUE_AND_CHANGE_ALT", "NAV_LOITER_TO_ALT", "NAV_SPLINE_WAYPOINT", "NAV_GUIDED_ENABLE",
    "DO_SET_HOME", "DO_RETURN_PATH_START", "DO_LAND_START", "DO_GO_AROUND", "DO_SET_ROI_LOCATION",
    "DO_SET_ROI", "NAV_VTOL_TAKEOFF", "NAV_VTOL_LAND", "NAV_PAYLOAD_PLACE"))
#: Per command, which of param1..4 AP_Mission stores, and how (mission_cmd_to_mavlink_int).
#: "u16": a uint16 (truncated), "f": a float; missing commands keep all four as float32 (a
#: simplification: the mock does not repeat every command's packing).
_STORED_PARAMS = {
    M.MAV_CMD_NAV_WAYPOINT: ("u16", None, None, None),
    M.MAV_CMD_NAV_TAKEOFF: ("u16", None, None, None),
    M.MAV_CMD_NAV_LAND: ("u16", None, None, "sign"),
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: (None, None, None, None),
    M.MAV_CMD_NAV_LOITER_UNLIM: (None, None, "radius", None),
    M.MAV_CMD_NAV_LOITER_TIME: ("u16", None, "ccw", "xtrack"),
    M.MAV_CMD_DO_CHANGE_SPEED: ("u8", "f", "f", None),
    M.MAV_CMD_DO_JUMP: ("u16", "i16", None, None),
    M.MAV_CMD_CONDITION_DELAY: ("f", None, None, None),
    M.MAV_CMD_CONDITION_YAW: ("f", "f", "i8", "u8"),
    M.MAV_CMD_DO_SET_SERVO: ("u8", "u16", None, None),
    M.MAV_CMD_DO_SET_ROI_LOCATION: ("u16", None, None, None),
    M.MAV_CMD_DO_SET_ROI_NONE: ("u16", None, None, None),
    M.MAV_CMD_DO_SET_ROI: ("u16", None, None, None),
    M.MAV_CMD_DO_SET_HOME: ("u16", None, None, None),
}
#: AP_Mission::Mission_Command::type(), for "Mission: N <type>" (others: "?", as ArduPilot).
COMMAND_NAMES = {
    M.MAV_CMD_NAV_WAYPOINT: "WP", M.MAV_CMD_NAV_SPLINE_WAYPOINT: "SplineWP",
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: "RTL", M.MAV_CMD_NAV_LOITER_UNLIM: "LoitUnlim",
    M.MAV_CMD_NAV_LOITER_TIME: "LoitTime", M.MAV_CMD_NAV_GUIDED_ENABLE: "GuidedEnable",
    M.MAV_CMD_NAV_LOITER_TURNS: "LoitTurns", M.MAV_CMD_NAV_LOITER_TO_ALT: "LoitAltitude",
    M.MAV_CMD_NAV_SET_YAW_SPEED: "SetYawSpd", M.MAV_CMD_CONDITION_DELAY: "CondDelay",
    M.MAV_CMD_CONDITION_DISTANCE: "CondDist", M.MAV_CMD_DO_CHANGE_SPEED: "ChangeSpeed",
    M.MAV_CMD_DO_SET_HOME: "SetHome", M.MAV_CMD_DO_SET_SERVO: "SetServo", M.MAV_CMD_DO_SET_RELAY: "SetRelay",
    M.MAV_CMD_DO_REPEAT_SERVO: "RepeatServo", M.MAV_CMD_DO_REPEAT_RELAY: "RepeatRelay",
    M.MAV_CMD_DO_SET_ROI_LOCATION: "SetROILocation", M.MAV_CMD_DO_SET_ROI_NONE: "SetROINone",
    M.MAV_CMD_DO_SET_ROI: "SetROI", M.MAV_CMD_NAV_TAKEOFF: "Takeoff", M.MAV_CMD_NAV_LAND: "Land",
    M.MAV_CMD_CONDITION_YAW: "CondYaw", M.MAV_CMD_DO_JUMP: "Jump", M.MAV_CMD_DO_FENCE_ENABLE: "FenceEnable",
    M.MAV_CMD_DO_LAND_START: "LandStart", M.MAV_CMD_NAV_DELAY: "Delay", M.MAV_CMD_DO_GRIPPER: "Gripper",
    M.MAV_CMD_NAV_PAYLOAD_PLACE: "PayloadPlace", M.MAV_CMD_DO_PARACHUTE: "Parachute",
}
_STORED_FRAME = {M.MAV_FRAME_MISSION: M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL: M.MAV_FRAME_GLOBAL,
                 M.MAV_FRAME_GLOBAL_INT: M.MAV_FRAME_GLOBAL,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                 M.MAV_FRAME_GLOBAL_TERRAIN_ALT: M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                 M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: M.MAV_FRAME_GLOBAL_TERRAIN_ALT}
_LOCATION_ALT_MAX_M = 83000.0


@dataclass(frozen=True)
class StoredCommand:
    """One mission command as AP_Mission holds it, in MISSION_ITEM_INT's terms (what a download gives).

    ``z`` is metres (from int32 centimetres); ``frame`` one of GLOBAL, GLOBAL_RELATIVE_ALT,
    GLOBAL_TERRAIN_ALT (0 for commands without a location)."""

    command: int
    frame: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float

    @property
    def name(self) -> str:
        return COMMAND_NAMES.get(self.command, "?")

    @property
    def is_nav(self) -> bool:
        """AP_Mission::is_nav_cmd: ids below MAV_CMD_NAV_LAST (95), and the VTOL/payload ones."""
        return self.command < M.MAV_CMD_NAV_LAST or self.command in (
            M.MAV_CMD_NAV_VTOL_TAKEOFF, M.MAV_CMD_NAV_VTOL_LAND, M.MAV_CMD_NAV_PAYLOAD_PLACE)


def _param(kind: str | None, value: float) -> float:
    v = float(np.float32(value)) if math.isfinite(value) else 0.0
    if kind is None:
        return 0.0
    if kind in ("u16", "u8", "i16", "i8"):
        bits = {"u16": (0, 65535), "u8": (0, 255), "i16": (-32768, 32767), "i8": (-128, 127)}[kind]
        return float(min(max(int(v), bits[0]), bits[1]))  # C's float -> integer: toward zero
    if kind == "radius":
        return float(min(int(abs(v)), 65535)) * (-1.0 if v < 0 else 1.0)
    if kind == "ccw":
        return -1.0 if v < 0 else 1.0
    if kind == "xtrack":
        return 1.0 if v > 0 else 0.0
    if kind == "sign":
        return -1.0 if v < 0 else 1.0
    return v


def store_item(command: int, frame: int, params, x: int, y: int, z: float) -> tuple[int, StoredCommand | None]:
    """AP_Mission::mavlink_int_to_mission_cmd, then the readback: ``(MAV_MISSION_RESULT, stored)``."""
    if command not in ACCEPTED_COMMANDS:
        return M.MAV_MISSION_UNSUPPORTED, None
    kinds = _STORED_PARAMS.get(command, ("f", "f", "f", "f"))
    stored_params = tuple(_param(k, float(p)) for k, p in zip(kinds, params))
    if command not in LOCATION_COMMANDS:
        return M.MAV_MISSION_ACCEPTED, StoredCommand(command, M.MAV_FRAME_GLOBAL, stored_params, 0, 0, 0.0)
    if not abs(x) <= 90 * 10**7:
        return M.MAV_MISSION_INVALID_PARAM5_X, None
    if not abs(y) <= 180 * 10**7:
        return M.MAV_MISSION_INVALID_PARAM6_Y, None
    if math.isnan(z) or abs(z) >= _LOCATION_ALT_MAX_M:
        return M.MAV_MISSION_INVALID_PARAM7, None
    if frame not in _STORED_FRAME:
        return M.MAV_MISSION_UNSUPPORTED_FRAME, None
    alt_cm = int(np.float32(z) * np.float32(100.0))  # Location::alt, int32 cm (toward zero)
    return M.MAV_MISSION_ACCEPTED, StoredCommand(command, _STORED_FRAME[frame], stored_params, int(x), int(y),
                                                 float(np.float32(alt_cm / 100.0)))


@dataclass
class _Upload:
    """MissionItemProtocol's receiving state."""

    channel: Channel
    sysid: int
    compid: int
    next_seq: int
    last_seq: int
    last_rx_us: int
    last_request_us: int


class MissionProtocol:
    """The mission store and its MISSION_* messages (module doc)."""

    def _mission_init(self) -> None:
        self.mission: list[StoredCommand | None] = []  # index 0: home (None: read from home)
        self.mission_upload: _Upload | None = None
        self._mission_request_warned = False
        self._mission_item_warned = False

    @property
    def mission_count(self) -> int:
        """AP_Mission::num_commands(): 0 when empty, else home + the commands."""
        return len(self.mission)

    def mission_command(self, seq: int) -> StoredCommand | None:
        """Stored command ``seq`` (1..count-1), None for home or out of range."""
        return self.mission[seq] if 0 < seq < len(self.mission) else None

    def mission_home_item(self) -> tuple[int, int, float]:
        """Item 0 as read back: home's lat, lon (degE7) and AMSL altitude (m), zeros before home."""
        if not self.home_set:
            return 0, 0, 0.0
        lat, lon = codec.ned_to_latlon_e7(self.origin, float(self.home_ned_m[0]), float(self.home_ned_m[1]))
        return int(lat), int(lon), float(self.home_alt_amsl_m)

    def _mission_ack(self, ch: Channel, msg, result: int, mtype: int = 0) -> None:
        ch.send(ch.packer.pack(M.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                             result, mtype)))

    def _mission_count_to(self, ch: Channel, sysid: int, compid: int, mtype: int) -> None:
        count = self.mission_count if mtype == M.MAV_MISSION_TYPE_MISSION else 0
        ch.send(ch.packer.pack(M.MAVLink_mission_count_message(sysid, compid, count, mtype)))

    def _request_next(self) -> None:
        up = self.mission_upload
        up.last_request_us = self.now_us
        up.channel.send(up.channel.packer.pack(M.MAVLink_mission_request_message(
            up.sysid, up.compid, up.next_seq, M.MAV_MISSION_TYPE_MISSION)))

    def _cancel_upload(self, ch: Channel, msg) -> bool:
        """MissionItemProtocol::cancel_upload: the uploader may restart; anyone else is DENIED."""
        up = self.mission_upload
        if up is None:
            return True
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (up.sysid, up.compid):
            self._mission_ack(ch, msg, M.MAV_MISSION_DENIED)
            return False
        self.mission_upload = None
        return True

    def _mission_store(self, seq: int, cmd: StoredCommand) -> int:
        """replace_item / append_item: ``seq`` within the list or one past its end."""
        if seq < len(self.mission):
            self.mission[seq] = None if seq == 0 else cmd
        elif seq == len(self.mission):
            self.mission.append(None if seq == 0 else cmd)
        else:
            return M.MAV_MISSION_ERROR
        return M.MAV_MISSION_ACCEPTED

    def mission_upload_item(self, msg, ch: Channel, seq: int, command: int, frame: int, params,
                            x: int, y: int, z: float, is_float: bool) -> None:
        """An item of an upload (MissionItemProtocol::handle_mission_item); no upload open: ERROR."""
        up = self.mission_upload
        if up is None:
            self._mission_ack(ch, msg, M.MAV_MISSION_ERROR)
            return
        if is_float and not self._mission_item_warned:
            self._mission_item_warned = True
            self.text(Severity.WARNING, "got MISSION_ITEM; GCS should send MISSION_ITEM_INT")
        if seq != up.next_seq:
            self._mission_ack(up.channel, msg, M.MAV_MISSION_INVALID_SEQUENCE)
            return
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (up.sysid, up.compid):
            self._mission_ack(up.channel, msg, M.MAV_MISSION_DENIED)
            return
        result, cmd = store_item(command, frame, params, x, y, z)
        if result == M.MAV_MISSION_ACCEPTED:
            result = self._mission_store(seq, cmd)
        if result != M.MAV_MISSION_ACCEPTED:
            self._mission_ack(up.channel, msg, result)
            self.mission_upload = None
            return
        up.last_rx_us = self.now_us
        up.next_seq += 1
        if up.next_seq > up.last_seq:
            self._upload_complete(up.channel, msg)
        else:
            self._request_next()

    def _upload_complete(self, ch: Channel, msg) -> None:
        self.mission_upload = None
        self._mission_ack(ch, msg, M.MAV_MISSION_ACCEPTED)  # (the text is queued: it comes after the ACK)
        self.text(Severity.INFO, "Flight plan received")
        self.mission_changed()

    def _mission_tick(self) -> None:
        """MissionItemProtocol::update: re-ask every second, give up 8 s after the last item."""
        up = self.mission_upload
        if up is None:
            return
        if self.now_us - up.last_rx_us > UPLOAD_TIMEOUT_US:
            self.mission_upload = None
            up.channel.send(up.channel.packer.pack(M.MAVLink_mission_ack_message(
                up.sysid, up.compid, M.MAV_MISSION_OPERATION_CANCELLED, M.MAV_MISSION_TYPE_MISSION)))
            self.text(Severity.WARNING, "Mission upload timeout")
        elif self.now_us - up.last_request_us > REQUEST_RESEND_US:
            self._request_next()

    # ---- handlers ----

    @INCOMING(M.MAVLINK_MSG_ID_MISSION_COUNT)
    def _on_mission_count(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        mtype = int(getattr(msg, "mission_type", 0))
        if mtype != M.MAV_MISSION_TYPE_MISSION:
            self._mission_ack(ch, msg, M.MAV_MISSION_UNSUPPORTED, mtype)  # (deviation: module doc)
            return
        if not self._cancel_upload(ch, msg):
            return
        count = int(msg.count)
        if count > MAX_ITEMS:
            self._mission_ack(ch, msg, M.MAV_MISSION_NO_SPACE)
            self.text(Severity.WARNING, f"Only {MAX_ITEMS} items are supported")
            return
        del self.mission[count:]  # AP_Mission::truncate, at once
        if count == 0:
            self._upload_complete(ch, msg)
            return
        self.mission_upload = _Upload(ch, msg.get_srcSystem(), msg.get_srcComponent(), 0, count - 1,
                                      self.now_us, self.now_us)
        self._mission_request_warned = self._mission_item_warned = False
        self._request_next()

    @INCOMING(M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST)
    def _on_mission_request_list(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        mtype = int(getattr(msg, "mission_type", 0))
        if self.mission_upload is not None and mtype == M.MAV_MISSION_TYPE_MISSION:
            self._mission_ack(ch, msg, M.MAV_MISSION_DENIED)
            return
        self._mission_count_to(ch, msg.get_srcSystem(), msg.get_srcComponent(), mtype)

    @INCOMING(M.MAVLINK_MSG_ID_MISSION_REQUEST_INT, M.MAVLINK_MSG_ID_MISSION_REQUEST)
    def _on_mission_request(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        mtype = int(getattr(msg, "mission_type", 0))
        as_int = msg.get_msgId() == M.MAVLINK_MSG_ID_MISSION_REQUEST_INT
        if mtype != M.MAV_MISSION_TYPE_MISSION:
            self._mission_ack(ch, msg, M.MAV_MISSION_INVALID_SEQUENCE, mtype)  # (empty lists)
            return
        if as_int and self.mission_upload is not None:
            self._mission_ack(ch, msg, M.MAV_MISSION_DENIED)
            return
        seq = int(msg.seq)
        if seq != 0 and seq >= self.mission_count:
            if as_int:  # "educate the GCS on the actual size of the mission"
                self._mission_count_to(ch, msg.get_srcSystem(), msg.get_srcComponent(), mtype)
            self._mission_ack(ch, msg, M.MAV_MISSION_INVALID_SEQUENCE)
            return
        cmd = self.mission_command(seq)
        if cmd is None:
            lat, lon, alt = self.mission_home_item()
            cmd = StoredCommand(M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, (0.0, 0.0, 0.0, 0.0), lat, lon, alt)
        current = 1 if seq and seq == self.mission_current_seq and self.mission_nav_active() else 0
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        p = cmd.params
        if as_int:
            out = M.MAVLink_mission_item_int_message(src, comp, seq, cmd.frame, cmd.command, current, 1,
                                                     p[0], p[1], p[2], p[3], cmd.x, cmd.y, cmd.z, mtype)
        else:
            x = float(np.float32(cmd.x) * np.float32(1e-7)) if cmd.command in LOCATION_COMMANDS or seq == 0 else 0.0
            y = float(np.float32(cmd.y) * np.float32(1e-7)) if cmd.command in LOCATION_COMMANDS or seq == 0 else 0.0
            out = M.MAVLink_mission_item_message(src, comp, seq, cmd.frame, cmd.command, current, 1,
                                                 p[0], p[1], p[2], p[3], x, y, cmd.z, mtype)
        ch.send(ch.packer.pack(out))
        if not as_int and not self._mission_request_warned:
            self._mission_request_warned = True
            self.text(Severity.WARNING, "got MISSION_REQUEST; use MISSION_REQUEST_INT!")

    @INCOMING(M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL)
    def _on_mission_clear_all(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        mtype = int(getattr(msg, "mission_type", 0))
        if mtype not in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_ALL):
            self._mission_ack(ch, msg, M.MAV_MISSION_ACCEPTED, mtype)  # (the empty fence/rally lists)
            return
        if not self._cancel_upload(ch, msg):
            return
        ok = not self.mission_running()  # AP_Mission::clear refuses while the mission runs
        if ok:
            self.mission.clear()
            self.mission_changed()
        self._mission_ack(ch, msg, M.MAV_MISSION_ACCEPTED if ok else M.MAV_MISSION_ERROR, mtype)

    @INCOMING(M.MAVLINK_MSG_ID_MISSION_SET_CURRENT)
    def _on_mission_set_current(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        seq = int(msg.seq)
        if self.mission_set_current(seq):
            ch.send(self.build_mission_current(ch.packer, seq))
