"""The mock's only MAVLink codec: every wire unit (degE7, mm, cm/s, cdeg) is converted here.

Callers pass SI values (metres, m/s, radians, seconds, NED) and get packed bytes back, or
hand in a decoded message and get SI values out. Transport-free: a ``Packer`` wraps one
pymavlink ``MAVLink`` object (one per channel, for its sequence numbers) whose ``file`` is
never written; ``parse`` works on any bytes.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from operator import attrgetter

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

try:  # CRC-16/MCRF4XX (MAVLink's X.25 checksum): fastcrc's C function, as pymavlink uses it
    from fastcrc.crc16 import mcrf4xx
except ImportError:  # pragma: no cover - fastcrc is a pymavlink dependency here
    def mcrf4xx(data: bytes, initial: int = 0xFFFF) -> int:
        """CRC-16/MCRF4XX of ``data``, continuing from ``initial``."""
        c = mavlink2.x25crc()
        c.crc = initial
        c.accumulate(data)
        return c.crc

# ArduPilot's Location maths live in geodesy.py, shared with the bridge (imported from there, not from here).
from mock_autopilot.geodesy import GeoOrigin, distance_ne_m, offset_e7

UINT16_MAX = 0xFFFF
INT16_MAX = 0x7FFF
GRAVITY = 9.80665   # m/s^2 per g (GRAVITY_MSS), for the IMU's mG

#: AUTOPILOT_VERSION as measured on ArduCopter 4.7 SITL.
CAPABILITIES = 64495
FLIGHT_SW_VERSION = 0x04070000

# MAVLINK_SET_POS_TYPE_MASK bits (common.xml POSITION_TARGET_TYPEMASK).
POS_IGNORE = 0b111
VEL_IGNORE = 0b111 << 3
ACC_IGNORE = 0b111 << 6
FORCE_SET = 1 << 9
YAW_IGNORE = 1 << 10
YAW_RATE_IGNORE = 1 << 11

# FILE_TRANSFER_PROTOCOL opcodes and errors (mavlink.io/en/services/ftp.html).
FTP_OP_TERMINATE = 1
FTP_OP_RESET = 2
FTP_OP_ACK = 128
FTP_OP_NAK = 129
FTP_ERR_FAIL_ERRNO = 2
FTP_ERR_UNKNOWN_COMMAND = 7
ENOENT = 2


def ned_to_latlon_e7(origin: GeoOrigin, north_m: float, east_m: float) -> tuple[int, int]:
    """Local north/east (m) to latitude/longitude in degE7 (ArduPilot's Location::offset, geodesy.py)."""
    lat, lon = offset_e7(origin, north_m, east_m)
    return int(lat), int(lon)


def latlon_e7_to_ned(origin: GeoOrigin, lat_e7: float, lon_e7: float) -> tuple[float, float]:
    """Latitude/longitude in degE7 to local north/east (m) (Location::get_distance_NE, geodesy.py)."""
    north, east = distance_ne_m(origin, lat_e7, lon_e7)
    return float(north), float(east)


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def _i(x: float, lo: int, hi: int) -> int:
    """Round to an int inside [lo, hi]; non-finite becomes 0 so packing never raises."""
    if not math.isfinite(x):
        return 0
    return int(_clamp(round(x), lo, hi))


def _f(x: float) -> float:
    """A finite float32-representable value (non-finite passes as 0)."""
    x = float(x)
    if not math.isfinite(x):
        return 0.0
    return _clamp(x, -3.4e38, 3.4e38)


def heading_cdeg(yaw_rad: float) -> int:
    """Heading 0..35999 cdeg from yaw (rad, 0 north, clockwise)."""
    if not math.isfinite(yaw_rad):
        return 0
    return int(round(math.degrees(yaw_rad) * 100.0)) % 36000


def fast_pack_spec(cls) -> tuple:
    """(payload packer, field getter in wire order, crc_extra byte, 3-byte msgid, wire order as positions
    of the constructor's arguments) of ``cls``, for :func:`frame_unsigned` (the bridge's framing too)."""
    wire = cls.ordered_fieldnames
    types = dict(zip(cls.fieldnames, cls.fieldtypes))
    # scalars and char strings only: pymavlink's pack passes exactly these attributes in this order
    # (a char field as the bytes it was given, ``_<name>_raw``)
    assert len(wire) > 1 and all(n == 0 or types[k] == "char" for k, n in zip(wire, cls.array_lengths)), cls.msgname
    attrs = [f"_{k}_raw" if types[k] == "char" else k for k in wire]
    return (cls.unpacker.pack, attrgetter(*attrs), bytes([cls.crc_extra]),
            bytes((cls.id & 0xFF, (cls.id >> 8) & 0xFF, cls.id >> 16)),
            tuple(cls.fieldnames.index(k) for k in wire))


#: Stream and reply messages framed here without pymavlink's per-frame objects, byte for byte as
#: pymavlink's MAVLink 2 ``_pack`` (tests/sitl/mavlink/test_fast_codec.py); others (arrays) and every
#: signed frame go through pymavlink.
_FAST_PACK = {c: fast_pack_spec(c) for c in (
    mavlink2.MAVLink_heartbeat_message, mavlink2.MAVLink_sys_status_message,
    mavlink2.MAVLink_system_time_message, mavlink2.MAVLink_local_position_ned_message,
    mavlink2.MAVLink_global_position_int_message, mavlink2.MAVLink_command_ack_message,
    mavlink2.MAVLink_statustext_message, mavlink2.MAVLink_attitude_message,
    mavlink2.MAVLink_vfr_hud_message, mavlink2.MAVLink_gps_raw_int_message,
    mavlink2.MAVLink_extended_sys_state_message, mavlink2.MAVLink_position_target_local_ned_message,
    mavlink2.MAVLink_raw_imu_message, mavlink2.MAVLink_scaled_imu2_message,
    mavlink2.MAVLink_scaled_pressure_message, mavlink2.MAVLink_nav_controller_output_message,
    mavlink2.MAVLink_rc_channels_message, mavlink2.MAVLink_servo_output_raw_message,
    mavlink2.MAVLink_ahrs_message, mavlink2.MAVLink_ahrs2_message, mavlink2.MAVLink_simstate_message,
    mavlink2.MAVLink_wind_message, mavlink2.MAVLink_vibration_message,
    mavlink2.MAVLink_power_status_message, mavlink2.MAVLink_meminfo_message,
    mavlink2.MAVLink_mission_current_message, mavlink2.MAVLink_gps_global_origin_message,
    mavlink2.MAVLink_ekf_status_report_message, mavlink2.MAVLink_terrain_report_message,
    mavlink2.MAVLink_param_value_message, mavlink2.MAVLink_timesync_message,
    mavlink2.MAVLink_message_interval_message, mavlink2.MAVLink_hwstatus_message,
    mavlink2.MAVLink_estimator_status_message, mavlink2.MAVLink_altitude_message, mavlink2.MAVLink_highres_imu_message)}


def frame_unsigned(spec: tuple, wire_values, seq: int, sysid: int, compid: int) -> bytes:
    """pymavlink's unsigned MAVLink 2 frame of a :func:`fast_pack_spec` message (trailing zeros cut to one byte)."""
    payload = spec[0](*wire_values)
    body = payload.rstrip(b"\x00") or payload[:1]
    head = bytes((len(body), 0, 0, seq, sysid, compid)) + spec[3]
    c = mcrf4xx(spec[2], mcrf4xx(head + body))
    return b"\xfd" + head + body + bytes((c & 0xFF, c >> 8))


class Packer:
    """Packs outgoing messages for one channel (own sequence numbers), MAVLink 2 framing."""

    def __init__(self, sysid: int, compid: int = 1) -> None:
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._text_id = 0

    def set_sysid(self, sysid: int) -> None:
        """Change the source system id (SYSID_THISMAV)."""
        self.mav.srcSystem = int(sysid)

    def pack(self, msg: mavlink2.MAVLink_message) -> bytes:
        """Frame one message with this channel's next sequence number.

        pymavlink's ``MAVLink.send`` advances ``seq``; ``pack`` alone does not, so it is
        advanced here: one counter per channel, as ArduPilot keeps one per link, so GCS loss
        counters (mav_loss / packet_loss) read 0 on a clean link.
        """
        mav = self.mav
        spec = _FAST_PACK.get(type(msg))
        if spec is None or mav.signing.sign_outgoing:
            data = bytes(msg.pack(mav))
        else:
            data = frame_unsigned(spec, spec[1](msg), mav.seq, mav.srcSystem, mav.srcComponent)
        mav.seq = (mav.seq + 1) % 256
        return data

    def fields(self, cls, *args) -> bytes:
        """``pack(cls(*args))`` without building the message object when ``cls`` can be framed here."""
        spec, mav = _FAST_PACK.get(cls), self.mav
        if spec is None or mav.signing.sign_outgoing:
            return self.pack(cls(*args))
        data = frame_unsigned(spec, [args[k] for k in spec[4]], mav.seq, mav.srcSystem, mav.srcComponent)
        mav.seq = (mav.seq + 1) % 256
        return data

    # ---- identity and status -------------------------------------------------------------

    def heartbeat(self, base_mode: int, custom_mode: int, system_status: int,
                  autopilot: int = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA) -> bytes:
        """HEARTBEAT of a quadrotor; ``autopilot`` MAV_AUTOPILOT (ArduPilot's 3, PX4's 12)."""
        return self.fields(mavlink2.MAVLink_heartbeat_message,
            mavlink2.MAV_TYPE_QUADROTOR, autopilot,
            base_mode, custom_mode, system_status, 3)

    def autopilot_version(self, sysid: int, capabilities: int = CAPABILITIES,
                          flight_sw_version: int = FLIGHT_SW_VERSION) -> bytes:
        """AUTOPILOT_VERSION (defaults: ArduCopter 4.7 SITL's, measured)."""
        return self.fields(mavlink2.MAVLink_autopilot_version_message,
            capabilities, flight_sw_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
            0, 0, sysid, [0] * 18)

    def estimator_status(self, time_us: int, flags: int, pos_horiz_accuracy_m: float,
                         pos_vert_accuracy_m: float) -> bytes:
        """ESTIMATOR_STATUS (PX4): solution flags (ESTIMATOR_STATUS_FLAGS), small test ratios."""
        return self.fields(mavlink2.MAVLink_estimator_status_message,
            int(time_us), flags & 0xFFFF, 0.05, 0.05, 0.05, 0.05, 0.0, 0.0,
            _f(pos_horiz_accuracy_m), _f(pos_vert_accuracy_m))

    def altitude(self, time_us: int, amsl_m: float, local_m: float, relative_m: float) -> bytes:
        """ALTITUDE (PX4): monotonic/AMSL/local/relative altitude (m); no terrain estimate (NaN)."""
        return self.fields(mavlink2.MAVLink_altitude_message,
            int(time_us), _f(amsl_m), _f(amsl_m), _f(local_m), _f(relative_m), math.nan, math.nan)

    def attitude_quaternion(self, time_boot_ms: int, q, yaw_rate_rad_s: float) -> bytes:
        """ATTITUDE_QUATERNION (w, x, y, z), body rates (only yaw here)."""
        return self.fields(mavlink2.MAVLink_attitude_quaternion_message,
            time_boot_ms, *[_f(x) for x in q], 0.0, 0.0, _f(yaw_rate_rad_s), [0.0] * 4)

    def statustext(self, severity: int, text: str, text_id: int | None = None) -> bytes:
        """STATUSTEXT; longer than 50 chars goes in chunks sharing a non-zero id (MAVLink 2), as
        ArduPilot sends them. ``text_id``: the id of every chunk, short texts included (PX4
        numbers each text, 0, 1, 2, ...)."""
        raw = text.encode("ascii", "replace")[:250]
        if len(raw) <= 50 and text_id is None:
            return self.fields(mavlink2.MAVLink_statustext_message, severity, raw, 0, 0)
        if text_id is None:
            self._text_id = self._text_id % 0xFFFF + 1
            text_id = self._text_id
        chunks = [raw[k:k + 50] for k in range(0, len(raw), 50)] or [raw]
        return b"".join(self.fields(mavlink2.MAVLink_statustext_message, severity, c, int(text_id) & 0xFFFF, n)
                        for n, c in enumerate(chunks))

    def sys_status(self, present: int, enabled: int, health: int, load_permille: int,
                   voltage_v: float, current_a: float, remaining_pct: int) -> bytes:
        return self.fields(mavlink2.MAVLink_sys_status_message,
            present, enabled, health, load_permille, _i(voltage_v * 1000.0, 0, UINT16_MAX - 1),
            _i(current_a * 100.0, -1, INT16_MAX), _i(remaining_pct, -1, 100), 0, 0, 0, 0, 0, 0,
            0, 0, 0)

    def battery_status(self, voltage_v: float, current_a: float, consumed_mah: float,
                       energy_hj: float, remaining_pct: int) -> bytes:
        volts = [_i(voltage_v * 1000.0, 0, UINT16_MAX - 1)] + [UINT16_MAX] * 9
        return self.fields(mavlink2.MAVLink_battery_status_message,
            0, mavlink2.MAV_BATTERY_FUNCTION_UNKNOWN, mavlink2.MAV_BATTERY_TYPE_UNKNOWN,
            INT16_MAX, volts, _i(current_a * 100.0, -1, INT16_MAX),
            _i(consumed_mah, -1, 2**31 - 1), _i(energy_hj, -1, 2**31 - 1),
            _i(remaining_pct, -1, 100), 0, 0, [0] * 4, 0, 0)

    def gps_raw_int(self, time_us: int, fix_type: int, origin: GeoOrigin, north_m: float,
                    east_m: float, alt_amsl_m: float, ground_speed_m_s: float,
                    course_rad: float, satellites: int) -> bytes:
        lat, lon = ned_to_latlon_e7(origin, north_m, east_m)
        cog = heading_cdeg(course_rad) if ground_speed_m_s > 0.2 else 0
        return self.fields(mavlink2.MAVLink_gps_raw_int_message,
            time_us, fix_type, lat, lon, _i(alt_amsl_m * 1000.0, -2**31, 2**31 - 1), 121, 200,
            _i(ground_speed_m_s * 100.0, 0, UINT16_MAX - 1), cog, satellites,
            _i(alt_amsl_m * 1000.0, -2**31, 2**31 - 1), 300, 400, 150, 0, 0)

    def command_ack(self, command: int, result: int, target_system: int,
                    target_component: int) -> bytes:
        return self.fields(mavlink2.MAVLink_command_ack_message,
            command & 0xFFFF, result, 0, 0, target_system & 0xFF, target_component & 0xFF)

    def param_value(self, name: str, value: float, ptype: int, count: int, index: int) -> bytes:
        return self.fields(mavlink2.MAVLink_param_value_message,
            name.encode("ascii"), _f(value), ptype, count, index & 0xFFFF)

    def message_interval(self, msg_id: int, interval_us: int) -> bytes:
        return self.fields(mavlink2.MAVLink_message_interval_message,
            msg_id & 0xFFFF, _i(interval_us, -2**31, 2**31 - 1))

    def timesync(self, tc1_ns: int, ts1_ns: int) -> bytes:
        return self.fields(mavlink2.MAVLink_timesync_message, int(tc1_ns), int(ts1_ns))

    def ftp_nak(self, request_payload: bytes, error: int, errno: int | None,
                target_system: int, target_component: int) -> bytes:
        """A FILE_TRANSFER_PROTOCOL NAK answering ``request_payload`` (seq + 1)."""
        return self._ftp_reply(request_payload, FTP_OP_NAK,
                               bytes([error]) if errno is None else bytes([error, errno]),
                               target_system, target_component)

    def ftp_ack(self, request_payload: bytes, target_system: int, target_component: int) -> bytes:
        return self._ftp_reply(request_payload, FTP_OP_ACK, b"", target_system, target_component)

    def _ftp_reply(self, req: bytes, opcode: int, data: bytes, ts: int, tc: int) -> bytes:
        req = bytes(req[:12]).ljust(12, b"\0")
        seq, session, req_opcode = struct.unpack_from("<HBB", req)
        offset = struct.unpack_from("<I", req, 8)[0]
        head = struct.pack("<HBBBBBBI", (seq + 1) & 0xFFFF, session, opcode, len(data),
                           req_opcode, 0, 0, offset)
        payload = list((head + data).ljust(251, b"\0"))
        return self.fields(mavlink2.MAVLink_file_transfer_protocol_message, 0, ts & 0xFF, tc & 0xFF,
                                                                          payload)

    # ---- position and attitude -----------------------------------------------------------

    def local_position_ned(self, time_boot_ms: int, pos_ned_m: np.ndarray,
                           vel_ned_m_s: np.ndarray) -> bytes:
        return self.fields(mavlink2.MAVLink_local_position_ned_message,
            time_boot_ms, _f(pos_ned_m[0]), _f(pos_ned_m[1]), _f(pos_ned_m[2]),
            _f(vel_ned_m_s[0]), _f(vel_ned_m_s[1]), _f(vel_ned_m_s[2]))

    def global_position_int(self, time_boot_ms: int, origin: GeoOrigin, pos_ned_m: np.ndarray,
                            vel_ned_m_s: np.ndarray, home_alt_amsl_m: float,
                            yaw_rad: float) -> bytes:
        lat, lon = ned_to_latlon_e7(origin, float(pos_ned_m[0]), float(pos_ned_m[1]))
        alt_amsl = origin.alt_m - float(pos_ned_m[2])
        return self.fields(mavlink2.MAVLink_global_position_int_message,
            time_boot_ms, lat, lon, _i(alt_amsl * 1000.0, -2**31, 2**31 - 1),
            _i((alt_amsl - home_alt_amsl_m) * 1000.0, -2**31, 2**31 - 1),
            _i(vel_ned_m_s[0] * 100.0, -32768, 32767), _i(vel_ned_m_s[1] * 100.0, -32768, 32767),
            _i(vel_ned_m_s[2] * 100.0, -32768, 32767), heading_cdeg(yaw_rad))

    def attitude(self, time_boot_ms: int, roll_rad: float, pitch_rad: float, yaw_rad: float,
                 yaw_rate_rad_s: float) -> bytes:
        return self.fields(mavlink2.MAVLink_attitude_message,
            time_boot_ms, _f(roll_rad), _f(pitch_rad), _f(yaw_rad), 0.0, 0.0,
            _f(yaw_rate_rad_s))

    def vfr_hud(self, ground_speed_m_s: float, yaw_rad: float, throttle_pct: int,
                alt_amsl_m: float, climb_m_s: float) -> bytes:
        return self.fields(mavlink2.MAVLink_vfr_hud_message,
            _f(ground_speed_m_s), _f(ground_speed_m_s), heading_cdeg(yaw_rad) // 100,
            _i(throttle_pct, 0, 100), _f(alt_amsl_m), _f(climb_m_s))

    def extended_sys_state(self, landed_state: int) -> bytes:
        return self.fields(mavlink2.MAVLink_extended_sys_state_message, 0, landed_state)

    def system_time(self, unix_us: int, time_boot_ms: int) -> bytes:
        return self.fields(mavlink2.MAVLink_system_time_message, unix_us, time_boot_ms)

    def home_position(self, origin: GeoOrigin, home_ned_m: np.ndarray, home_alt_amsl_m: float,
                      time_us: int, local_ned_m: np.ndarray | None = None,
                      yaw_rad: float | None = None) -> bytes:
        """HOME_POSITION at ``home_ned_m`` from ``origin``; x, y, z are ``local_ned_m`` (default
        the same point: ArduPilot reports them from its origin). ``yaw_rad`` None: q is NaN, as
        ArduPilot 4.7 sends no home orientation (measured on SITL); PX4 sends its yaw."""
        lat, lon = ned_to_latlon_e7(origin, float(home_ned_m[0]), float(home_ned_m[1]))
        xyz = home_ned_m if local_ned_m is None else local_ned_m
        q = [math.nan] * 4 if yaw_rad is None else \
            [math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0)]
        return self.fields(mavlink2.MAVLink_home_position_message,
            lat, lon, _i(home_alt_amsl_m * 1000.0, -2**31, 2**31 - 1),
            _f(xyz[0]), _f(xyz[1]), _f(xyz[2]), q, 0.0, 0.0, 0.0, time_us)

    def gps_global_origin(self, origin: GeoOrigin, time_us: int) -> bytes:
        """GPS_GLOBAL_ORIGIN: the EKF origin (degE7, mm AMSL)."""
        return self.fields(mavlink2.MAVLink_gps_global_origin_message,
            origin.lat_e7, origin.lon_e7, _i(origin.alt_m * 1000.0, -2**31, 2**31 - 1),
            int(time_us))

    def global_position_int_unknown(self, time_boot_ms: int) -> bytes:
        """GLOBAL_POSITION_INT before any position: ArduPilot's never-set location, all 0."""
        return self.fields(mavlink2.MAVLink_global_position_int_message,
            time_boot_ms, 0, 0, 0, 0, 0, 0, 0, 0)

    def gps_raw_int_no_fix(self) -> bytes:
        """GPS_RAW_INT with no GPS detected yet (measured: fix 0, zeros, eph/epv 65535)."""
        return self.fields(mavlink2.MAVLink_gps_raw_int_message,
            0, 0, 0, 0, 0, UINT16_MAX, UINT16_MAX, 0, 0, 0, 0, 0, 0, 0, 0, 0)

    def position_target_local_ned(self, time_boot_ms: int, type_mask: int, pos_ned_m: np.ndarray,
                                  vel_ned_m_s: np.ndarray, yaw_rad: float,
                                  yaw_rate_rad_s: float) -> bytes:
        return self.fields(mavlink2.MAVLink_position_target_local_ned_message,
            time_boot_ms, mavlink2.MAV_FRAME_LOCAL_NED, type_mask & 0xFFFF,
            _f(pos_ned_m[0]), _f(pos_ned_m[1]), _f(pos_ned_m[2]),
            _f(vel_ned_m_s[0]), _f(vel_ned_m_s[1]), _f(vel_ned_m_s[2]),
            0.0, 0.0, 0.0, _f(yaw_rad), _f(yaw_rate_rad_s))


    # ---- sensors, outputs and estimator (REQUEST_DATA_STREAM groups) ----------------------

    def raw_imu(self, time_us: int, acc_m_s2, gyro_rad_s, mag_gauss, temp_c: float) -> bytes:
        """RAW_IMU as ArduPilot fills it: mG, mrad/s, mGauss, cdegC."""
        a = [_i(x * 1000.0 / GRAVITY, -32768, 32767) for x in acc_m_s2]
        g = [_i(x * 1000.0, -32768, 32767) for x in gyro_rad_s]
        mg = [_i(x * 1000.0, -32768, 32767) for x in mag_gauss]
        return self.fields(mavlink2.MAVLink_raw_imu_message,
            int(time_us), *a, *g, *mg, 0, _i(temp_c * 100.0, -32767, 32767))

    def scaled_imu2(self, time_boot_ms: int, acc_m_s2, gyro_rad_s, mag_gauss,
                    temp_c: float) -> bytes:
        a = [_i(x * 1000.0 / GRAVITY, -32768, 32767) for x in acc_m_s2]
        g = [_i(x * 1000.0, -32768, 32767) for x in gyro_rad_s]
        mg = [_i(x * 1000.0, -32768, 32767) for x in mag_gauss]
        return self.fields(mavlink2.MAVLink_scaled_imu2_message,
            time_boot_ms, *a, *g, *mg, _i(temp_c * 100.0, -32767, 32767))

    def scaled_pressure(self, time_boot_ms: int, pressure_pa: float, temp_c: float) -> bytes:
        return self.fields(mavlink2.MAVLink_scaled_pressure_message,
            time_boot_ms, _f(pressure_pa / 100.0), 0.0, _i(temp_c * 100.0, -32768, 32767), 0)

    def power_status(self, vcc_v: float, vservo_v: float, flags: int) -> bytes:
        return self.fields(mavlink2.MAVLink_power_status_message,
            _i(vcc_v * 1000.0, 0, UINT16_MAX), _i(vservo_v * 1000.0, 0, UINT16_MAX), flags)

    def meminfo(self, free_bytes: int) -> bytes:
        return self.fields(mavlink2.MAVLink_meminfo_message,
            0, min(int(free_bytes), UINT16_MAX), int(free_bytes) & 0xFFFFFFFF)

    def hwstatus(self, vcc_v: float) -> bytes:
        return self.fields(mavlink2.MAVLink_hwstatus_message, _i(vcc_v * 1000.0, 0, UINT16_MAX), 0)

    def mission_current(self, seq: int, total: int, state: int, in_mission_mode: bool) -> bytes:
        return self.fields(mavlink2.MAVLink_mission_current_message,
            seq & 0xFFFF, total & 0xFFFF, state, 1 if in_mission_mode else 0)

    def nav_controller_output(self, nav_roll_rad: float, nav_pitch_rad: float,
                              nav_bearing_rad: float, target_bearing_rad: float,
                              wp_dist_m: float, alt_error_m: float) -> bytes:
        def deg(x: float) -> int:
            d = math.degrees(x) if math.isfinite(x) else 0.0
            return _i((d + 180.0) % 360.0 - 180.0, -180, 180)
        return self.fields(mavlink2.MAVLink_nav_controller_output_message,
            _f(math.degrees(nav_roll_rad)), _f(math.degrees(nav_pitch_rad)),
            deg(nav_bearing_rad), deg(target_bearing_rad), _i(wp_dist_m, 0, UINT16_MAX),
            _f(alt_error_m), 0.0, 0.0)

    def rc_channels(self, time_boot_ms: int, pwm: list[int], rssi: int) -> bytes:
        ch = [_i(x, 0, UINT16_MAX) for x in pwm[:18]] + [0] * (18 - min(len(pwm), 18))
        return self.fields(mavlink2.MAVLink_rc_channels_message,
            time_boot_ms, min(len(pwm), 18), *ch, rssi & 0xFF)

    def servo_output_raw(self, time_us: int, pwm: list[int]) -> bytes:
        ch = [_i(x, 0, UINT16_MAX) for x in pwm[:16]] + [0] * (16 - min(len(pwm), 16))
        return self.fields(mavlink2.MAVLink_servo_output_raw_message,
            int(time_us) & 0xFFFFFFFF, 0, *ch)

    def ahrs(self, error_rp: float, error_yaw: float) -> bytes:
        return self.fields(mavlink2.MAVLink_ahrs_message, 0.0, 0.0, 0.0, 0.0, 0.0, _f(error_rp),
                                                       _f(error_yaw))

    def ahrs2(self, roll_rad: float, pitch_rad: float, yaw_rad: float, origin: GeoOrigin,
              pos_ned_m) -> bytes:
        lat, lon = ned_to_latlon_e7(origin, float(pos_ned_m[0]), float(pos_ned_m[1]))
        return self.fields(mavlink2.MAVLink_ahrs2_message,
            _f(roll_rad), _f(pitch_rad), _f(yaw_rad), _f(origin.alt_m - float(pos_ned_m[2])),
            lat, lon)

    def simstate(self, roll_rad: float, pitch_rad: float, yaw_rad: float, acc_m_s2,
                 gyro_rad_s, origin: GeoOrigin, pos_ned_m) -> bytes:
        lat, lon = ned_to_latlon_e7(origin, float(pos_ned_m[0]), float(pos_ned_m[1]))
        return self.fields(mavlink2.MAVLink_simstate_message,
            _f(roll_rad), _f(pitch_rad), _f(yaw_rad), *[_f(x) for x in acc_m_s2],
            *[_f(x) for x in gyro_rad_s], lat, lon)

    def wind(self, from_direction_rad: float, speed_m_s: float, speed_z_m_s: float) -> bytes:
        d = math.degrees(from_direction_rad) if math.isfinite(from_direction_rad) else 0.0
        return self.fields(mavlink2.MAVLink_wind_message, _f(d), _f(speed_m_s), _f(speed_z_m_s))

    def vibration(self, time_us: int, vib_m_s2) -> bytes:
        return self.fields(mavlink2.MAVLink_vibration_message,
            int(time_us), *[_f(x) for x in vib_m_s2], 0, 0, 0)

    def terrain_report(self, origin: GeoOrigin, pos_ned_m, terrain_amsl_m: float,
                       loaded_blocks: int) -> bytes:
        lat, lon = ned_to_latlon_e7(origin, float(pos_ned_m[0]), float(pos_ned_m[1]))
        alt = origin.alt_m - float(pos_ned_m[2])
        return self.fields(mavlink2.MAVLink_terrain_report_message,
            lat, lon, 100, _f(terrain_amsl_m), _f(alt - terrain_amsl_m), 0,
            int(loaded_blocks) & 0xFFFF)


