"""The bridge codec's framing half: MAVLink 2 frames built without pymavlink's per-frame objects.

The encoding half of the bridge's codec (:mod:`bridge.sitl.mavlink.codec` decodes): encode with
:func:`pack`, :func:`pack_fields`, :func:`pack_adsb_frames`, imported from here.
Every frame is byte for byte what pymavlink's MAVLink 2 ``_pack`` writes (tests/sitl/mavlink/test_codec.py,
tests/sitl/mavlink/test_fast_codec.py): the framing itself (pack specs, CRC, the frame) is the
mock's, :func:`mock_autopilot.codec.frame_unsigned`, written once for both sides; other messages
and signing encoders go through pymavlink itself.
"""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.models.wire import AdsbFields
from bridge.sitl.mavlink._adsb_kernel import frame_block

# The one copy of MAVLink 2 framing (pack specs, CRC-16/MCRF4XX, unsigned frames) is the mock's:
# Links -> Mock is an allowed direction and the mock imports nothing of survnet.
from mock_autopilot.codec import fast_pack_spec, frame_unsigned

ADSB_FLAGS = (mavlink.ADSB_FLAGS_VALID_COORDS | mavlink.ADSB_FLAGS_VALID_ALTITUDE
              | mavlink.ADSB_FLAGS_VALID_HEADING | mavlink.ADSB_FLAGS_VALID_VELOCITY
              | mavlink.ADSB_FLAGS_VALID_CALLSIGN)


# --------------------------------------------------------------------------------------------
# pymavlink, transport-free


class _Sink:
    """A ``.write`` target collecting encoded bytes (pymavlink's MAVLink(file) needs one)."""

    def __init__(self) -> None:
        self.buf = bytearray()

    def write(self, data: bytes) -> None:
        self.buf += data


def new_encoder(sysid: int, compid: int) -> mavlink.MAVLink:
    """A MAVLink 2 encoder for one sender; ``pack(msg)`` via :func:`pack`."""
    return mavlink.MAVLink(_Sink(), srcSystem=int(sysid), srcComponent=int(compid))


#: What the bridge sends every step, packed without pymavlink's per-frame objects (same bytes:
#: tests/sitl/mavlink/test_codec.py); any other message, and any signing encoder, goes through pymavlink.
_FAST_PACK = {c: fast_pack_spec(c) for c in (mavlink.MAVLink_set_position_target_local_ned_message,
                                                mavlink.MAVLink_heartbeat_message,
                                                mavlink.MAVLink_local_position_ned_message,
                                                mavlink.MAVLink_named_value_int_message,
                                                mavlink.MAVLink_system_time_message,
                                                mavlink.MAVLink_command_long_message)}


def pack(enc: mavlink.MAVLink, msg) -> bytes:
    """Encode one message with ``enc``'s identity and next sequence number; returns its frame.

    The frequent types (:data:`_FAST_PACK`) are framed here exactly as pymavlink's MAVLink 2
    ``_pack`` does (payload by the message's own struct, trailing zeros cut down to one byte,
    CRC-16/MCRF4XX with crc_extra); the rest by pymavlink.
    """
    spec = _FAST_PACK.get(type(msg))
    if spec is None or enc.signing.sign_outgoing:
        frame = msg.pack(enc)
    else:
        frame = frame_unsigned(spec, spec[1](msg), enc.seq, enc.srcSystem, enc.srcComponent)
    enc.seq = (enc.seq + 1) % 256
    return frame


def pack_fields(enc: mavlink.MAVLink, cls, *args) -> bytes:
    """``pack(enc, cls(*args))`` without building the message object when ``cls`` is framed here."""
    spec = _FAST_PACK.get(cls)
    if spec is None or enc.signing.sign_outgoing:
        return pack(enc, cls(*args))
    frame = frame_unsigned(spec, [args[k] for k in spec[4]], enc.seq, enc.srcSystem, enc.srcComponent)
    enc.seq = (enc.seq + 1) % 256
    return frame


def wire_dtype(msg_class, text_as_bytes: bool = True) -> np.dtype:
    """The numpy dtype of a message's MAVLink payload, from pymavlink's own layout (its ``unpacker``
    format and ``ordered_fieldnames``), so no message layout is written out by hand here.

    Args:
        text_as_bytes: char arrays (e.g. ADSB_VEHICLE's callsign) as ``S<n>`` (decoding) or as
            ``(u1, (n,))`` (vectorised packing).
    """
    codes = {"B": "u1", "b": "i1", "H": "<u2", "h": "<i2", "I": "<u4", "i": "<i4", "Q": "<u8", "q": "<i8",
             "f": "<f4", "d": "<f8", "c": "S1"}
    fmt = msg_class.unpacker.format.lstrip("<")
    fields, names, i = [], list(msg_class.ordered_fieldnames), 0
    while i < len(fmt):
        j = i
        while fmt[j].isdigit():
            j += 1
        count, code = int(fmt[i:j] or 1), fmt[j]
        name = names[len(fields)]
        if code == "s":
            fields.append((name, f"S{count}") if text_as_bytes else (name, "u1", (count,)))
        else:
            fields.append((name, codes[code], (count,)) if count > 1 else (name, codes[code]))
        i = j + 1
    return np.dtype(fields)


