"""Property tests over every receive path (tests/fuzzing.py): random bytes, valid frames with any
field values (NaN, infinities, extremes), truncated and interleaved frames, MAVLink 1.

For each path: nothing raises, the mock's handlers report no error, no NaN gets past the bridge's
decoder, and the path still answers a valid client afterwards. Bounded (``max_examples``) so the
file runs in well under 30 s; benchmarks/fuzz_campaign.py is the million-frame version.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as m

from tests import fuzzing as F

_SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow],
                     database=None)
_FLOAT = st.one_of(st.sampled_from(F.WEIRD_FLOATS), st.floats(width=32, allow_nan=True, allow_infinity=True))
_DOUBLE = st.floats(allow_nan=True, allow_infinity=True)


def _value(code: str, n: int):
    if code == "s":
        return st.binary(max_size=n)
    if code == "f":
        return _FLOAT
    if code == "d":
        return _DOUBLE
    lo, hi = F._INT_RANGES[code]  # noqa: SLF001
    return st.one_of(st.sampled_from((lo, hi, 0, 1)), st.integers(lo, hi))


@st.composite
def valid_frame(draw, ids: tuple[int, ...], sysids: tuple[int, ...] = (77,)) -> bytes:
    """A frame with a good CRC whose fields take any value their types allow."""
    msg_id = draw(st.sampled_from(ids) if ids and draw(st.booleans()) else st.sampled_from(sorted(m.mavlink_map)))
    cls = m.mavlink_map[msg_id]
    vals = []
    for code, n in F.layout(cls):
        if code == "s":
            vals.append(draw(_value(code, n)))
        else:
            vals.extend(draw(st.lists(_value(code, 1), min_size=n, max_size=n)))
    body = F.payload(cls, vals)
    sysid = draw(st.sampled_from(sysids) | st.integers(0, 255))
    return F.v2_frame(msg_id, body, sysid, draw(st.integers(0, 255)), draw(st.integers(0, 255)), cls.crc_extra)


def hostile(ids: tuple[int, ...], sysids: tuple[int, ...] = (77,)):
    """One item of the mix: random bytes, a valid frame, a truncated one, one inside another, MAVLink 1."""
    v = valid_frame(ids, sysids)
    return st.one_of(
        st.binary(min_size=1, max_size=300),
        st.tuples(st.sampled_from([b"\xfd", b"\xfe"]), st.binary(max_size=290)).map(b"".join),
        v,
        st.tuples(v, st.floats(0.0, 1.0)).map(lambda a: a[0][:max(1, int(len(a[0]) * a[1]))]),
        st.tuples(v, v, st.floats(0.0, 1.0)).map(
            lambda a: a[0][:max(1, int(len(a[0]) * a[2]))] + a[1] + a[0][max(1, int(len(a[0]) * a[2])):]),
        st.tuples(st.sampled_from([i for i in ids if i < 256] or [0]), st.binary(min_size=255, max_size=255)).map(
            lambda a: F.v1_frame(a[0], a[1][:m.mavlink_map[a[0]].unpacker.size])),
    )


def _fuzz(target, *, answer_each: bool = False, settings_=_SETTINGS) -> None:
    items_st = hostile(target.msg_ids, target.sysids)
    if target.signers:  # a signed path: some items signed with the right key or a wrong one
        items_st = st.one_of(items_st, st.tuples(valid_frame(target.msg_ids, target.sysids),
                                                 st.sampled_from(target.signers)).map(lambda a: a[1].sign(a[0])))

    @settings_
    @given(st.lists(items_st, min_size=1, max_size=12))
    def prop(items):
        target.feed(b"".join(items))
        target.settle()
        if answer_each:
            assert target.answering()

    try:
        prop()
        assert target.answering()
    finally:
        target.close()


def test_generated_frames_are_well_formed():
    """The strategy really yields valid frames with hostile fields (else the properties prove little)."""
    rx = m.MAVLink(None)
    rx.robust_parsing = True
    seen: list = []

    @settings(max_examples=60, deadline=None, database=None, derandomize=True)
    @given(valid_frame((m.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,)))
    def prop(frame):
        msgs = [x for x in rx.parse_buffer(frame) or [] if x.get_type() != "BAD_DATA"]
        assert len(msgs) == 1
        seen.append(msgs[0])

    prop()

    def hostile_float(x) -> bool:
        return any(isinstance(v, float) and (not math.isfinite(v) or abs(v) > 1e30) for v in x.to_dict().values())

    assert any(x.get_type() == "SET_POSITION_TARGET_LOCAL_NED" for x in seen)
    assert sum(map(hostile_float, seen)) >= 5


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
def test_bridge_decoder_never_raises_nor_passes_nan_and_still_decodes(signed):
    _fuzz(F.DecoderTarget(signed=signed), answer_each=True)


def test_mock_vehicle_survives_and_still_answers():
    _fuzz(F.MockVehicleTarget())


def test_ground_station_survives_and_still_serves_planners():
    _fuzz(F.GroundStationTarget())


def test_radio_hub_survives_and_still_collects_broadcasts():
    _fuzz(F.RadioHubTarget())


def test_lockstep_port_survives_hostile_lines():
    target = F.LockstepPortTarget()

    @settings(max_examples=60, deadline=None, database=None)
    @given(st.lists(st.one_of(st.binary(max_size=200),
                              st.tuples(st.sampled_from(F.LockstepPortTarget.WORDS),
                                        st.lists(st.sampled_from(F.LockstepPortTarget.NUMBERS) | st.text(max_size=12),
                                                 max_size=3))
                              .map(lambda a: " ".join([a[0], *a[1]]).encode("utf-8", "replace"))),
                    min_size=1, max_size=20))
    def prop(lines):
        lines = [x.replace(b"\n", b" ") for x in lines]
        # 'quit' is a valid command that ends the loop: left out as the port reads a line (ASCII,
        # str.split: b"quit\x1c" is 'quit' too, which a bytes strip() missed once in CI)
        data = b"\n".join(x for x in lines if x.decode("ascii", "replace").lower().split() != ["quit"]) + b"\n"
        target.feed(data)

    try:
        prop()
        assert target.answering()
    finally:
        target.close()


# ---- what the fuzzers found, pinned -----------------------------------------------------------

def test_setup_signing_with_a_huge_timestamp_does_not_silence_the_mock():
    """initial_timestamp 2**64-1 overflowed pymavlink's packer: every link of the vehicle went silent."""
    t = F.MockVehicleTarget()
    try:
        frame = m.MAVLink_setup_signing_message(0, 0, list(range(32)), 2 ** 64 - 1).pack(m.MAVLink(None, 255, 190))
        t.feed(frame)
        t.settle()
        assert t.v.signing.enabled
        assert t.answering()
    finally:
        t.close()