# ---- decoding ---------------------------------------------------------------------------

def new_parser() -> mavlink2.MAVLink:
    """A parser for one byte stream: MAVLink 1 and 2, bad frames returned not raised."""
    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = True
    return mav


def _fast_decode_spec(cls) -> tuple:
    """(class, payload unpacker, crc_extra, wire -> constructor order, char positions) of ``cls``."""
    types = dict(zip(cls.fieldnames, cls.fieldtypes))
    assert sum(cls.lengths) == len(cls.lengths), cls.msgname  # no arrays: pymavlink's simple path
    chars = tuple(k for k, name in enumerate(cls.fieldnames) if types[name] == "char")
    return cls, cls.unpacker, cls.crc_extra, tuple(cls.orders), chars


#: What a GCS sends a vehicle most (setpoints, heartbeats, commands): decoded here when a whole
#: read is nothing but such unsigned MAVLink 2 frames, into the very message objects pymavlink's
#: parser makes (tests/sitl/mavlink/test_fast_codec.py); anything else goes through pymavlink's parser.
_FAST_DECODE = {c.id: _fast_decode_spec(c) for c in (
    mavlink2.MAVLink_heartbeat_message, mavlink2.MAVLink_set_position_target_local_ned_message,
    mavlink2.MAVLink_set_position_target_global_int_message, mavlink2.MAVLink_command_long_message,
    mavlink2.MAVLink_command_int_message, mavlink2.MAVLink_rc_channels_override_message)}


