"""The bridge's transport-free MAVLink 2 codec (units and frames: :mod:`bridge.models.wire`).

The bridge decodes here (:class:`Decoder`, :class:`FastDecoder`) and builds its messages; the
encoding half is :mod:`bridge.sitl.mavlink.framing` (:func:`~bridge.sitl.mavlink.framing.new_encoder`,
:func:`~bridge.sitl.mavlink.framing.pack`). The MAVLink 2 dialect is imported explicitly (no
mavutil, no environment variables); the links and the vehicle client use pymavlink's message
classes and enums directly. The links parse with :class:`FastDecoder`: frames cut by their length byte, CRC checked with fastcrc,
ADSB_VEHICLE kept as bytes and decoded column-wise by numpy (:class:`AdsbBatch`), the radio's and
streams' small messages as :class:`LiteMessage`, anything else by pymavlink; the wire stays
standard MAVLink 2 (stock pymavlink decodes every frame we send; tests check both ways).
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.models.wire import AdsbFields
from bridge.sitl.mavlink import signing as _signing
from bridge.sitl.mavlink._adsb_kernel import scan_frames
from bridge.sitl.mavlink.framing import _ADSB_ID, _ADSB_PAYLOAD, _ADSB_TAIL, ADSB_FLAGS, pack_fields, wire_dtype
from mock_autopilot.codec import mcrf4xx  # CRC-16/MCRF4XX: the one copy, the mock's

#: SET_POSITION_TARGET_LOCAL_NED type_mask: velocity only (ignore position, accel, yaw, yaw rate).
TYPE_MASK_VELOCITY_ONLY = 3527
#: Senders on the world side of the bridge.
GROUND_STATION_SYSID = 250  # the ground-telemetry source (ADSB_VEHICLE + SYSTEM_TIME markers)
RADIO_HUB_SYSID = 251  # the simulated radio's own markers
PLANNER_SYSID = 255  # a planner as a GCS on its autopilot link (SYSID_MYGCS default)
PLANNER_COMPID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
#: NAMED_VALUE_INT name carrying a UAV's coverage |N_i| on the radio.
COVERAGE_NAME = b"cov"


_FLOAT_FIELDS: dict[type, tuple[str, ...]] = {}


#: Float fields where MAVLink itself uses NaN for "not given" (ArduPilot sends HOME_POSITION with
#: q = NaN), so NaN there does not make the message unusable.
_NAN_MEANS_UNSET = {"HOME_POSITION": ("q",)}


def _finite_fields(msg) -> bool:
    """True when every float field of ``msg`` is finite (NaN/inf fields make a message unusable)."""
    names = _FLOAT_FIELDS.get(type(msg))
    if names is None:
        types = getattr(msg, "fieldtypes", [])
        unset = _NAN_MEANS_UNSET.get(msg.get_type(), ())
        names = tuple(n for n, t in zip(msg.get_fieldnames(), types) if t in ("float", "double") and n not in unset)
        _FLOAT_FIELDS[type(msg)] = names
    for name in names:
        v = getattr(msg, name)
        if isinstance(v, float):
            if not math.isfinite(v):
                return False
        elif isinstance(v, (list, tuple)) and not all(math.isfinite(x) for x in v):
            return False
    return True


class Decoder:
    """Incremental MAVLink 2/1 parser that never raises: bad frames and non-finite fields are dropped.

    ``feed(data)`` returns the well-formed messages completed by ``data``; ``dropped`` counts what
    was thrown away (CRC errors, garbage, NaN/inf fields).
    """

    def __init__(self) -> None:
        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True
        self.dropped = 0

    def feed(self, data: bytes) -> list:
        """Parse ``data``; return the good messages it completes, in order."""
        try:
            msgs = self._mav.parse_buffer(bytes(data)) or []
        except Exception:  # noqa: BLE001 - a malformed stream must never crash a planner
            self.dropped += 1
            self._mav = mavlink.MAVLink(None)
            self._mav.robust_parsing = True
            return []
        good = []
        for m in msgs:
            if m.get_type() == "BAD_DATA" or not _finite_fields(m):
                self.dropped += 1
                continue
            good.append(m)
        return good


#: ADSB_VEHICLE payload as numpy sees it (wire order, little-endian, 38 bytes untruncated).
_ADSB_DTYPE = wire_dtype(mavlink.MAVLink_adsb_vehicle_message)
_ADSB_LEN = _ADSB_DTYPE.itemsize
_ZEROS = bytes(_ADSB_LEN)


class AdsbBatch:
    """Consecutive ADSB_VEHICLE frames from one sender, kept as bytes (no message object per agent).

    ``get_type()`` is ``"ADSB_BATCH"``; :meth:`fields` decodes every row at once with numpy;
    :attr:`frames` (the tlog's and the shared picture's view) is cut from the received bytes only
    when asked for.
    """

    __slots__ = ("src_system", "_frames", "_blocks", "payloads")

    def __init__(self, src_system: int) -> None:
        self.src_system = src_system
        self._frames: list[bytes] = []
        self._blocks: list[tuple[bytes, np.ndarray, int]] = []  # (buffer, frame starts, end): not yet cut
        self.payloads: list[bytes] = []  # zero-padded to 38 bytes each (one element may hold several)

    @property
    def frames(self) -> list[bytes]:
        """Every frame, in arrival order (cut from the buffers on first use)."""
        if self._blocks:
            for buf, starts, end in self._blocks:
                bounds = starts.tolist() + [end]
                self._frames += [buf[a:b] for a, b in zip(bounds, bounds[1:])]
            self._blocks = []
        return self._frames

    def add_block(self, buf: bytes, starts: np.ndarray, end: int, payloads: bytes) -> None:
        """Frames ``buf[starts[k]:starts[k+1]]`` (the last ends at ``end``) with their padded payloads
        (kept after every frame added before: :attr:`frames` cuts in order)."""
        self._blocks.append((buf, starts, end))
        self.payloads.append(payloads)

    def get_type(self) -> str:
        return "ADSB_BATCH"

    def get_srcSystem(self) -> int:  # noqa: N802 - pymavlink's spelling
        return self.src_system

    def __len__(self) -> int:
        return sum(len(p) for p in self.payloads) // _ADSB_LEN

    def fields(self) -> AdsbFields:
        """Every row's integer fields, as :func:`adsb_fields_from_messages` of the decoded messages."""
        a = np.frombuffer(b"".join(self.payloads), dtype=_ADSB_DTYPE)
        return AdsbFields(a["ICAO_address"].astype(np.int64), a["lat"].astype(np.int64), a["lon"].astype(np.int64),
                          a["altitude"].astype(np.int64), a["heading"].astype(np.int64),
                          a["hor_velocity"].astype(np.int64), a["ver_velocity"].astype(np.int64))


