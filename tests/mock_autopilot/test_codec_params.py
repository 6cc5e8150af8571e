"""Codec conversions and the parameter store (no sockets)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mock_autopilot import codec, geodesy
from mock_autopilot.params import SPECS, ParamError, ParamStore, load_file

ORIGIN = geodesy.GeoOrigin(-35.363261, 149.165230, 584.0)


@pytest.mark.parametrize("n,e", [(0.0, 0.0), (100.0, -250.0), (-1234.5, 987.6)])
def test_latlon_round_trip(n, e):
    lat, lon = codec.ned_to_latlon_e7(ORIGIN, n, e)
    n2, e2 = codec.latlon_e7_to_ned(ORIGIN, lat, lon)
    assert (n2, e2) == pytest.approx((n, e), abs=0.02)


def test_global_position_int_units():
    p = codec.Packer(3)
    frame = p.global_position_int(1234, ORIGIN, np.array([10.0, 0.0, -20.0]),
                                  np.array([1.5, -2.0, 0.25]), 584.0, math.pi / 2)
    (msg,) = codec.parse(codec.new_parser(), frame)
    assert msg.get_srcSystem() == 3
    assert msg.relative_alt == 20000 and msg.alt == 604000
    assert (msg.vx, msg.vy, msg.vz) == (150, -200, 25) and msg.hdg == 9000
    assert msg.lat == pytest.approx(-353632610 + 10 / geodesy.LATLON_TO_M, abs=1)


def test_parse_drops_junk_and_bad_crc():
    p = codec.Packer(1)
    good = p.heartbeat(81, 0, 3)
    bad = bytearray(good)
    bad[-1] ^= 0xFF
    msgs = codec.parse(codec.new_parser(), b"\x00\x13junk" + bytes(bad) + good)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"]


def test_long_statustext_is_chunked():
    frames = codec.Packer(1).statustext(4, "x" * 120)
    msgs = codec.parse(codec.new_parser(), frames)
    assert [m.chunk_seq for m in msgs] == [0, 1, 2] and len({m.id for m in msgs}) == 1


def test_param_store_types_and_file(tmp_path):
    store = ParamStore(path=str(tmp_path / "p.parm"))
    assert len(store) == len(SPECS)
    assert store.set("DISARM_DELAY", 7.6) == 8.0           # AP_Int8 rounds
    assert store.set("GUID_TIMEOUT", 1.25) == 1.25
    with pytest.raises(ParamError):
        store.set("NOPE", 1)
    with pytest.raises(ValueError):
        store.set("GUID_TIMEOUT", math.nan)
    loaded = load_file(str(tmp_path / "p.parm"))
    assert loaded["DISARM_DELAY"] == 8.0 and loaded["GUID_TIMEOUT"] == 1.25
    assert all(len(s.name) <= 16 for s in SPECS)


def test_fleet_places_vehicles_at_their_start_offsets_and_refuses_bad_ones():
    import numpy as np
    import pytest

    from mock_autopilot.fleet import FleetError, MockFleet

    fleet = MockFleet(2, base_port=0, lockstep=True, start_ned_m=[[350.0, 650.0, 0.0], [10.0, -5.0, 0.0]])
    np.testing.assert_array_equal(fleet.state.position_ned_m, [[350.0, 650.0, 0.0], [10.0, -5.0, 0.0]])
    with pytest.raises(FleetError, match="start_ned_m"):
        MockFleet(1, base_port=0, lockstep=True, start_ned_m=[[0.0, float("nan"), 0.0]])
