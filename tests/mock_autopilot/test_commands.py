"""Commands a ground station or a user's script sends in GUIDED, answered as ArduCopter 4.7 SITL
answered them (measured side by side on the real binary, docs/MOCK_AUTOPILOT.md "Commands")."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as m

from mock_autopilot.codec import latlon_e7_to_ned, ned_to_latlon_e7
from tests.mock_autopilot.conftest import airborne

REL_ALT_INT = m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
CHANGE_MODE = m.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE


def _reposition(gcs, north_m: float, east_m: float, alt_m: float, flags: int = CHANGE_MODE,
                frame: int = REL_ALT_INT, latlon=None):
    """MAV_CMD_DO_REPOSITION as COMMAND_INT (what MAVSDK's goto_location and QGC send); its ACK."""
    lat, lon = latlon if latlon is not None else ned_to_latlon_e7(gcs.fleet.origin, north_m, east_m)
    gcs.send(m.MAVLink_command_int_message(1, 1, frame, m.MAV_CMD_DO_REPOSITION, 0, 0, -1, flags, 0,
                                           math.nan, lat, lon, alt_m))
    acks = [x for x in gcs.step(0.02, dt=0.02) if x.get_type() == "COMMAND_ACK"]
    assert acks and acks[0].command == m.MAV_CMD_DO_REPOSITION
    return acks[0].result


def _where(gcs) -> tuple[float, float, float]:
    p = gcs.last("GLOBAL_POSITION_INT")
    north, east = latlon_e7_to_ned(gcs.fleet.origin, p.lat, p.lon)
    return north, east, p.relative_alt / 1000.0


def test_do_reposition_flies_there_in_guided_and_is_command_int_only(gcs):
    airborne(gcs)
    gcs.set_interval(m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 5)
    assert _reposition(gcs, 29.0, 0.0, 15.0) == m.MAV_RESULT_ACCEPTED
    gcs.step(25.0)
    north, east, alt = _where(gcs)
    assert abs(north - 29.0) < 0.5 and abs(east) < 0.5 and abs(alt - 15.0) < 0.3
    # over COMMAND_LONG ArduPilot has no frame for it: UNSUPPORTED
    assert gcs.command(m.MAV_CMD_DO_REPOSITION, -1, CHANGE_MODE, 0, math.nan, -35.36, 149.16, 12).result == \
        m.MAV_RESULT_UNSUPPORTED


def test_do_reposition_outside_guided_needs_the_change_mode_flag(gcs):
    airborne(gcs)
    gcs.set_interval(m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 5)
    assert gcs.command(176, 1, 5).result == 0  # LOITER
    assert _reposition(gcs, 0.0, 18.0, 12.0, flags=0) == m.MAV_RESULT_DENIED
    assert gcs.last("HEARTBEAT").custom_mode == 5
    assert _reposition(gcs, 0.0, 18.0, 12.0) == m.MAV_RESULT_ACCEPTED
    gcs.step(1.0)
    assert gcs.last("HEARTBEAT").custom_mode == 4  # GUIDED
    gcs.step(25.0)
    north, east, alt = _where(gcs)
    assert abs(north) < 0.5 and abs(east - 18.0) < 0.5 and abs(alt - 12.0) < 0.3


def test_do_reposition_refuses_what_location_sanitize_would_change(gcs):
    airborne(gcs)
    assert _reposition(gcs, 0, 0, 12.0, latlon=(0, 0)) == m.MAV_RESULT_DENIED       # lat = lon = 0
    assert _reposition(gcs, 10.0, 0.0, 0.0) == m.MAV_RESULT_DENIED                  # relative alt 0
    assert _reposition(gcs, 0, 0, 12.0, latlon=(91 * 10**7, 0)) == m.MAV_RESULT_DENIED
    assert _reposition(gcs, 10.0, 0.0, math.nan) == m.MAV_RESULT_DENIED
    assert _reposition(gcs, 10.0, 0.0, 12.0, frame=m.MAV_FRAME_LOCAL_NED) == m.MAV_RESULT_DENIED


def test_condition_yaw_turns_in_guided(gcs):
    airborne(gcs)
    gcs.set_interval(m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 5)
    assert gcs.command(m.MAV_CMD_CONDITION_YAW, 90, 0, 1, 0).result == m.MAV_RESULT_ACCEPTED
    gcs.step(6.0)
    assert abs(gcs.last("GLOBAL_POSITION_INT").hdg / 100.0 - 90.0) < 2.0
    assert gcs.command(m.MAV_CMD_CONDITION_YAW, 45, 0, -1, 1).result == m.MAV_RESULT_ACCEPTED  # 45 ccw
    gcs.step(6.0)
    assert abs(gcs.last("GLOBAL_POSITION_INT").hdg / 100.0 - 45.0) < 2.0
    for bad in ((400, 0, 1, 0), (90, 0, 1, 2), (math.nan, 0, 1, 0)):
        assert gcs.command(m.MAV_CMD_CONDITION_YAW, *bad).result == m.MAV_RESULT_FAILED


def test_request_message_roi_and_mission_start_answers(gcs):
    airborne(gcs)
    before = len(gcs.msgs)
    assert gcs.command(m.MAV_CMD_REQUEST_MESSAGE, 9999).result == m.MAV_RESULT_FAILED
    assert not gcs.texts(gcs.msgs[before:])  # no "No ap_message" text here (SET_MESSAGE_INTERVAL has one)
    assert gcs.command(m.MAV_CMD_DO_SET_ROI_NONE).result == m.MAV_RESULT_ACCEPTED
    assert gcs.command(m.MAV_CMD_MISSION_START, 1, 0).result == m.MAV_RESULT_DENIED
    before = len(gcs.msgs)
    assert gcs.command(m.MAV_CMD_MISSION_START, 0, 0).result == m.MAV_RESULT_FAILED  # no mission
    assert "Mode change to AUTO failed: init failed" in gcs.texts(gcs.msgs[before:])
    assert gcs.last("HEARTBEAT").custom_mode == 4


def test_loiter_follows_sitls_throttle_stick_down_and_lands(gcs):
    """SITL's throttle stick sits at its minimum (RC 3 = 1000): in LOITER ArduCopter 4.7 SITL
    descends at PILOT_SPEED_UP (2.5 m/s; PILOT_SPEED_DN 0), lands about 5 s after the switch from
    10 m and disarms DISARM_DELAY later (measured); a stick at mid (an RC override) holds."""
    airborne(gcs)
    gcs.set_interval(m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10)
    def mid_stick() -> None:
        gcs.send(m.MAVLink_rc_channels_override_message(1, 1, 0, 0, 1500, 0, 0, 0, 0, 0))

    mid_stick()
    assert gcs.command(176, 1, 5).result == 0  # LOITER, throttle at mid
    gcs.step(5.0, each=mid_stick)
    assert abs(_where(gcs)[2] - 10.0) < 0.3
    got = gcs.step(5.0)  # the override times out (RC_OVERRIDE_TIME 3 s): SITL's stick, at its minimum
    fast = max(x.vz for x in got if x.get_type() == "GLOBAL_POSITION_INT") / 100.0
    assert abs(fast - 2.5) < 0.15
    got = gcs.step(16.0)
    assert abs(_where(gcs)[2]) < 0.1
    assert "Disarming motors" in gcs.texts(got) and gcs.last("HEARTBEAT").custom_mode == 5


def _item(gcs, current: int, north_m: float, east_m: float, alt_m: float, command: int = 16,
          frame: int = REL_ALT_INT, as_float: bool = False) -> int:
    """A MISSION_ITEM(_INT) as DroneKit's simple_goto / MAVProxy's guided send it; its MISSION_ACK type."""
    lat, lon = ned_to_latlon_e7(gcs.fleet.origin, north_m, east_m)
    if as_float:
        gcs.send(m.MAVLink_mission_item_message(1, 1, 0, m.MAV_FRAME_GLOBAL_RELATIVE_ALT, command, current, 0,
                                                0, 0, 0, 0, lat / 1e7, lon / 1e7, alt_m))
    else:
        gcs.send(m.MAVLink_mission_item_int_message(1, 1, 0, frame, command, current, 0, 0, 0, 0, 0, lat, lon,
                                                    alt_m))
    acks = [x for x in gcs.step(0.02, dt=0.02) if x.get_type() == "MISSION_ACK"]
    assert acks and (acks[0].target_system, acks[0].target_component) == (255, 190)
    return acks[0].type


def test_guided_mode_waypoint_items_as_arducopter(gcs):
    """``current`` 2: a GUIDED waypoint; 3: an altitude change (nothing moves in GUIDED); any other
    item would belong to an upload the mock does not open (measured answers of ArduCopter 4.7)."""
    airborne(gcs)
    gcs.set_interval(m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 5)
    assert _item(gcs, 2, 29.0, 0.0, 14.0) == m.MAV_MISSION_ACCEPTED
    gcs.step(25.0)
    north, east, alt = _where(gcs)
    assert abs(north - 29.0) < 0.5 and abs(east) < 0.5 and abs(alt - 14.0) < 0.3
    # MISSION_ITEM's float32 degrees: 18.15 m east lands 19.0 m east on ArduCopter (measured)
    assert _item(gcs, 2, 0.0, 18.15, 12.0, as_float=True) == m.MAV_MISSION_ACCEPTED
    gcs.step(25.0)
    north, east, alt = _where(gcs)
    assert abs(north) < 0.5 and abs(east - 19.0) < 0.5 and abs(alt - 12.0) < 0.3
    assert _item(gcs, 3, 0.0, 0.0, 20.0) == m.MAV_MISSION_ACCEPTED
    assert _item(gcs, 0, 29.0, 0.0, 14.0) == m.MAV_MISSION_ERROR
    assert _item(gcs, 2, 29.0, 0.0, 14.0, frame=m.MAV_FRAME_LOCAL_NED) == m.MAV_MISSION_UNSUPPORTED_FRAME
    assert _item(gcs, 2, 29.0, 0.0, 14.0, command=m.MAV_CMD_NAV_LAND) == m.MAV_MISSION_ERROR
    gcs.step(3.0)
    assert abs(_where(gcs)[2] - 12.0) < 0.3  # neither the altitude change nor the refused items moved it
    assert gcs.command(176, 1, 5).result == 0
    assert _item(gcs, 2, 0.0, 0.0, 14.0) == m.MAV_MISSION_ERROR  # not in GUIDED


def test_extreme_mission_item_values_are_answered_not_dropped(gcs):
    airborne(gcs)
    for x, y, z, want in ((1e38, 149.0, 10.0, m.MAV_MISSION_INVALID_PARAM5_X),
                          (-35.0, -1e38, 10.0, m.MAV_MISSION_INVALID_PARAM6_Y),
                          (math.nan, 149.0, 10.0, m.MAV_MISSION_INVALID_PARAM5_X),
                          (-35.36, 149.16, math.inf, m.MAV_MISSION_INVALID_PARAM7)):
        gcs.send(m.MAVLink_mission_item_message(1, 1, 0, m.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 2, 0,
                                                0, 0, 0, 0, x, y, z))
        acks = [a for a in gcs.step(0.02, dt=0.02) if a.get_type() == "MISSION_ACK"]
        assert [a.type for a in acks] == [want], (x, y, z)
    assert gcs.fleet.vehicles[0].handler_errors == 0


def test_servo_roi_loiter_and_takeoff_frame_answers(gcs):
    gcs.step(2.5)
    assert gcs.command(m.MAV_CMD_DO_SET_SERVO, 9, 1500).result == m.MAV_RESULT_ACCEPTED
    before = len(gcs.msgs)
    assert gcs.command(m.MAV_CMD_DO_SET_SERVO, 1, 1500).result == m.MAV_RESULT_FAILED  # a motor
    assert "ServoRelayEvent: Channel 1 is already in use" in gcs.texts(gcs.msgs[before:])
    assert gcs.command(m.MAV_CMD_DO_SET_ROI_LOCATION, 0, 0, 0, 0, -35.36, 149.16, 10).result == 0
    # NAV_TAKEOFF over COMMAND_INT: only MAV_FRAME_GLOBAL_RELATIVE_ALT, else DENIED (before any check)
    assert gcs.command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10, use_int=True).result == m.MAV_RESULT_DENIED
    airborne(gcs)
    assert gcs.command(m.MAV_CMD_NAV_LOITER_UNLIM).result == m.MAV_RESULT_ACCEPTED
    gcs.step(1.0)
    assert gcs.last("HEARTBEAT").custom_mode == 5


