"""Transport-free codec: unit conversions, wire rounding, robustness (no sockets)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bridge.models import wire
from bridge.sitl.mavlink import codec, framing
from bridge.sitl.mavlink.tlog import TlogWriter, read_tlog
from mock_autopilot.geodesy import GeoOrigin

ORIGIN = GeoOrigin()


def test_degE7_roundtrip_within_a_centimetre():
    xy = np.array([[0.0, 0.0], [1000.0, 1000.0], [123.456, 789.012]])
    lat, lon = wire.field_to_degE7(xy, ORIGIN)
    back = wire.degE7_to_field(lat, lon, ORIGIN)
    assert np.all(np.abs(back - xy) < 0.012)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1000), st.floats(0, 1000), st.floats(-5, 5), st.floats(-5, 5)),
                min_size=1, max_size=20))
def test_adsb_over_stock_pymavlink_equals_ground_wire(rows):
    a = np.array(rows, dtype=float)
    ids = np.arange(len(rows)) + 300  # past 255
    enc = framing.new_encoder(codec.GROUND_STATION_SYSID, 1)
    f = wire.ground_to_adsb(ids, a[:, :2], a[:, 2:], ORIGIN)
    data = b"".join(framing.pack(enc, codec.adsb_message(f, k)) for k in range(len(rows)))
    msgs = codec.Decoder().feed(data)
    assert [m.get_type() for m in msgs] == ["ADSB_VEHICLE"] * len(rows)
    got = wire.adsb_to_ground(codec.adsb_fields_from_messages(msgs), ORIGIN)
    want = wire.ground_wire(ids, a[:, :2], a[:, 2:], ORIGIN)
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)
    assert np.all(np.abs(want[1] - a[:, :2]) < 0.012)
    assert np.all(np.abs(want[2] - a[:, 2:]) < 0.02)


def test_setpoint_is_velocity_only_local_ned():
    enc = framing.new_encoder(codec.PLANNER_SYSID, codec.PLANNER_COMPID)
    frame = framing.pack(enc, codec.velocity_setpoint(1234, 1, [1.5, -2.25, 0.0]))
    (m,) = codec.Decoder().feed(frame)
    assert m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert m.type_mask == 3527 and m.coordinate_frame == 1
    assert (m.vx, m.vy, m.vz) == (1.5, -2.25, 0.0)


def test_decoder_drops_garbage_and_nan_fields():
    enc = framing.new_encoder(1, 1)
    good = framing.pack(enc, codec.broadcast_messages(5, [1.0, 2.0], [0.1, 0.2], 10.0, 7)[0])
    nan = framing.pack(enc, codec.broadcast_messages(6, [math.nan, 2.0], [0.1, 0.2], 10.0, 7)[0])
    corrupt = bytearray(good)
    corrupt[12] ^= 0xFF
    dec = codec.Decoder()
    msgs = dec.feed(b"\x00\xffjunk" + bytes(corrupt) + nan + good + b"\xfd\x01")
    assert [m.time_boot_ms for m in msgs] == [5]
    assert dec.dropped >= 2


def test_tlog_readable_by_pymavlink(tmp_path):
    from pymavlink import mavutil

    enc = framing.new_encoder(codec.PLANNER_SYSID, codec.PLANNER_COMPID)
    w = TlogWriter(tmp_path / "uav0.tlog", epoch_us=1_700_000_000_000_000)
    for k in range(5):
        w.write(framing.pack(enc, codec.velocity_setpoint(k, 1, [1.0, 0.0, 0.0])), k * 0.5)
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
    f = wire.ground_to_adsb(ids, rng.uniform(0, 1000, (6, 2)), rng.normal(0, 1, (6, 2)), ORIGIN)
    f = wire.AdsbFields(*(np.asarray(getattr(f, k)) for k in f.__dataclass_fields__))
    f.hor_velocity_cm_s[0] = 0  # a payload ending in zeros is truncated alike
    a, b = framing.new_encoder(250, 1), framing.new_encoder(250, 1)
    a.seq = b.seq = 254  # wraps
    fast = framing.pack_adsb_frames(a, f)
    ref = [framing.pack(b, codec.adsb_message(f, k)) for k in range(6)]
    assert fast == ref and a.seq == b.seq == 4
    assert [m.ICAO_address for m in codec.Decoder().feed(b"".join(fast))] == ids.tolist()


def _mixed_stream(rng, n=400, garbage=False):
    """Frames of the kinds the links carry (ADSB in bulk, truncated and not), v1 and v2, NaN, garbage, bad CRC."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    enc = framing.new_encoder(codec.GROUND_STATION_SYSID, 1)
    other = framing.new_encoder(3, 1)
    v1 = mavlink.MAVLink(framing._Sink(), srcSystem=7, srcComponent=1)  # noqa: SLF001
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    chunks = []
    for _ in range(n):
        k = rng.integers(0, 10)
        if k < 5:
            f = wire.AdsbFields(*(rng.integers(lo, hi, 3) for lo, hi in (
                (0, 2**32), (-2**31, 2**31), (-2**31, 2**31), (-2**31, 2**31), (0, 36000), (0, 65536), (-2**15, 2**15))))
            if rng.random() < 0.3:  # zero trailing fields: pymavlink truncates the payload
                f = wire.AdsbFields(f.icao * 0, f.lat, f.lon * 0, f.altitude_mm * 0, f.heading_cdeg * 0,
                                    f.hor_velocity_cm_s * 0, f.ver_velocity_cm_s * 0)
            frames = ([framing.pack(enc, codec.adsb_message(f, j)) for j in range(3)] if rng.random() < 0.5
                      else framing.pack_adsb_frames(enc, f))
            chunks += frames
        elif k == 5:
            chunks.append(framing.pack(other, mavlink.MAVLink_local_position_ned_message(
                int(rng.integers(0, 1000)), *(rng.normal(size=6).tolist()))))
        elif k == 6:
            chunks.append(framing.pack(enc, codec.marker_message(int(rng.integers(0, 10**6)))))
            chunks.append(framing.pack(other, codec.sync_message("tick", int(rng.integers(-5, 5)), 17)))
        elif k == 7:
            chunks.append(framing.pack(other, mavlink.MAVLink_local_position_ned_message(1, float("nan"), 0, 0, 0, 0, 0)))
            chunks.append(framing.pack(other, mavlink.MAVLink_statustext_message(4, b"hello")))
        elif k == 8:
            chunks.append(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(v1))
            chunks.append(framing.pack(other, mavlink.MAVLink_heartbeat_message(
                2, 3, int(rng.integers(0, 256)), int(rng.integers(0, 2**32)), 4, 3)))
            u32, u16 = (int(rng.integers(0, 2**32)) for _ in range(3)), (int(rng.integers(0, 2**16)) for _ in range(6))
            chunks.append(framing.pack(other, mavlink.MAVLink_sys_status_message(
                *u32, int(rng.integers(0, 1000)), int(rng.integers(0, 2**16)), int(rng.integers(-1, 2**15)),
                int(rng.integers(-1, 101)), *u16)))
            if garbage:
                chunks.append(bytes(rng.integers(0, 256, int(rng.integers(1, 30))).astype(np.uint8)))
        else:
            bad = bytearray(framing.pack(enc, codec.adsb_message(wire.AdsbFields(*(np.array([5])
                                                                                 for _ in range(7))), 0)))
            bad[-1] ^= 0x55  # CRC broken
            chunks.append(bytes(bad))
    return b"".join(chunks)