def adsb_batch_of(msg) -> AdsbBatch:
    """A one-row :class:`AdsbBatch` of a pymavlink ADSB_VEHICLE message (e.g. a signed frame)."""
    b = AdsbBatch(msg.get_srcSystem())
    buf = bytes(msg.get_msgbuf())
    b.frames.append(buf)
    values = [getattr(msg, name) for name in msg.ordered_fieldnames]
    values = [v.encode() if isinstance(v, str) else v for v in values]  # the callsign, as pymavlink decoded it
    payload = _ADSB_PAYLOAD.pack(*values)
    b.payloads.append(payload)
    return b


def concat_adsb(batches: list[AdsbBatch]) -> AdsbFields:
    """One :class:`AdsbFields` of several batches (rows in arrival order)."""
    if len(batches) == 1:
        return batches[0].fields()
    joined = AdsbBatch(batches[0].src_system)
    for b in batches:
        joined.payloads += b.payloads
    return joined.fields()


class LiteMessage:
    """A decoded message of one of the link's frequent small types, without pymavlink's object cost.

    Same reading API as a pymavlink message for what the bridge uses: field attributes (strings
    NUL-terminated and decoded as pymavlink does), ``get_type()``, ``get_srcSystem()``,
    ``get_srcComponent()``, ``get_msgbuf()`` (the frame), ``to_dict()``.
    """

    def __init__(self, name: str, fieldnames, src: int, comp: int, frame: bytes) -> None:
        self._type = name
        self._fieldnames = fieldnames
        self._src = src
        self._comp = comp
        self._msgbuf = frame

    def get_type(self) -> str:
        return self._type

    def get_srcSystem(self) -> int:  # noqa: N802 - pymavlink's spelling
        return self._src

    def get_srcComponent(self) -> int:  # noqa: N802
        return self._comp

    def get_msgbuf(self) -> bytes:
        return self._msgbuf

    def get_fieldnames(self) -> list[str]:
        return list(self._fieldnames)

    def to_dict(self) -> dict:
        d = {"mavpackettype": self._type}
        for n in self._fieldnames:
            d[n] = getattr(self, n)
        return d

    def __repr__(self) -> str:
        return f"{self._type} {self.to_dict()}"