def test_do_set_home_moves_home_locks_it_and_says_so(gcs):
    airborne(gcs)
    gcs.set_interval(m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 5)
    before = len(gcs.msgs)
    # COMMAND_LONG: AMSL, degrees converted in float32 (-35.3630 -> -353629984, as ArduCopter)
    assert gcs.command(m.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, -35.3630, 149.1652, 590.0).result == 0
    gcs.step(1.0)
    homes = [x for x in gcs.msgs[before:] if x.get_type() == "HOME_POSITION"]
    assert homes and (homes[-1].latitude, homes[-1].altitude) == (-353629984, 590000)
    assert abs(gcs.last("GLOBAL_POSITION_INT").relative_alt / 1000.0 - 4.0) < 0.3  # 594 m AMSL over 590
    assert gcs.command(m.MAV_CMD_DO_SET_HOME, 1).result == 0  # here
    gcs.step(1.0)
    assert abs(gcs.last("GLOBAL_POSITION_INT").relative_alt / 1000.0) < 0.3
    assert gcs.command(m.MAV_CMD_DO_SET_HOME, 2, 0, 0, 0, -35.36, 149.16, 590).result == m.MAV_RESULT_FAILED
    assert gcs.command(m.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, -35.36, 149.16, math.nan).result == m.MAV_RESULT_DENIED


