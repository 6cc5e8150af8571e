"""Transport-free codec: unit conversions, wire rounding, robustness (no sockets)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bridge.sitl import codec
from bridge.sitl.tlog import TlogWriter, read_tlog

ORIGIN = codec.GeodeticOrigin()


def test_degE7_roundtrip_within_a_centimetre():
    xy = np.array([[0.0, 0.0], [1000.0, 1000.0], [123.456, 789.012]])
    lat, lon = codec.field_to_degE7(xy, ORIGIN)
    back = codec.degE7_to_field(lat, lon, ORIGIN)
    assert np.all(np.abs(back - xy) < 0.012)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1000), st.floats(0, 1000), st.floats(-5, 5), st.floats(-5, 5)),
                min_size=1, max_size=20))
def test_adsb_over_stock_pymavlink_equals_ground_wire(rows):
    a = np.array(rows, dtype=float)
    ids = np.arange(len(rows)) + 300  # past 255
    enc = codec.new_encoder(codec.GROUND_STATION_SYSID, 1)
    f = codec.ground_to_adsb(ids, a[:, :2], a[:, 2:], ORIGIN)
    data = b"".join(codec.pack(enc, codec.adsb_message(f, k)) for k in range(len(rows)))
    msgs = codec.Decoder().feed(data)
    assert [m.get_type() for m in msgs] == ["ADSB_VEHICLE"] * len(rows)
    got = codec.adsb_to_ground(codec.adsb_fields_from_messages(msgs), ORIGIN)
    want = codec.ground_wire(ids, a[:, :2], a[:, 2:], ORIGIN)
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)
    assert np.all(np.abs(want[1] - a[:, :2]) < 0.012)
    assert np.all(np.abs(want[2] - a[:, 2:]) < 0.02)


def test_setpoint_is_velocity_only_local_ned():
    enc = codec.new_encoder(codec.PLANNER_SYSID, codec.PLANNER_COMPID)
    frame = codec.pack(enc, codec.velocity_setpoint(1234, 1, [1.5, -2.25, 0.0]))
    (m,) = codec.Decoder().feed(frame)
    assert m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert m.type_mask == 3527 and m.coordinate_frame == 1
    assert (m.vx, m.vy, m.vz) == (1.5, -2.25, 0.0)


def test_decoder_drops_garbage_and_nan_fields():
    enc = codec.new_encoder(1, 1)
    good = codec.pack(enc, codec.broadcast_messages(5, [1.0, 2.0], [0.1, 0.2], 10.0, 7)[0])
    nan = codec.pack(enc, codec.broadcast_messages(6, [math.nan, 2.0], [0.1, 0.2], 10.0, 7)[0])
    corrupt = bytearray(good)
    corrupt[12] ^= 0xFF
    dec = codec.Decoder()
    msgs = dec.feed(b"\x00\xffjunk" + bytes(corrupt) + nan + good + b"\xfd\x01")
    assert [m.time_boot_ms for m in msgs] == [5]
    assert dec.dropped >= 2


def test_tlog_readable_by_pymavlink(tmp_path):
    from pymavlink import mavutil

    enc = codec.new_encoder(codec.PLANNER_SYSID, codec.PLANNER_COMPID)
    w = TlogWriter(tmp_path / "uav0.tlog", epoch_us=1_700_000_000_000_000)
    for k in range(5):
        w.write(codec.pack(enc, codec.velocity_setpoint(k, 1, [1.0, 0.0, 0.0])), k * 0.5)
    w.close()
    assert len(read_tlog(tmp_path / "uav0.tlog")) == 5
    log = mavutil.mavlink_connection(str(tmp_path / "uav0.tlog"))
    got = []
    while (m := log.recv_match()) is not None:
        got.append((m.get_type(), m.type_mask, round(m._timestamp - 1_700_000_000, 3)))
    assert got == [("SET_POSITION_TARGET_LOCAL_NED", 3527, k * 0.5) for k in range(5)]


def test_fast_adsb_packer_is_byte_identical_to_pymavlink():
    rng = np.random.default_rng(0)
    ids = np.array([0, 1, 255, 256, 70000, 4_000_000_000])
    f = codec.ground_to_adsb(ids, rng.uniform(0, 1000, (6, 2)), rng.normal(0, 1, (6, 2)), ORIGIN)
    f = codec.AdsbFields(*(np.asarray(getattr(f, k)) for k in f.__dataclass_fields__))
    f.hor_velocity_cm_s[0] = 0  # a payload ending in zeros is truncated alike
    a, b = codec.new_encoder(250, 1), codec.new_encoder(250, 1)
    a.seq = b.seq = 254  # wraps
    fast = codec.pack_adsb_frames(a, f)
    ref = [codec.pack(b, codec.adsb_message(f, k)) for k in range(6)]
    assert fast == ref and a.seq == b.seq == 4
    assert [m.ICAO_address for m in codec.Decoder().feed(b"".join(fast))] == ids.tolist()