def _parse_fast(parser: mavlink2.MAVLink, data: bytes) -> list | None:
    """``parser.parse_buffer(data)``'s messages when ``data`` is whole :data:`_FAST_DECODE` frames
    and the parser holds nothing; None (nothing done) otherwise."""
    if parser.buf_len() or parser.callback is not None or parser.signing.secret_key is not None:
        return None
    n = len(data)
    frames = []
    i = 0
    while i < n:
        if n - i < 12 or data[i] != 0xFD or data[i + 2]:
            return None  # MAVLink 1, signed or unknown flags, or a cut frame: pymavlink's parser
        ln = data[i + 1]
        end = i + 12 + ln
        spec = _FAST_DECODE.get(data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16))
        if end > n or spec is None or ln > spec[1].size:
            return None
        crc = data[end - 2] | (data[end - 1] << 8)
        if mcrf4xx(bytes((spec[2],)), mcrf4xx(data[i + 1:end - 2])) != crc:
            return None
        frames.append((spec, i, end, crc))
        i = end
    out = []
    for (cls, unpacker, _, orders, chars), i, end, crc in frames:
        buf = bytearray(data[i:end])
        payload = bytes(buf[10:-2])
        if len(payload) < unpacker.size:
            payload += bytes(unpacker.size - len(payload))
        t = unpacker.unpack(payload)
        values = [t[o] for o in orders]
        for k in chars:
            values[k] = values[k].rstrip(b"\x00")
        m = cls(*values)
        m._signed = False
        m._msgbuf = buf
        m._payload = buf[6:-2]  # sic: what pymavlink's decode stores for MAVLink 2 too
        m._crc = crc
        m._header = mavlink2.MAVLink_header(cls.id, 0, buf[3], buf[1], buf[4], buf[5], buf[6])
        out.append(m)
    # the parser's state after parse_buffer() of the same bytes
    parser.total_bytes_received += n
    parser.total_packets_received += len(out)
    parser.expected_length = mavlink2.HEADER_LEN_V2 + 2
    parser.have_prefix_error = False
    return out