def test_pause_in_guided_holds_through_new_setpoints_until_continue(gcs):
    """DO_PAUSE_CONTINUE as ArduCopter 4.7 answered and flew it (measured): paused, GUIDED stops and
    stays stopped though velocity setpoints keep coming; resumed, it flies them; elsewhere FAILED."""
    airborne(gcs)
    gcs.set_interval(m.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 10)
    assert gcs.command(m.MAV_CMD_DO_PAUSE_CONTINUE, 0).result == m.MAV_RESULT_ACCEPTED
    gcs.step(4.0, each=lambda: gcs.velocity(2.0, 0.0, 0.0))
    assert abs(gcs.last("LOCAL_POSITION_NED").vx) < 0.05
    assert gcs.command(m.MAV_CMD_DO_PAUSE_CONTINUE, 1).result == m.MAV_RESULT_ACCEPTED
    gcs.step(3.0, each=lambda: gcs.velocity(2.0, 0.0, 0.0))
    assert abs(gcs.last("LOCAL_POSITION_NED").vx - 2.0) < 0.1
    assert gcs.command(m.MAV_CMD_DO_PAUSE_CONTINUE, 2).result == m.MAV_RESULT_DENIED
    assert gcs.command(176, 1, 5).result == 0
    before = len(gcs.msgs)
    assert gcs.command(m.MAV_CMD_DO_PAUSE_CONTINUE, 0).result == m.MAV_RESULT_FAILED
    assert "Failed to pause" in gcs.texts(gcs.msgs[before:])