def _lite_spec(cls) -> tuple:
    """(name, unpacker, crc_extra byte, wire-order field names, fieldnames, wire positions of the
    float fields, of the char fields)."""
    wire = cls.ordered_fieldnames
    types = dict(zip(cls.fieldnames, cls.fieldtypes))
    assert all(n == 0 or types[k] == "char" for k, n in zip(wire, cls.array_lengths)), cls.msgname
    return (cls.msgname, cls.unpacker, bytes([cls.crc_extra]), tuple(wire), tuple(cls.fieldnames),
            tuple(j for j, n in enumerate(wire) if types[n] in ("float", "double")),
            tuple(j for j, n in enumerate(wire) if types[n] == "char"))


#: Types decoded by :class:`LiteMessage` (no arrays but strings): the radio's and the streams' bulk.
_LITE = {c.id: _lite_spec(c) for c in (mavlink.MAVLink_local_position_ned_message,
                                       mavlink.MAVLink_named_value_int_message,
                                       mavlink.MAVLink_system_time_message,
                                       mavlink.MAVLink_heartbeat_message,
                                       mavlink.MAVLink_sys_status_message)}


_NON_FINITE = object()

#: Lite frames decoded lately, by their bytes (the message, or _NON_FINITE). The radio hub relays a
#: broadcast's frames unchanged to every UAV in range and hosted planners share this process, so a
#: frame is decoded once, not once per receiver (63 times at 64 UAVs in range of each other). A
#: decode is a function of the bytes alone and a LiteMessage is never changed once made, so
#: receivers may share it. Emptied when full: at most a few MB.
_DECODED: dict[bytes, object] = {}
_DECODED_MAX = 8192


def _lite_decode(spec: tuple, frame: bytes, ln: int):
    """Decode an unsigned v2 frame of a :data:`_LITE` type: the message, None (bad CRC) or _NON_FINITE."""
    name, unpacker, extra, wire, fieldnames, floats, chars = spec
    body_end = 10 + ln
    if mcrf4xx(extra, mcrf4xx(frame[1:body_end])) != frame[body_end] | (frame[body_end + 1] << 8):
        return None
    size = unpacker.size
    payload = frame[10:body_end]
    if ln < size:
        payload += bytes(size - ln)
    elif ln > size:
        payload = payload[:size]
    values = unpacker.unpack(payload)
    isfinite = math.isfinite
    for j in floats:
        if not isfinite(values[j]):
            return _NON_FINITE
    m = LiteMessage(name, fieldnames, frame[5], frame[6], frame)
    d = m.__dict__
    d.update(zip(wire, values))
    for j in chars:
        d[wire[j]] = values[j].rstrip(b"\x00").split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return m


