"""The fast MAVLink packers (bridge and mock) write exactly pymavlink's bytes.

Each side packs its frequent message types itself (``bridge.sitl.mavlink.framing.pack``,
``mock_autopilot.codec.Packer.pack``); these tests pack random field values both ways, including
zero tails (MAVLink 2 truncation), NaN, strings and every sequence number, and check the bytes.
"""

from __future__ import annotations

import inspect
import math
import random

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.models import wire
from bridge.sitl.mavlink import codec, framing
from mock_autopilot import codec as mock_codec
from mock_autopilot.geodesy import GeoOrigin

_INT_RANGES = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535), "int16_t": (-32768, 32767),
               "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1), "uint64_t": (0, 2**64 - 1),
               "int64_t": (-2**63, 2**63 - 1)}


def _value(rng: random.Random, ftype: str, length: int, all_zero: bool = False):
    zero = all_zero or rng.random() < 0.3  # zero tails exercise the payload truncation
    if ftype == "char":
        return b"" if zero else bytes(rng.randrange(1, 128) for _ in range(rng.randrange(1, length + 1)))
    if ftype in ("float", "double"):
        return 0.0 if zero else rng.choice([rng.uniform(-1e6, 1e6), math.nan, math.inf, -0.0, 1e-40])
    lo, hi = _INT_RANGES[ftype]
    return 0 if zero else rng.randint(lo, hi)


def _random_message(cls, rng: random.Random, all_zero: bool = False):
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    args = [_value(rng, t, lengths[n], all_zero) for n, t in zip(cls.fieldnames, cls.fieldtypes)]
    return cls(*args)


def _pymavlink_frame(mav, msg) -> bytes:
    return bytes(msg.pack(mav))


@pytest.mark.parametrize("cls", list(framing._FAST_PACK), ids=lambda c: c.msgname)  # noqa: SLF001
def test_bridge_pack_is_pymavlinks_bytes(cls):
    rng = random.Random(cls.id)
    enc = framing.new_encoder(42, 191)
    ref = mavlink.MAVLink(None, srcSystem=42, srcComponent=191)
    for k in range(600):
        msg = _random_message(cls, rng, all_zero=k == 0)  # all zero: a one-byte payload
        ref.seq = enc.seq
        want = _pymavlink_frame(ref, msg)
        assert framing.pack(enc, msg) == want, k
        assert enc.seq == (ref.seq + 1) % 256


@pytest.mark.parametrize("cls", sorted(mock_codec._FAST_PACK, key=lambda c: c.id),  # noqa: SLF001
                         ids=lambda c: c.msgname)
def test_mock_pack_is_pymavlinks_bytes(cls):
    rng = random.Random(cls.id)
    packer = mock_codec.Packer(7, 1)
    ref = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    for k in range(600):
        msg = _random_message(cls, rng, all_zero=k == 0)  # all zero: a one-byte payload
        ref.seq = packer.mav.seq
        want = _pymavlink_frame(ref, msg)
        assert packer.pack(msg) == want, k


@pytest.mark.parametrize("cls", sorted(set(framing._FAST_PACK) | set(mock_codec._FAST_PACK),  # noqa: SLF001
                                       key=lambda c: c.id), ids=lambda c: c.msgname)
def test_fast_types_pack_their_wire_fields_in_order(cls):
    """pymavlink's generated pack passes exactly ``self.<field>`` in wire order (a char field as
    ``self._<field>_raw``, no arrays): what the fast packers read."""
    src = inspect.getsource(cls.pack)
    args = src.split("self.unpacker.pack(", 1)[1].split(")", 1)[0]
    types = dict(zip(cls.fieldnames, cls.fieldtypes))
    want = [f"self._{n}_raw" if types[n] == "char" else f"self.{n}" for n in cls.ordered_fieldnames]
    assert [a.strip() for a in args.split(",")] == want


def test_signing_encoders_still_sign():
    """A packer that signs (the mock's, once a key is set) goes through pymavlink's signing."""
    packer = mock_codec.Packer(1, 1)
    s = packer.mav.signing
    s.secret_key, s.sign_outgoing, s.link_id, s.timestamp = bytes(range(32)), True, 0, 1000
    frame = packer.heartbeat(81, 4, 4)
    assert frame[2] & 1 and len(frame) == 12 + frame[1] + 13