def test_a_mode_change_is_acked_before_its_heartbeat(gcs):
    """ArduCopter sends the COMMAND_ACK at once and the mode change's HEARTBEAT deferred (measured
    2026-12-22): a client that reads the mode right after the ACK sees the old one on the real
    vehicle, so the mock must not show the new one first."""
    gcs.step(2.5)
    gcs.send(m.MAVLink_command_long_message(1, 1, m.MAV_CMD_DO_SET_MODE, 0, 1, 5, 0, 0, 0, 0, 0))
    got = [x for x in gcs.step(0.02, dt=0.02) if x.get_type() in ("COMMAND_ACK", "HEARTBEAT")]
    kinds = [(x.get_type(), getattr(x, "custom_mode", None)) for x in got]
    assert kinds.index(("COMMAND_ACK", None)) < kinds.index(("HEARTBEAT", 5)), kinds


def test_a_refusal_is_acked_before_its_reason(gcs):
    """gcs().send_text queues: ArduCopter's COMMAND_ACK FAILED comes before "Arm: RTL mode not
    armable" (measured 2026-12-22), so a client must not rely on the reason preceding the answer."""
    gcs.step(2.5)
    assert gcs.command(m.MAV_CMD_DO_SET_MODE, 1, 6).result == m.MAV_RESULT_ACCEPTED  # RTL
    gcs.send(m.MAVLink_command_long_message(1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    got = [x for x in gcs.step(0.02, dt=0.02) if x.get_type() in ("COMMAND_ACK", "STATUSTEXT")]
    kinds = [x.get_type() if x.get_type() == "COMMAND_ACK" else x.text for x in got]
    assert kinds.index("COMMAND_ACK") < kinds.index("Arm: RTL mode not armable"), kinds


def test_condition_yaw_keeps_its_turn_rate_and_direction(gcs):
    """Measured on ArduCopter 4.7: 90 deg at 10 deg/s takes 9 s; 90 -> 0 deg clockwise at 30 deg/s
    turns the long way, through 180 and 270, in 9 s."""
    airborne(gcs)
    gcs.set_interval(m.MAVLINK_MSG_ID_ATTITUDE, 10)

    def heading() -> float:
        return math.degrees(gcs.last("ATTITUDE").yaw) % 360.0

    start = heading()
    assert gcs.command(m.MAV_CMD_CONDITION_YAW, (start + 90.0) % 360.0, 10, 1, 0).result == m.MAV_RESULT_ACCEPTED
    gcs.step(4.5)
    assert abs((heading() - start) % 360.0 - 45.0) < 5.0
    gcs.step(6.0)
    assert abs((heading() - start) % 360.0 - 90.0) < 1.0
    here = heading()
    assert gcs.command(m.MAV_CMD_CONDITION_YAW, (here - 90.0) % 360.0, 30, 1, 0).result == m.MAV_RESULT_ACCEPTED
    gcs.step(4.5)
    assert abs((heading() - here) % 360.0 - 135.0) < 8.0   # clockwise, half of the 270 deg
    gcs.step(6.0)
    assert abs((heading() - here) % 360.0 - 270.0) < 1.0