def parse(parser: mavlink2.MAVLink, data: bytes) -> list[mavlink2.MAVLink_message]:
    """Every complete, valid message in ``data`` (bad CRC, unknown ids and junk dropped)."""
    fast = _parse_fast(parser, data) if data else None
    if fast is not None:
        return fast
    try:
        msgs = parser.parse_buffer(data) or []
    except Exception:  # pymavlink raises on some malformed input even in robust mode
        return []
    return [m for m in msgs if not isinstance(m, mavlink2.MAVLink_bad_data)]


@dataclass(frozen=True)
class LocalSetpoint:
    """SET_POSITION_TARGET_LOCAL_NED in SI units, frame conversion left to the caller."""

    frame: int
    type_mask: int
    position_m: np.ndarray      # (3,) as sent (NED or body-FRD offset), m
    velocity_m_s: np.ndarray    # (3,) m/s
    accel_m_s2: np.ndarray      # (3,) m/s^2
    yaw_rad: float
    yaw_rate_rad_s: float


def decode_local_setpoint(msg) -> LocalSetpoint:
    """SET_POSITION_TARGET_LOCAL_NED fields (m, m/s, m/s^2, rad) as float64."""
    return LocalSetpoint(int(msg.coordinate_frame), int(msg.type_mask),
                         np.array([msg.x, msg.y, msg.z], dtype=np.float64),
                         np.array([msg.vx, msg.vy, msg.vz], dtype=np.float64),
                         np.array([msg.afx, msg.afy, msg.afz], dtype=np.float64),
                         float(msg.yaw), float(msg.yaw_rate))