def _flatten(msgs):
    """Decoded messages as comparable tuples; ADSB rows expanded (batches -> rows)."""
    out = []
    for m in msgs:
        if m.get_type() == "ADSB_BATCH":
            f = m.fields()
            out += [("ADSB_VEHICLE", m.get_srcSystem(), *(int(getattr(f, k)[j]) for k in f.__dataclass_fields__))
                    for j in range(len(m))]
        elif m.get_type() == "ADSB_VEHICLE":
            f = codec.adsb_fields_from_messages([m])
            out.append(("ADSB_VEHICLE", m.get_srcSystem(), *(int(getattr(f, k)[0]) for k in f.__dataclass_fields__)))
        else:
            out.append((m.get_type(), m.get_srcSystem(), str(m.to_dict())))
    return out


def _feed_in_pieces(dec, data, rng):
    got, i = [], 0
    while i < len(data):  # arbitrary read boundaries, as TCP delivers them
        j = i + int(rng.integers(1, 700))
        got += dec.feed(data[i:j])
        i = j
    return got


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_decoder_equals_stock_pymavlink_field_by_field(seed):
    """Every kind of frame the links carry, v1 and v2, truncated ADSB, NaN fields, broken CRCs."""
    rng = np.random.default_rng(seed)
    data = _mixed_stream(rng)
    ref = codec.Decoder().feed(data)  # stock pymavlink parse_buffer
    fast = codec.FastDecoder()
    got = _feed_in_pieces(fast, data, rng)
    assert _flatten(got) == _flatten(ref)
    assert sum(m.get_type() == "ADSB_BATCH" for m in got) > 50 and fast.dropped > 0
    # the frames kept for the tlog are the exact bytes on the wire
    frames = [f for m in got if m.get_type() == "ADSB_BATCH" for f in m.frames]
    assert all(codec.Decoder().feed(f)[0].get_type() == "ADSB_VEHICLE" for f in frames[:50])