class FastDecoder:
    """MAVLink 2/1 stream parser, same contract as :class:`Decoder`, built for the ground link's volume.

    Frames are cut by their length byte and their CRC (with the message's crc_extra) checked with
    fastcrc; ADSB_VEHICLE frames (the bulk: one per heard agent per step) are not turned into
    Python messages but gathered into :class:`AdsbBatch` objects decoded column-wise by numpy;
    every other frame is decoded by pymavlink's ``decode`` of exactly that frame (CRC checked
    again there) and dropped if a float field is NaN/inf. Garbage between frames is skipped byte by
    byte to the next magic, counting one drop per resync; a bad CRC drops the frame's first byte and
    resyncs (as pymavlink's robust parsing). ``tests/sitl/mavlink/test_codec.py`` checks it field by field
    against stock pymavlink.
    """

    def __init__(self) -> None:
        self._mav = mavlink.MAVLink(None)  # no key here: signatures are checked by ``signing``
        self._mav.robust_parsing = True
        self._buf = bytearray()
        self.dropped = 0
        #: a :class:`bridge.sitl.mavlink.signing.LinkSigning` on a signed link (None: signatures ignored)
        self.signing = None

    def feed(self, data: bytes) -> list:
        """Parse ``data``; return the good messages (and ADSB batches) it completes, in order.

        On a signed link (:attr:`signing` set) every whole frame's CRC and signature are checked
        first; frames the link's signing refuses (unsigned, wrong key, replayed, MAVLink 1 where
        signatures are required) are dropped, the rest take the same fast paths as unsigned ones.
        Unsigned links pay one ``is None`` test per frame.
        """
        self._buf += data
        buf = bytes(self._buf)  # one immutable copy: every frame below is a slice of it
        out: list = []
        n = len(buf)
        i = 0
        batch = None
        crc = mcrf4xx
        sig = self.signing
        arr = pay = starts = None
        while i < n:
            magic = buf[i]
            if magic == 0xFD:
                if n - i < 10:
                    break
                ln = buf[i + 1]
                if buf[i + 2] & 0xFE:  # unknown incompat_flags: pymavlink refuses the frame, so do we
                    self.dropped += 1
                    i += 1
                    continue
                signed = buf[i + 2] & 1
                end = i + 12 + ln + (13 if signed else 0)
                if end > n:
                    break
                msgid = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
                if sig is not None:
                    frame = buf[i:end]
                    if not _signing.crc_ok(frame):  # garbage or bad CRC: resync one byte on
                        self.dropped += 1
                        i += 1
                        continue
                    if not sig.accept(frame):  # a whole frame, not authentic: skipped
                        self.dropped += 1
                        i = end
                        continue
                    signed = 0  # authentic (or allowed): the fast paths below handle the trailer
                if msgid == _ADSB_ID and not signed:
                    if sig is None:  # the bulk: every good frame of this run cut in one compiled loop
                        if arr is None:
                            arr = np.frombuffer(buf, dtype=np.uint8)
                            pay = np.empty((n // 12 + 1, _ADSB_LEN), dtype=np.uint8)
                            starts = np.empty(n // 12 + 1, dtype=np.int64)
                        j, k, src = scan_frames(arr, i, _ADSB_ID, _ADSB_LEN, _ADSB_TAIL[0], pay, starts)
                        if k:
                            if batch is None or batch.src_system != src:
                                batch = AdsbBatch(src)
                                out.append(batch)
                            batch.add_block(buf, starts[:k].copy(), j, pay[:k].tobytes())
                            i = j
                            continue
                    frame = buf[i:end]
                    body_end = 10 + ln
                    if crc(_ADSB_TAIL, crc(frame[1:body_end])) != (frame[body_end] | (frame[body_end + 1] << 8)) \
                            or ln > _ADSB_LEN:
                        self.dropped += 1
                        i += 1
                        continue
                    src = frame[5]
                    if batch is None or batch.src_system != src:
                        batch = AdsbBatch(src)
                        out.append(batch)
                    batch.frames.append(frame)
                    payload = frame[10:body_end]
                    batch.payloads.append(payload + _ZEROS[ln:] if ln < _ADSB_LEN else payload)
                    i = end
                    continue
                spec = _LITE.get(msgid)
                if spec is not None and not signed:
                    batch = None
                    frame = buf[i:end]
                    m = _DECODED.get(frame)
                    if m is None:
                        m = _lite_decode(spec, frame, ln)
                        if m is None:  # bad CRC: resync one byte on
                            self.dropped += 1
                            i += 1
                            continue
                        if len(_DECODED) >= _DECODED_MAX:
                            _DECODED.clear()
                        _DECODED[frame] = m
                    i = end
                    if m is _NON_FINITE:  # a well-formed frame with a NaN/inf field: dropped
                        self.dropped += 1
                    else:
                        out.append(m)
                    continue
            elif magic == 0xFE:
                if n - i < 8:
                    break
                end = i + 8 + buf[i + 1]
                if end > n:
                    break
                if sig is not None and sig.require:  # MAVLink 1 cannot be signed: never authentic
                    sig.rejected += 1
                    self.dropped += 1
                    i += 1
                    continue
            else:
                j = _next_magic(buf, i + 1)
                self.dropped += 1
                i = n if j < 0 else j
                continue
            batch = None
            try:
                m = self._mav.decode(bytearray(buf[i:end]))
            except Exception:  # noqa: BLE001 - bad CRC, unknown id, short payload: resync
                self.dropped += 1
                i += 1
                continue
            i = end
            if not _finite_fields(m):
                self.dropped += 1
                continue
            out.append(m)
        del self._buf[:i]
        return out


def _next_magic(buf: bytearray, start: int) -> int:
    a = buf.find(b"\xfd", start)
    b = buf.find(b"\xfe", start)
    if a < 0:
        return b
    if b < 0:
        return a
    return min(a, b)


def adsb_message(f: AdsbFields, k: int):
    """Row ``k`` of ``f`` as an ADSB_VEHICLE message."""
    icao = int(f.icao[k])
    return mavlink.MAVLink_adsb_vehicle_message(
        icao & 0xFFFFFFFF, int(f.lat[k]), int(f.lon[k]), mavlink.ADSB_ALTITUDE_TYPE_GEOMETRIC,
        int(f.altitude_mm[k]), int(f.heading_cdeg[k]), int(f.hor_velocity_cm_s[k]),
        int(f.ver_velocity_cm_s[k]), b"G%07d" % (icao % 10_000_000), mavlink.ADSB_EMITTER_TYPE_EMERGENCY_SURFACE,
        1, ADSB_FLAGS, 0,
    )


def adsb_fields_from_messages(msgs: list) -> AdsbFields:
    """Decoded ADSB_VEHICLE messages -> :class:`AdsbFields` (rows in message order)."""
    col = lambda name: np.array([getattr(m, name) for m in msgs], dtype=np.int64)  # noqa: E731
    return AdsbFields(col("ICAO_address"), col("lat"), col("lon"), col("altitude"), col("heading"),
                      col("hor_velocity"), col("ver_velocity"))


SETPOINT_CLASS = mavlink.MAVLink_set_position_target_local_ned_message


def velocity_setpoint_args(time_boot_ms: int, target_system: int, velocity_ned_m_s) -> tuple:
    """The :data:`SETPOINT_CLASS` arguments of :func:`velocity_setpoint` (for :func:`pack_fields`)."""
    vn, ve, vd = (float(v) for v in velocity_ned_m_s)
    return (int(time_boot_ms) & 0xFFFFFFFF, int(target_system), 1, mavlink.MAV_FRAME_LOCAL_NED,
            TYPE_MASK_VELOCITY_ONLY, 0.0, 0.0, 0.0, vn, ve, vd, 0.0, 0.0, 0.0, 0.0, 0.0)


def velocity_setpoint(time_boot_ms: int, target_system: int, velocity_ned_m_s) -> object:
    """SET_POSITION_TARGET_LOCAL_NED, frame LOCAL_NED, velocity only (type_mask 3527)."""
    return SETPOINT_CLASS(*velocity_setpoint_args(time_boot_ms, target_system, velocity_ned_m_s))


def _broadcast_args(time_ms: int, xy_m, vel_m_s, altitude_m: float, coverage: int) -> list[tuple]:
    t = int(time_ms) & 0xFFFFFFFF
    return [(mavlink.MAVLink_local_position_ned_message,
             (t, float(xy_m[0]), float(xy_m[1]), -float(altitude_m), float(vel_m_s[0]), float(vel_m_s[1]), 0.0)),
            (mavlink.MAVLink_named_value_int_message, (t, COVERAGE_NAME, int(coverage)))]


def broadcast_messages(time_ms: int, xy_m, vel_m_s, altitude_m: float, coverage: int) -> list:
    """A UAV's radio broadcast: LOCAL_POSITION_NED (field frame) + NAMED_VALUE_INT 'cov' = |N_i|.

    Both carry the same ``time_boot_ms`` (the mission time of the broadcast) so a receiver pairs them.
    """
    return [cls(*args) for cls, args in _broadcast_args(time_ms, xy_m, vel_m_s, altitude_m, coverage)]


def broadcast_frames(enc: mavlink.MAVLink, time_ms: int, xy_m, vel_m_s, altitude_m: float, coverage: int) -> list:
    """:func:`broadcast_messages` packed with ``enc`` (the same frames as packing them one by one)."""
    return [pack_fields(enc, cls, *args) for cls, args in _broadcast_args(time_ms, xy_m, vel_m_s, altitude_m, coverage)]


def marker_message(time_ms: int):
    """SYSTEM_TIME as the end-of-batch marker of the ground station and the radio (lockstep sync)."""
    return mavlink.MAVLink_system_time_message(0, int(time_ms) & 0xFFFFFFFF)


HEARTBEAT_GCS_ARGS = (mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                      mavlink.MAV_STATE_ACTIVE, 3)


def heartbeat_gcs():
    """The HEARTBEAT a planner sends on each link (a GCS/companion identity)."""
    return mavlink.MAVLink_heartbeat_message(*HEARTBEAT_GCS_ARGS)


# --------------------------------------------------------------------------------------------
# World <-> external planner synchronisation (lockstep with a planner in another process)

#: Sync phases the world sends an external planner (NAMED_VALUE_INT name), see docs/SITL.md.
SYNC_PHASES = ("prepare", "tick", "view", "decide", "resend", "land", "end")
#: What an external planner says besides echoing a sync: task finished, failed, leaving, config digest.
SYNC_DONE, SYNC_FAILED, SYNC_BYE, SYNC_CFG = "done", "failed", "bye", "cfg"
#: An external planner's planner raised or decided what no vehicle may fly (value = the step): the
#: world's run fails as it does when a hosted planner does (bridge.run.core.PlannerError).
SYNC_PLANNER_ERROR = "plan_err"


def sync_message(name: str, value: int, time_ms: int):
    """NAMED_VALUE_INT used for the world <-> external planner handshake (name <= 10 chars)."""
    return mavlink.MAVLink_named_value_int_message(int(time_ms) & 0xFFFFFFFF, name.encode(), int(value))


def sync_name(msg) -> str:
    """The name of a NAMED_VALUE_INT as str (pymavlink gives str or bytes depending on version)."""
    n = msg.name
    return n.decode(errors="replace") if isinstance(n, (bytes, bytearray)) else str(n)