def decode_global_setpoint(msg, origin: GeoOrigin, home_alt_amsl_m: float) -> LocalSetpoint:
    """SET_POSITION_TARGET_GLOBAL_INT to a LOCAL_NED setpoint (frame set to LOCAL_NED).

    Altitude frames: GLOBAL(_INT) is AMSL, GLOBAL_RELATIVE_ALT(_INT) and
    GLOBAL_TERRAIN_ALT(_INT) are taken relative to home (flat terrain).
    """
    north, east = latlon_e7_to_ned(origin, float(msg.lat_int), float(msg.lon_int))
    frame = int(msg.coordinate_frame)
    if frame in (mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_FRAME_GLOBAL_INT):
        down = origin.alt_m - float(msg.alt)
    else:
        down = origin.alt_m - (home_alt_amsl_m + float(msg.alt))
    local_frame = mavlink2.MAV_FRAME_LOCAL_NED if frame in GLOBAL_FRAMES else -1
    return LocalSetpoint(local_frame, int(msg.type_mask),
                         np.array([north, east, down], dtype=np.float64),
                         np.array([msg.vx, msg.vy, msg.vz], dtype=np.float64),
                         np.array([msg.afx, msg.afy, msg.afz], dtype=np.float64),
                         float(msg.yaw), float(msg.yaw_rate))


GLOBAL_FRAMES = frozenset({mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_FRAME_GLOBAL_INT,
                           mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                           mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                           mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                           mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})

LOCAL_FRAMES = frozenset({mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_OFFSET_NED,
                          mavlink2.MAV_FRAME_BODY_NED, mavlink2.MAV_FRAME_BODY_OFFSET_NED})
BODY_FRAMES = frozenset({mavlink2.MAV_FRAME_BODY_NED, mavlink2.MAV_FRAME_BODY_OFFSET_NED})
OFFSET_FRAMES = frozenset({mavlink2.MAV_FRAME_LOCAL_OFFSET_NED, mavlink2.MAV_FRAME_BODY_NED,
                           mavlink2.MAV_FRAME_BODY_OFFSET_NED})


def ftp_opcode(payload) -> int:
    """Opcode byte of a FILE_TRANSFER_PROTOCOL payload."""
    return int(bytes(payload[:4]).ljust(4, b"\0")[3])