def test_radio_hub_keeps_one_pending_half_per_sender():
    """LOCAL_POSITION_NED halves with ever-new times grew the hub's table without bound."""
    t = F.RadioHubTarget()
    mav = m.MAVLink(None, srcSystem=1, srcComponent=191)
    try:
        t.feed(b"".join(m.MAVLink_local_position_ned_message(i, 0, 0, 0, 0, 0, 0).pack(mav) for i in range(500)))
        assert t._wait_service(lambda: any(k[1] == 499 for k in t.srv._half))  # noqa: SLF001
        assert len(t.srv._half) == 1  # noqa: SLF001
        assert t.answering()
    finally:
        t.close()


def test_ground_station_bounds_a_planners_replies():
    from bridge.sitl.ground_station import MAX_REPLIES
    from bridge.sitl.mavlink import codec, framing

    t = F.GroundStationTarget()
    enc = framing.new_encoder(1, 191)
    try:
        n = MAX_REPLIES + 500
        t.fuzz_known.sendall(b"".join(framing.pack(enc, codec.sync_message("x", i, 0)) for i in range(n)))
        assert t._wait_service(lambda: t.srv.replies[0] and t.srv.replies[0][-1].value == n - 1)  # noqa: SLF001
        assert len(t.srv.replies[0]) == MAX_REPLIES and t.srv.replies[0][0].value == n - MAX_REPLIES
    finally:
        t.close()