def _msg_state(m) -> tuple:
    return (type(m), m.get_msgId(), m.get_srcSystem(), m.get_srcComponent(), m.get_seq(), m.get_crc(),
            bytes(m.get_msgbuf()), bytes(m.get_payload()), m.get_signed(), type(m.get_msgbuf()),
            type(m.get_payload()), repr(m.to_dict()), m._header.incompat_flags, m._header.compat_flags,  # noqa: SLF001
            m._header.mlen)  # noqa: SLF001


def _parser_state(p) -> tuple:
    return (p.total_bytes_received, p.total_packets_received, p.total_receive_errors, p.expected_length,
            p.have_prefix_error, p.buf_len())


def test_mock_parse_gives_pymavlinks_messages():
    """Reads of whole fast-type frames decode to pymavlink's very objects; anything else (junk, a
    cut frame, another type, MAVLink 1) falls back to pymavlink for the whole read."""
    rng = random.Random(5)
    classes = [spec[0] for spec in mock_codec._FAST_DECODE.values()]  # noqa: SLF001
    senders = [mavlink.MAVLink(None, srcSystem=s, srcComponent=c) for s, c in ((255, 190), (1, 1), (42, 7))]
    fast = mock_codec.new_parser()
    ref = mock_codec.new_parser()
    fast_used = 0
    for k in range(1500):
        data = b""
        for _ in range(rng.randrange(1, 5)):
            enc = rng.choice(senders)
            msg = _random_message(rng.choice(classes), rng, all_zero=rng.random() < 0.05)
            data += bytes(msg.pack(enc))
            enc.seq = (enc.seq + 1) % 256
        r = rng.random()
        if r < 0.05:
            data = data[:-3]  # a cut frame: the rest comes with the next read
        elif r < 0.1:
            data = data[:5] + bytes([data[5] ^ 0xFF]) + data[6:]  # bad CRC
        elif r < 0.15:
            data += bytes(mavlink.MAVLink_attitude_message(1, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0).pack(senders[0]))
        elif r < 0.2:
            data = b"\x00junk" + data
        elif r < 0.25:
            data += bytes(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(senders[0], force_mavlink1=True))
        fast_used += mock_codec._parse_fast(mock_codec.new_parser(), data) is not None  # noqa: SLF001
        got = mock_codec.parse(fast, data)
        try:
            want = [m for m in (ref.parse_buffer(data) or []) if not isinstance(m, mavlink.MAVLink_bad_data)]
        except Exception:  # noqa: BLE001 - as mock_codec.parse
            want = []
        assert [_msg_state(m) for m in got] == [_msg_state(m) for m in want], k
        assert _parser_state(fast) == _parser_state(ref), k
    assert fast_used > 1000


@pytest.mark.parametrize("cls", sorted(mock_codec._FAST_PACK, key=lambda c: c.id),  # noqa: SLF001
                         ids=lambda c: c.msgname)
def test_mock_fields_is_pack_of_the_message(cls):
    """``Packer.fields(cls, *args)`` (no message object) frames exactly ``Packer.pack(cls(*args))``."""
    rng = random.Random(cls.id + 1)
    a, b = mock_codec.Packer(9, 1), mock_codec.Packer(9, 1)
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    for k in range(300):
        args = [_value(rng, t, lengths[n], k == 0) for n, t in zip(cls.fieldnames, cls.fieldtypes)]
        assert a.fields(cls, *args) == b.pack(cls(*args)), k


