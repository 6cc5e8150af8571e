"""MAVLink 2 signing (GCS_Signing.cpp rules): once a key is set, unsigned, wrong-key and
replayed frames have no effect on SERIAL1/2; SERIAL0 accepts unsigned by design."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from mock_autopilot import CopterMode, MockFleet
from tests.mock_autopilot.conftest import Gcs, airborne

KEY = bytes(range(1, 33))
WRONG = bytes(range(101, 133))


def _now_ts() -> int:
    """MAVLink signing timestamp now: 10 us units since 2015-01-01."""
    return int((time.time() - 1420070400) * 1e5)


def _sign(g: Gcs, key: bytes, link_id: int = 7) -> None:
    s = g.mav.signing
    s.secret_key, s.link_id, s.sign_outgoing = key, link_id, True
    s.timestamp = max(s.timestamp, _now_ts())
    g.parser.signing.secret_key = key        # the GCS checks what the vehicle signs


def _setup(g: Gcs, key: bytes = KEY, ts: int | None = None) -> None:
    g.send(m.MAVLink_setup_signing_message(g.target, 1, list(key), _now_ts() if ts is None else ts))
    g.step(0.1)


def _raw(g: Gcs, msg) -> bytes:
    return msg.pack(g.mav)


def _mode(g: Gcs) -> int:
    return g.fleet.vehicles[0].mode


@pytest.fixture
def linked(fleet):
    """SERIAL1 GCS that set up signing (and signs), plus an unsigned GCS on SERIAL1."""
    signed = Gcs(fleet, serial=1)
    signed.step(2.5)
    _setup(signed)
    _sign(signed, KEY)
    rogue = Gcs(fleet, serial=1, sysid=255, compid=191)
    rogue.heartbeats = False
    yield signed, rogue
    signed.close()
    rogue.close()


def test_signed_link_obeys_only_signed_frames(linked):
    signed, rogue = linked
    assert signed.command(176, 1, CopterMode.GUIDED).result == 0
    assert _mode(signed) == CopterMode.GUIDED
    rogue.pump()                                            # (it hears the channel too)
    # Unsigned DO_SET_MODE and ARM: no effect, no ACK.
    rogue.send(m.MAVLink_command_long_message(1, 1, 176, 0, 1, CopterMode.LOITER, 0, 0, 0, 0, 0))
    rogue.send(m.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    got = rogue.step(0.5)
    assert not [x for x in got if x.get_type() == "COMMAND_ACK"]
    assert _mode(signed) == CopterMode.GUIDED and not signed.fleet.vehicles[0].armed
    # Wrong key: no effect either.
    _sign(rogue, WRONG)
    rogue.send(m.MAVLink_command_long_message(1, 1, 176, 0, 1, CopterMode.LOITER, 0, 0, 0, 0, 0))
    rogue.send(m.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    rogue.step(0.5)
    assert _mode(signed) == CopterMode.GUIDED and not signed.fleet.vehicles[0].armed
    # Replay: a correctly signed frame sent again (same timestamp) is old.
    frame = _raw(signed, m.MAVLink_command_long_message(1, 1, 176, 0, 1, CopterMode.LOITER,
                                                        0, 0, 0, 0, 0))
    signed.send_raw(frame)
    signed.step(0.2)
    assert _mode(signed) == CopterMode.LOITER
    assert signed.command(176, 1, CopterMode.GUIDED).result == 0
    rogue.send_raw(frame)                                   # replayed, other connection
    rogue.step(0.5)
    assert _mode(signed) == CopterMode.GUIDED
    # What the vehicle sends is signed (the GCS parser has the key and no unsigned callback).
    assert signed.parser.signing.goodsig_count > 0 and signed.parser.signing.badsig_count == 0


def test_setpoints_need_a_signature_on_a_signed_link(linked):
    signed, rogue = linked
    airborne(signed)
    lp0 = signed.last("LOCAL_POSITION_NED")
    for key in (None, WRONG):
        if key is not None:
            _sign(rogue, key)
        for _ in range(20):
            rogue.velocity(3.0, 0.0, 0.0)
            signed.step(0.1)
    replay = _raw(signed, m.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, 1, 3527, 0, 0, 0, 3.0, 0, 0, 0, 0, 0, 0, 0))
    assert signed.last("LOCAL_POSITION_NED").x == pytest.approx(lp0.x, abs=0.05)  # no effect
    signed.send_raw(replay)
    signed.step(1.5)
    moved = signed.last("LOCAL_POSITION_NED")
    assert math.hypot(moved.x - lp0.x, moved.y - lp0.y) > 0.05   # the signed one flew
    signed.velocity(0.0, 0.0, 0.0)
    signed.step(6.0)
    still = signed.last("LOCAL_POSITION_NED")
    for _ in range(20):
        rogue.send_raw(replay)                               # replayed: old timestamp
        signed.step(0.1)
    assert abs(signed.last("LOCAL_POSITION_NED").vx) < 0.1
    assert math.hypot(signed.last("LOCAL_POSITION_NED").x - still.x,
                      signed.last("LOCAL_POSITION_NED").y - still.y) < 0.3


def test_serial0_accepts_unsigned_by_design(fleet):
    s1 = Gcs(fleet, serial=1)
    s1.step(2.5)
    _setup(s1)
    plain = Gcs(fleet, serial=0)
    assert plain.command(176, 1, CopterMode.LOITER).result == 0   # unsigned on SERIAL0
    assert fleet.vehicles[0].mode == CopterMode.LOITER
    s1.close()
    plain.close()


def test_setup_signing_refused_while_armed(gcs):
    gcs.step(2.5)
    gcs.command(176, 1, CopterMode.GUIDED)
    assert gcs.command(400, 1).result == 0
    _setup(gcs)
    st = [x for x in gcs.msgs if x.get_type() == "STATUSTEXT"
          and x.text == "ERROR: Won't setup signing when armed"]
    assert st and st[0].severity == m.MAV_SEVERITY_WARNING
    assert not gcs.fleet.vehicles[0].signing.enabled
    other = Gcs(gcs.fleet, serial=1)
    assert other.command(176, 1, CopterMode.LOITER).result == 0   # still unsigned-friendly
    other.close()


def test_all_zero_key_turns_signing_off(linked):
    signed, rogue = linked
    _setup(signed, bytes(32), 0)
    assert rogue.command(176, 1, CopterMode.LOITER).result == 0


def test_key_kept_across_restarts_with_its_parameters(tmp_path):
    path = str(tmp_path / "mock.parm")
    f = MockFleet(1, base_port=0, lockstep=True, params_file=path)
    f.start()
    g = Gcs(f, serial=1)
    g.step(2.5)
    _setup(g)
    g.close()
    f.close()
    f2 = MockFleet(1, base_port=0, lockstep=True, params_file=path)
    f2.start()
    try:
        assert f2.vehicles[0].signing.enabled
        rogue = Gcs(f2, serial=1)
        rogue.pump()
        rogue.send(m.MAVLink_command_long_message(1, 1, 176, 0, 1, CopterMode.LOITER,
                                                  0, 0, 0, 0, 0))
        got = rogue.step(2.5)
        assert not [x for x in got if x.get_type() == "COMMAND_ACK"]
        assert f2.vehicles[0].mode == CopterMode.STABILIZE
        ok = Gcs(f2, serial=1, compid=192)
        _sign(ok, KEY)
        assert ok.command(176, 1, CopterMode.LOITER).result == 0
        rogue.close()
        ok.close()
    finally:
        f2.close()
    # a secret: readable by its owner only (it was 0666 less the umask: 0644, for any local user to read)
    assert (tmp_path / "mock.parm.key").stat().st_mode & 0o777 == 0o600


def test_key_file_that_is_not_a_key_is_refused(tmp_path):
    path = tmp_path / "mock.parm"
    (tmp_path / "mock.parm.key").write_text("name: scenario\n")
    from mock_autopilot.fleet import FleetError
    with pytest.raises(FleetError):
        MockFleet(1, base_port=0, lockstep=True, params_file=str(path))
    assert (tmp_path / "mock.parm.key").read_text() == "name: scenario\n"