@pytest.mark.parametrize("seed", [3, 4])
def test_fast_decoder_after_garbage_keeps_at_least_what_pymavlink_keeps(seed):
    """Random bytes between frames: both resync; pymavlink sometimes loses a good frame to a fake
    header in the garbage (or yields an UNKNOWN_* message), the fast decoder keeps every good frame."""
    rng = np.random.default_rng(seed)
    data = _mixed_stream(rng, garbage=True)
    ref = [m for m in _flatten(codec.Decoder().feed(data)) if not m[0].startswith("UNKNOWN")]
    got = _flatten(_feed_in_pieces(codec.FastDecoder(), data, rng))
    it = iter(got)
    assert all(any(g == r for g in it) for r in ref)  # pymavlink's messages are an ordered subsequence of ours
    assert len(got) >= len(ref)


def test_print_homes_gives_each_start_corner_through_the_geodetic_origin(capsys):
    from pathlib import Path

    from bridge import cli
    from bridge.config import scenario_from_dict
    from bridge.run.geometry import autopilot_homes

    homes = autopilot_homes(scenario_from_dict({}))
    assert len(homes) == 4
    lat, lon, alt, yaw = map(float, homes[0].split(","))
    origin = GeoOrigin()
    back = wire.degE7_to_field(np.array([round(lat * 1e7)]), np.array([round(lon * 1e7)]), origin)
    np.testing.assert_allclose(np.reshape(back, 2), [350.0, 350.0], atol=0.02)  # degE7 is ~1.1 cm
    assert alt == origin.alt_m and yaw == 0.0
    scen = str(Path(__file__).resolve().parents[3] / "scenarios" / "paper_boids.yaml")
    assert cli.main(["run", scen, "--print-homes", "--set", "sitl.speedup=5"]) == 0
    out = [line for line in capsys.readouterr().out.splitlines() if not line.startswith("#")]
    assert len(out) == 4 and f"--home {homes[3]}" in out[3] and "-I 3 --sysid 4" in out[3]
    # runnable as printed: the speed-up the run expects and a defaults file that exists
    assert "--speedup 5 " in out[3] and " -w " in out[3]
    defaults = out[3].split("--defaults ")[1].split()[0]
    assert Path(defaults).is_file()