_ADSB_PAYLOAD = mavlink.MAVLink_adsb_vehicle_message.unpacker  # ADSB_VEHICLE wire order
_ADSB_TAIL = bytes([mavlink.MAVLink_adsb_vehicle_message.crc_extra])
_ADSB_ID = mavlink.MAVLINK_MSG_ID_ADSB_VEHICLE


_ADSB_PACK_DTYPE = wire_dtype(mavlink.MAVLink_adsb_vehicle_message, text_as_bytes=False)
_DIGITS = 10 ** np.arange(6, -1, -1, dtype=np.int64)
def pack_adsb_frames(enc: mavlink.MAVLink, f: AdsbFields) -> list[bytes]:
    """ADSB_VEHICLE frames for every row of ``f``, byte-identical to pymavlink's ``pack``, much faster.

    The ground station sends one frame per heard agent per UAV per step (the benchmark's hottest
    path): every payload is laid out at once in a numpy structured array (wire order,
    :func:`adsb_payloads`), and the frames, headers and CRCs are written by one compiled loop
    (:func:`bridge.sitl.mavlink._adsb_kernel.frame_block`), exactly as pymavlink's MAVLink 2 ``_pack`` does
    (unsigned; the last byte, tslc = 1, is never zero, so pymavlink's trailing-zero truncation
    never applies).
    """
    n = int(np.asarray(f.icao).shape[0])
    if n == 0:
        return []
    return frame_adsb_payloads(enc, adsb_payloads(f), 0, n)


def adsb_payloads(f: AdsbFields) -> bytes:
    """The ADSB_VEHICLE payloads (wire order, 38 bytes each) of every row of ``f``, back to back."""
    n = int(np.asarray(f.icao).shape[0])
    a = np.zeros(n, dtype=_ADSB_PACK_DTYPE)
    icao = np.asarray(f.icao, dtype=np.int64)
    a["ICAO_address"] = icao & 0xFFFFFFFF
    a["lat"] = f.lat
    a["lon"] = f.lon
    a["altitude"] = f.altitude_mm
    a["heading"] = f.heading_cdeg
    a["hor_velocity"] = f.hor_velocity_cm_s
    a["ver_velocity"] = f.ver_velocity_cm_s
    a["flags"] = ADSB_FLAGS
    a["altitude_type"] = mavlink.ADSB_ALTITUDE_TYPE_GEOMETRIC
    cs = a["callsign"]
    cs[:, 0] = ord("G")
    cs[:, 1:8] = (icao % 10_000_000)[:, None] // _DIGITS % 10 + ord("0")
    a["emitter_type"] = mavlink.ADSB_EMITTER_TYPE_EMERGENCY_SURFACE
    a["tslc"] = 1
    return a.tobytes()


def frame_adsb_block(enc: mavlink.MAVLink, raw: bytes, start: int, stop: int) -> bytes:
    """Frames (``enc``'s identity and next sequence numbers) of rows ``start:stop`` of
    :func:`adsb_payloads`, back to back: what :func:`frame_adsb_payloads` gives, joined."""
    size = _ADSB_PACK_DTYPE.itemsize
    n = stop - start
    if n <= 0:
        return b""
    payloads = np.frombuffer(raw, dtype=np.uint8, count=n * size, offset=start * size)
    block = frame_block(payloads, n, size, enc.srcSystem & 0xFF, enc.srcComponent & 0xFF, enc.seq,
                        _ADSB_ID, _ADSB_TAIL[0]).tobytes()
    enc.seq = (enc.seq + n) & 0xFF
    return block


def frame_adsb_payloads(enc: mavlink.MAVLink, raw: bytes, start: int, stop: int) -> list[bytes]:
    """Frames (``enc``'s identity and next sequence numbers) of rows ``start:stop`` of :func:`adsb_payloads`."""
    if stop <= start:
        return []
    block = frame_adsb_block(enc, raw, start, stop)
    flen = len(block) // (stop - start)
    return [block[k:k + flen] for k in range(0, len(block), flen)]