def test_ground_station_step_conversion_is_per_batch_conversion():
    """The ground station converts a step's batches in one call: every frame is what converting and
    packing its batch alone gives (elementwise numpy), empty batches and far-off agents included."""
    import numpy as np

    origin = GeoOrigin(-35.363261, 149.165230, 584.0)
    rng = np.random.default_rng(3)
    for _ in range(200):
        sizes = rng.integers(0, 40, rng.integers(1, 6))
        batches = [(rng.integers(0, 10**8, k), rng.normal(500, 400, (k, 2)) * rng.choice([1, 1e4]),
                    rng.normal(0, 2, (k, 2)).astype(rng.choice([np.float32, np.float64]))) for k in sizes]
        want_enc, got_enc = [framing.new_encoder(250, 1) for _ in batches], [framing.new_encoder(250, 1) for _ in batches]
        for e, g in zip(want_enc, got_enc):
            e.seq = g.seq = int(rng.integers(0, 256))
        want = [framing.pack_adsb_frames(e, wire.ground_to_adsb(*b, origin)) for e, b in zip(want_enc, batches)]
        f = wire.ground_to_adsb(np.concatenate([b[0] for b in batches]), np.concatenate([b[1] for b in batches]),
                                np.concatenate([b[2].astype(np.float64) for b in batches]), origin)
        raw, k, got = framing.adsb_payloads(f), 0, []
        for g, n in zip(got_enc, sizes):
            got.append(framing.frame_adsb_payloads(g, raw, k, k + int(n)))
            k += int(n)
        assert got == want
        assert [e.seq for e in want_enc] == [g.seq for g in got_enc]


@pytest.mark.parametrize("cls", list(framing._FAST_PACK), ids=lambda c: c.msgname)  # noqa: SLF001
def test_bridge_pack_fields_is_pack_of_the_message(cls):
    rng = random.Random(cls.id + 2)
    a, b = framing.new_encoder(5, 191), framing.new_encoder(5, 191)
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    for k in range(300):
        args = [_value(rng, t, lengths[n], k == 0) for n, t in zip(cls.fieldnames, cls.fieldtypes)]
        assert framing.pack_fields(a, cls, *args) == framing.pack(b, cls(*args)), k


def test_bridge_per_step_messages_pack_as_their_messages():
    a, b = framing.new_encoder(2, 191), framing.new_encoder(2, 191)
    frames = codec.broadcast_frames(a, 12000, (1.5, -2.25), (0.5, 0.0), 10.0, 7)
    assert frames == [framing.pack(b, m) for m in codec.broadcast_messages(12000, (1.5, -2.25), (0.5, 0.0), 10.0, 7)]
    args = codec.velocity_setpoint_args(1234, 1, [1.5, -2.25, 0.0])
    assert framing.pack_fields(a, codec.SETPOINT_CLASS, *args) == \
        framing.pack(b, codec.velocity_setpoint(1234, 1, [1.5, -2.25, 0.0]))
    assert framing.pack_fields(a, mavlink.MAVLink_heartbeat_message, *codec.HEARTBEAT_GCS_ARGS) == \
        framing.pack(b, codec.heartbeat_gcs())


def test_adsb_block_and_cut_frames_are_the_frames_on_the_wire():
    """The ground station's one-block send is its frames joined, and the decoder's compiled cut
    gives back those very frames (the tlog's and the shared picture's view) and their rows, whatever
    the read boundaries and with other senders' frames between."""
    import numpy as np

    origin = GeoOrigin(-35.363261, 149.165230, 584.0)
    rng = np.random.default_rng(5)
    f = wire.ground_to_adsb(rng.integers(0, 10**8, 60), rng.uniform(0, 1000, (60, 2)),
                            rng.normal(0, 2, (60, 2)), origin)
    raw = framing.adsb_payloads(f)
    a, b, other = framing.new_encoder(250, 1), framing.new_encoder(250, 1), framing.new_encoder(3, 1)
    a.seq = b.seq = 230
    block = framing.frame_adsb_block(a, raw, 0, 60)
    frames = framing.frame_adsb_payloads(b, raw, 0, 60)
    assert block == b"".join(frames) and a.seq == b.seq == (230 + 60) % 256
    theirs = framing.frame_adsb_payloads(other, raw, 10, 20)
    stream = b"".join(frames[:25] + theirs + frames[25:])
    got, i = [], 0
    dec = codec.FastDecoder()
    while i < len(stream):
        j = i + int(rng.integers(1, 400))
        got += dec.feed(stream[i:j])
        i = j
    assert [f for m in got for f in m.frames] == frames[:25] + theirs + frames[25:]
    srcs = [m.get_srcSystem() for m in got]
    assert [s for k, s in enumerate(srcs) if k == 0 or srcs[k - 1] != s] == [250, 3, 250] and dec.dropped == 0
    icao = np.concatenate([m.fields().icao for m in got])
    assert icao.tolist() == np.concatenate([f.icao[:25], f.icao[10:20], f.icao[25:]]).tolist()
