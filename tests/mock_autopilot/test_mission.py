"""Missions on the mock as on ArduCopter 4.7 SITL (one probe script run against both, 2026-12-22;
docs/MOCK_AUTOPILOT.md "Missions"): the upload/download protocol, what a download returns, and AUTO
flying the mission a GCS uploaded."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as m

from mock_autopilot.codec import latlon_e7_to_ned, ned_to_latlon_e7

REL = m.MAV_FRAME_GLOBAL_RELATIVE_ALT


def _of(msgs, mtype: str) -> list:
    return [x for x in msgs if x.get_type() == mtype]


def _item(gcs, seq: int, command: int, lat: int = 0, lon: int = 0, alt: float = 0.0, frame: int = REL,
          params=(0, 0, 0, 0)) -> list:
    gcs.send(m.MAVLink_mission_item_int_message(1, 1, seq, frame, command, 0, 1, *params, lat, lon, alt, 0))
    return gcs.step(0.1)


def _upload(gcs, items) -> list:
    """A whole upload as a GCS does it: COUNT, then each item the vehicle asks for."""
    gcs.send(m.MAVLink_mission_count_message(1, 1, len(items) + 1, 0))
    got = gcs.step(0.1)
    assert [r.seq for r in _of(got, "MISSION_REQUEST")] == [0]  # asked with MISSION_REQUEST, not _INT
    got += _item(gcs, 0, 16, 0, 0, 0.0, m.MAV_FRAME_GLOBAL)
    for seq, it in enumerate(items, start=1):
        got += _item(gcs, seq, *it)
    return got


def _download(gcs) -> list:
    gcs.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    count = _of(gcs.step(0.1), "MISSION_COUNT")[-1].count
    items = []
    for seq in range(count):
        gcs.send(m.MAVLink_mission_request_int_message(1, 1, seq, 0))
        items += _of(gcs.step(0.1), "MISSION_ITEM_INT")
    return items


def _mission(gcs, wp_north_m: float = 30.0):
    lat, lon = ned_to_latlon_e7(gcs.fleet.origin, wp_north_m, 0.0)
    lat2, lon2 = ned_to_latlon_e7(gcs.fleet.origin, wp_north_m, 30.0)
    return [(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 10.0),
            (m.MAV_CMD_NAV_WAYPOINT, lat, lon, 10.0),
            (m.MAV_CMD_NAV_WAYPOINT, lat2, lon2, 15.377, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, (2.7, 1.5, 0, 0)),
            (m.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 0.0, m.MAV_FRAME_MISSION, (1, 3, -1, 0)),
            (m.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0.0, m.MAV_FRAME_MISSION)]


def test_upload_then_download_returns_what_ap_mission_stores(gcs):
    gcs.step(2.5)
    gcs.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    assert _of(gcs.step(0.1), "MISSION_COUNT")[-1].count == 0  # empty at boot
    got = _upload(gcs, _mission(gcs))
    acks = _of(got, "MISSION_ACK")
    assert [a.type for a in acks] == [m.MAV_MISSION_ACCEPTED] and "Flight plan received" in gcs.texts(got)
    items = _download(gcs)
    assert [i.seq for i in items] == list(range(6))
    home, wp3, speed, rtl = items[0], items[3], items[4], items[5]
    assert home.command == 16 and home.frame == m.MAV_FRAME_GLOBAL and home.z > 500  # home, AMSL
    # the altitude went through int32 cm, the frame to its non-INT form, and only the hold time survives
    assert wp3.frame == REL and abs(wp3.z - 15.37) < 1e-4 and (wp3.param1, wp3.param2) == (2.0, 0.0)
    assert (speed.frame, speed.param1, speed.param2, speed.param3) == (0, 1.0, 3.0, -1.0)
    assert (rtl.frame, rtl.x, rtl.y, rtl.z) == (0, 0, 0, 0.0)
    gcs.send(m.MAVLink_mission_request_int_message(1, 1, 6, 0))
    got = gcs.step(0.1)
    assert _of(got, "MISSION_COUNT")[-1].count == 6 and _of(got, "MISSION_ACK")[-1].type == \
        m.MAV_MISSION_INVALID_SEQUENCE
    gcs.send(m.MAVLink_mission_request_message(1, 1, 2, 0))  # the deprecated request: MISSION_ITEM, degrees
    got = gcs.step(0.1)
    assert abs(_of(got, "MISSION_ITEM")[-1].x - items[2].x * 1e-7) < 1e-5
    assert "got MISSION_REQUEST; use MISSION_REQUEST_INT!" in gcs.texts(got)
    gcs.set_interval(m.MAVLINK_MSG_ID_MISSION_CURRENT, 2)
    current = [x for x in gcs.step(1.5) if x.get_type() == "MISSION_CURRENT"]
    assert current and current[-1].total == 5 and current[-1].mission_state == m.MISSION_STATE_NOT_STARTED


def test_upload_refusals_timeouts_and_clear(gcs):
    gcs.step(2.5)
    _upload(gcs, _mission(gcs))
    gcs.send(m.MAVLink_mission_count_message(1, 1, 3, 0))  # truncates to 3 at once
    gcs.step(0.1)
    got = _item(gcs, 1, 16)  # out of sequence (0 was asked): refused, the upload goes on
    assert _of(got, "MISSION_ACK")[-1].type == m.MAV_MISSION_INVALID_SEQUENCE
    gcs.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    assert _of(gcs.step(0.1), "MISSION_ACK")[-1].type == m.MAV_MISSION_DENIED  # no download meanwhile
    got = gcs.step(9.0)
    assert len(_of(got, "MISSION_REQUEST")) >= 7  # asked again every second
    assert _of(got, "MISSION_ACK")[-1].type == m.MAV_MISSION_OPERATION_CANCELLED
    assert "Mission upload timeout" in gcs.texts(got)
    gcs.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    assert _of(gcs.step(0.1), "MISSION_COUNT")[-1].count == 3
    gcs.send(m.MAVLink_mission_count_message(1, 1, 2, 0))
    gcs.step(0.1)
    _item(gcs, 0, 16, frame=m.MAV_FRAME_GLOBAL)
    assert _of(_item(gcs, 1, 31000), "MISSION_ACK")[-1].type == m.MAV_MISSION_UNSUPPORTED
    gcs.send(m.MAVLink_mission_count_message(1, 1, 2, 0))
    gcs.step(0.1)
    _item(gcs, 0, 16, frame=m.MAV_FRAME_GLOBAL)
    assert _of(_item(gcs, 1, 16, 950_000_000, 0, 10.0), "MISSION_ACK")[-1].type == m.MAV_MISSION_INVALID_PARAM5_X
    gcs.send(m.MAVLink_mission_count_message(1, 1, 5000, 0))
    got = gcs.step(0.1)
    assert _of(got, "MISSION_ACK")[-1].type == m.MAV_MISSION_NO_SPACE
    assert "Only 650 items are supported" in gcs.texts(got)
    gcs.send(m.MAVLink_mission_clear_all_message(1, 1, 0))
    assert _of(gcs.step(0.1), "MISSION_ACK")[-1].type == m.MAV_MISSION_ACCEPTED
    gcs.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    assert _of(gcs.step(0.1), "MISSION_COUNT")[-1].count == 0


def test_set_current_answers_valid_indexes_only(gcs):
    gcs.step(2.5)
    _upload(gcs, _mission(gcs))
    gcs.send(m.MAVLink_mission_set_current_message(1, 1, 3))
    assert [x.seq for x in _of(gcs.step(0.1), "MISSION_CURRENT")][:1] == [3]
    gcs.send(m.MAVLink_mission_set_current_message(1, 1, 9))
    assert not [x for x in _of(gcs.step(0.05, dt=0.05), "MISSION_CURRENT") if x.seq == 9]
    assert gcs.command(m.MAV_CMD_DO_SET_MISSION_CURRENT, 1).result == m.MAV_RESULT_ACCEPTED
    assert gcs.command(m.MAV_CMD_DO_SET_MISSION_CURRENT, 9).result == m.MAV_RESULT_DENIED


def test_auto_flies_the_uploaded_mission_after_mission_start(gcs):
    gcs.step(2.5)
    gcs.set_interval(m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 5)
    _upload(gcs, _mission(gcs))
    assert gcs.command(176, 1, 3).result == 0          # AUTO disarmed: allowed, the mission starts
    assert gcs.command(400, 1).result == 4             # but not armable there
    assert "Arm: AUTO mode not armable" in gcs.texts()
    assert gcs.command(176, 1, 4).result == 0 and gcs.command(400, 1).result == 0
    assert gcs.command(176, 1, 3).result == 0          # armed on the ground, takeoff first: allowed
    assert "Mission: 1 Takeoff" in gcs.texts()
    gcs.step(3.0)
    assert gcs.last("GLOBAL_POSITION_INT").relative_alt < 300  # waits for auto_armed on the ground
    assert gcs.command(m.MAV_CMD_MISSION_START, 0, 0).result == 0
    got = gcs.step(60.0)
    texts = gcs.texts(got)
    for t in ("Mission: 2 WP", "Reached command #2", "Mission: 3 WP", "Reached command #3",
              "Mission: 4 ChangeSpeed", "Mission: 5 RTL"):
        assert t in texts, (t, texts)
    # the waypoint and its DO command complete in one tick: one MISSION_ITEM_REACHED, the DO's index
    assert [x.seq for x in _of(got, "MISSION_ITEM_REACHED")][:3] == [1, 2, 4]
    # deferred messages go before the text queue: REACHED 2, then "Reached command #2" (measured)
    order = [("R", x.seq) if x.get_type() == "MISSION_ITEM_REACHED" else x.text for x in got
             if x.get_type() in ("MISSION_ITEM_REACHED", "STATUSTEXT")]
    assert order.index(("R", 2)) < order.index("Reached command #2") < order.index("Mission: 3 WP")
    gcs.set_interval(m.MAVLINK_MSG_ID_MISSION_CURRENT, 2)
    got = gcs.step(40.0)
    assert not gcs.last("HEARTBEAT").base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED  # RTL landed and disarmed
    done = gcs.last("MISSION_CURRENT")
    assert (done.seq, done.mission_state) == (0, m.MISSION_STATE_COMPLETE)
    hit = [t for t in gcs.texts(got) if t.startswith("SIM Hit ground at ")]
    assert len(hit) == 1 and 0.3 < float(hit[0].split()[4]) < 0.7, hit  # SITL: "... at 0.499187 m/s"
    p = gcs.last("GLOBAL_POSITION_INT")
    north, east = latlon_e7_to_ned(gcs.fleet.origin, p.lat, p.lon)
    assert abs(north) < 1.0 and abs(east) < 1.0 and p.relative_alt < 300


def test_auto_refuses_to_engage_armed_on_the_ground_without_a_takeoff(gcs):
    gcs.step(2.5)
    lat, lon = ned_to_latlon_e7(gcs.fleet.origin, 20.0, 0.0)
    _upload(gcs, [(m.MAV_CMD_NAV_WAYPOINT, lat, lon, 10.0)])
    assert gcs.command(176, 1, 4).result == 0 and gcs.command(400, 1).result == 0
    assert gcs.command(176, 1, 3).result == 4
    texts = gcs.texts()
    assert "Auto: Missing Takeoff Cmd" in texts and "Mode change to AUTO failed: init failed" in texts


def test_hostile_mission_traffic_never_breaks_the_vehicle(gcs):
    """Seeded random mission messages (counts, items out of order, NaN/huge values, unknown
    commands and frames, set-current anywhere, AUTO and MISSION_START in between): no handler error,
    a finite state, and the vehicle still answers a download."""
    import random

    rng = random.Random(8)
    gcs.step(2.5)
    nasty = [0.0, -1.0, 1e38, -1e38, float("nan"), float("inf"), 3.0, 65535.0]
    for _ in range(400):
        k = rng.randrange(9)
        if k == 0:
            gcs.send(m.MAVLink_mission_count_message(1, 1, rng.choice([0, 1, 2, 5, 651, 65535]), rng.choice([0, 0, 1, 2, 255])))
        elif k in (1, 2, 3):
            cmd = rng.choice([16, 17, 19, 20, 21, 22, 177, 178, 112, 31000, 0, 1, 65535])
            gcs.send(m.MAVLink_mission_item_int_message(
                1, 1, rng.randrange(8), rng.choice([0, 2, 3, 5, 6, 10, 11, 1, 99]), cmd, rng.choice([0, 1, 2, 3]), 1,
                *(rng.choice(nasty) for _ in range(4)), rng.randint(-2**31, 2**31 - 1), rng.randint(-2**31, 2**31 - 1),
                rng.choice(nasty), rng.choice([0, 0, 1])))
        elif k == 4:
            gcs.send(m.MAVLink_mission_item_message(1, 1, rng.randrange(8), 3, rng.choice([16, 177, 22]), 0, 1,
                                                    *(rng.choice(nasty) for _ in range(7)), 0))
        elif k == 5:
            gcs.send(m.MAVLink_mission_request_int_message(1, 1, rng.randrange(10), rng.choice([0, 1])))
        elif k == 6:
            gcs.send(m.MAVLink_mission_set_current_message(1, 1, rng.randrange(12)))
        elif k == 7:
            gcs.send(m.MAVLink_command_long_message(1, 1, rng.choice([224, 300, 176, 400]), 0,
                                                    *(rng.choice(nasty + [1.0, 3.0, 4.0]) for _ in range(7))))
        else:
            gcs.send(m.MAVLink_mission_clear_all_message(1, 1, rng.choice([0, 255])))
        gcs.step(0.1)
    v = gcs.fleet.vehicles[0]
    assert v.handler_errors == 0
    assert all(map(lambda x: x == x and abs(x) < 1e6, gcs.fleet.state.position_ned_m[0].tolist()))
    gcs.step(10.0)  # an upload left open times out
    gcs.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    assert _of(gcs.step(0.2), "MISSION_COUNT")


def test_clearing_the_mission_forgets_its_current_command(gcs):
    """After MISSION_CLEAR_ALL ArduCopter reports MISSION_CURRENT seq 0, total 0, NO_MISSION (measured),
    whatever command was current."""
    gcs.step(2.5)
    _upload(gcs, _mission(gcs))
    gcs.send(m.MAVLink_mission_set_current_message(1, 1, 3))
    gcs.step(0.1)
    gcs.send(m.MAVLink_mission_clear_all_message(1, 1, 0))
    gcs.step(0.1)
    gcs.set_interval(m.MAVLINK_MSG_ID_MISSION_CURRENT, 2)
    gcs.step(1.0)
    now = gcs.last("MISSION_CURRENT")
    assert (now.seq, now.total, now.mission_state) == (0, 0, m.MISSION_STATE_NO_MISSION)
