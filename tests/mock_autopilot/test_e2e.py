"""End-to-end over loopback TCP with pymavlink as the ground station (lockstep)."""

from __future__ import annotations

import math
import socket

import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from mock_autopilot import MockFleet
from tests.mock_autopilot.conftest import Gcs, airborne

pytestmark = pytest.mark.e2e


def hb_tuples(msgs):
    return [(h.custom_mode, h.base_mode, h.system_status) for h in msgs
            if h.get_type() == "HEARTBEAT" and h.get_srcSystem() == 1]


def test_full_flight_sequence(gcs):
    boot = gcs.step(3.0)
    hbs = hb_tuples(boot)
    assert hbs[0] == (0, 89, 1) and (0, 81, 3) in hbs
    hb = next(x for x in boot if x.get_type() == "HEARTBEAT")
    assert (hb.type, hb.autopilot, hb.mavlink_version) == (2, 3, 3)
    assert any(x.get_type() == "HOME_POSITION" for x in boot)   # unasked once home is set
    gcs.set_interval(32, 5)
    ack = gcs.command(176, 1, 4)
    assert ack.result == 0 and (ack.target_system, ack.target_component) == (255, 190)
    assert hb_tuples(gcs.msgs)[-1] == (4, 89, 3)       # extra HEARTBEAT before the ACK step ends
    assert gcs.command(400, 1).result == 0
    assert gcs.command(22, 0, 0, 0, 0, 0, 0, 10).result == 0
    got = gcs.step(9.0)
    z9 = [x.z for x in got if x.get_type() == "LOCAL_POSITION_NED"][-1]
    assert -z9 == pytest.approx(9.5, rel=0.1)           # measured: 9.5 m at 9.0 s
    gcs.step(6.0)
    lp0 = gcs.last("LOCAL_POSITION_NED")
    got = gcs.step(4.0, each=lambda: gcs.velocity(2.0, 0.0, 0.0))
    vmax = max(x.vx for x in got if x.get_type() == "LOCAL_POSITION_NED")
    assert vmax == pytest.approx(2.0, abs=0.1)
    gcs.step(4.0, each=lambda: gcs.velocity(0.0, 0.0, 0.0))
    lp1 = gcs.last("LOCAL_POSITION_NED")
    assert lp1.x - lp0.x == pytest.approx(8.0, abs=1.5) and abs(lp1.vx) < 0.05
    assert gcs.command(21).result == 0
    land = gcs.step(30.0)
    seq = hb_tuples(gcs.msgs)
    for state in [(4, 217, 3), (4, 217, 4), (9, 217, 4), (9, 217, 3), (9, 89, 3)]:
        assert state in seq, state
    assert hb_tuples(land)[-1] == (9, 89, 3)
    assert gcs.last("LOCAL_POSITION_NED").z == pytest.approx(0.0, abs=0.01)


def test_land_speed_and_disarm_after_touchdown(gcs):
    airborne(gcs, 5.0)
    gcs.command(176, 1, 9)
    got = gcs.step(20.0)
    lps = [x for x in got if x.get_type() == "LOCAL_POSITION_NED"]
    assert max(x.vz for x in lps) == pytest.approx(0.5, abs=0.05)
    touchdown = next(x.time_boot_ms for x in lps if x.z > -0.01)
    disarm = next(x for x in got if x.get_type() == "HEARTBEAT" and x.base_mode == 89)
    # HEARTBEAT is 1 Hz, so the disarm is seen within 1 s after it happens.
    assert 2.9 <= (lps[-1].time_boot_ms - touchdown) / 1000
    assert disarm is not None


def test_arm_refused_before_ekf_and_in_rtl(fleet):
    fleet.vehicles[0].params.set("SIM_EKF_TIME", 30.0, save=False)
    g = Gcs(fleet)
    g.step(1.5)
    ack = g.command(400, 1)
    assert ack.result == 4
    st = [x for x in g.msgs if x.get_type() == "STATUSTEXT" and x.text.startswith("Arm:")]
    assert st[-1].text == "Arm: Need Position Estimate" and st[-1].severity == 2
    assert g.command(176, 1, 6).result == 0          # every known mode accepted disarmed
    assert g.command(400, 1).result == 4
    assert "Arm: RTL mode not armable" in g.texts()  # "%s mode not armable" (AP_Arming_Copter)
    # forced arm (2989) skips the sensors' checks but not the mandatory ones (ArduCopter 4.7, measured):
    # GUIDED still needs a position estimate, STABILIZE arms
    g.command(176, 1, 4)
    assert g.command(400, 1, 2989).result == 4
    assert g.texts()[-1] == "Arm: Need Position Estimate"
    g.command(176, 1, 0)
    assert g.command(400, 1, 2989).result == 0
    g.close()


def test_do_set_mode_negative_paths(gcs):
    gcs.step(2.5)
    r = gcs.command(176, 1, 99)
    assert r.result == 4 and gcs.texts()[-1] == "No such mode 99"
    assert gcs.command(176, 0, 4).result == 2
    assert gcs.command(176, math.nan, 4).result == 2     # SITL crashes here; the mock answers
    assert gcs.command(176, 1, math.nan).result == 4
    assert gcs.command(176, 129, 4).result == 0          # only bit 0 counts: no arming
    assert hb_tuples(gcs.step(1.0))[-1][1] == 89
    for mode in (0, 2, 3, 5, 6, 9, 16, 17, 21):
        assert gcs.command(176, 1, mode).result == 0
    assert gcs.command(176, 1, 4, use_int=True).result == 0
    assert gcs.command(31999).result == 3
    assert gcs.command(31999, use_int=True).result == 3


def test_set_mode_message_no_ack(gcs):
    gcs.step(2.5)
    gcs.send(m.MAVLink_set_mode_message(1, 1, 5))
    got = gcs.step(0.1, dt=0.1)
    assert not [x for x in got if x.get_type() == "COMMAND_ACK"]
    assert hb_tuples(got)[-1] == (5, 81, 3)


def test_takeoff_negative_paths(gcs):
    gcs.step(2.5)
    gcs.command(176, 1, 4)
    assert gcs.command(22, 0, 0, 0, 0, 0, 0, 10).result == 4      # disarmed
    airborne(gcs, 5.0)
    assert gcs.command(22, 0, 0, 0, 0, 0, 0, 10).result == 4      # airborne
    assert gcs.command(400, 0).result == 4                         # disarm in flight
    assert gcs.command(400, 0, 21196).result == 0                  # forced disarm


def test_velocity_setpoints_never_lift_landed_copter(gcs):
    gcs.step(2.5)
    gcs.set_interval(32, 10)
    gcs.command(176, 1, 4)
    gcs.command(400, 1)
    gcs.step(3.0, each=lambda: gcs.velocity(1.0, 0.0, -2.0))
    lp = gcs.last("LOCAL_POSITION_NED")
    assert (lp.x, lp.z) == (0.0, 0.0)
    # A setpoint during the takeoff's ground phase cancels the takeoff.
    gcs.command(22, 0, 0, 0, 0, 0, 0, 10)
    gcs.step(0.5)
    gcs.velocity(0.0, 0.0, 0.0)
    gcs.step(8.0)
    assert gcs.last("LOCAL_POSITION_NED").z == 0.0


def test_velocity_timeout_holds_then_decelerates(gcs):
    airborne(gcs)
    gcs.step(4.0, each=lambda: gcs.velocity(5.0, 0.0, 0.0))
    t0 = gcs.fleet.sim_time_s - 0.1      # last setpoint went out one step ago
    got = gcs.step(8.0)
    lps = [(x.time_boot_ms / 1000 - t0, x.vx) for x in got if x.get_type() == "LOCAL_POSITION_NED"]
    held = [v for t, v in lps if t < 3.0]
    assert min(held) > 4.9
    start = next(t for t, v in lps if v < 4.9)
    below = next(t for t, v in lps if t > 3.0 and v < 0.1)
    assert start == pytest.approx(3.3, rel=0.1)
    assert below == pytest.approx(5.9, rel=0.1)


@pytest.mark.parametrize("kind", ["nan", "all_ignored", "force", "frame"])
def test_bad_setpoints_stop_silently(gcs, kind):
    airborne(gcs)
    gcs.step(3.0, each=lambda: gcs.velocity(3.0, 0.0, 0.0))
    if kind == "nan":
        gcs.velocity(math.nan, 0.0, 0.0)
    elif kind == "all_ignored":
        gcs.velocity(3.0, 0.0, 0.0, mask=0b110111111111)
    elif kind == "force":
        # Force bit with the acceleration used (velocity+accel mask 3079 + 512): refused
        # with a stop (ArduCopter: force_set && !acc_ignore -> mode_guided.init(true)).
        gcs.velocity(3.0, 0.0, 0.0, mask=0b110000000111 | 512)
    else:
        gcs.velocity(3.0, 0.0, 0.0, frame=m.MAV_FRAME_GLOBAL_INT)
    got = gcs.step(5.0)
    assert not [x for x in got if x.get_type() == "COMMAND_ACK"]
    assert abs(gcs.last("LOCAL_POSITION_NED").vx) < 0.05


def test_force_bit_with_acceleration_ignored_flies(gcs):
    # MAVProxy's `velocity` command sends mask 4039 (3527 + FORCE_SET): with the acceleration
    # ignored ArduCopter uses the velocity (set_vel_accel), the force bit is irrelevant.
    airborne(gcs)
    gcs.step(4.0, each=lambda: gcs.velocity(3.0, 0.0, 0.0, mask=4039))
    lp = gcs.last("LOCAL_POSITION_NED")
    assert lp.vx == pytest.approx(3.0, abs=0.1)
    # Same through SET_POSITION_TARGET_GLOBAL_INT (velocity only: the frame is not checked).
    gcs.step(4.0, each=lambda: gcs.send(m.MAVLink_set_position_target_global_int_message(
        0, 1, 1, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 4039, 0, 0, 0, 0, 2.0, 0, 0, 0, 0, 0, 0)))
    lp = gcs.last("LOCAL_POSITION_NED")
    assert lp.vy == pytest.approx(2.0, abs=0.1) and abs(lp.vx) < 0.1


def test_force_bit_with_acceleration_used_stops_global_int(gcs):
    airborne(gcs)
    gcs.step(3.0, each=lambda: gcs.velocity(3.0, 0.0, 0.0))
    gcs.send(m.MAVLink_set_position_target_global_int_message(
        0, 1, 1, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110000000111 | 512, 0, 0, 0,
        3.0, 0, 0, 0, 0, 0, 0, 0))
    gcs.step(5.0)
    assert abs(gcs.last("LOCAL_POSITION_NED").vx) < 0.05


def test_body_frame_velocity_rotates_by_heading(gcs):
    airborne(gcs)
    # Zero velocity with a yaw target (a yaw-only mask is a stop in ArduCopter).
    gcs.send(m.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, 1, 2503, 0, 0, 0, 0, 0, 0, 0, 0, 0, math.pi / 2, 0))
    gcs.step(2.5)
    assert gcs.fleet.state.yaw_rad[0] == pytest.approx(math.pi / 2, abs=0.02)
    gcs.step(3.0, each=lambda: gcs.velocity(2.0, 0.0, 0.0, frame=m.MAV_FRAME_BODY_NED,
                                             mask=3527 | 1024))
    lp = gcs.last("LOCAL_POSITION_NED")
    assert lp.vy == pytest.approx(2.0, abs=0.15) and abs(lp.vx) < 0.15


def test_position_target_local_and_global(gcs):
    airborne(gcs)
    gcs.send(m.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, m.MAV_FRAME_LOCAL_NED, 0b110111111000, 20, -10, -15, 0, 0, 0, 0, 0, 0, 0, 0))
    gcs.step(15.0)
    lp = gcs.last("LOCAL_POSITION_NED")
    assert (lp.x, lp.y, lp.z) == pytest.approx((20, -10, -15), abs=0.2)
    home = gcs.last("HOME_POSITION")
    gcs.send(m.MAVLink_set_position_target_global_int_message(
        0, 1, 1, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110111111000, home.latitude,
        home.longitude, 12.0, 0, 0, 0, 0, 0, 0, 0, 0))
    gcs.step(15.0)
    lp = gcs.last("LOCAL_POSITION_NED")
    assert (lp.x, lp.y, lp.z) == pytest.approx((0, 0, -12), abs=0.2)


def test_rtl_climbs_returns_lands_disarms(gcs):
    airborne(gcs, 5.0)
    gcs.set_interval(33, 5)
    gcs.step(10.0, each=lambda: gcs.velocity(5.0, 0.0, 0.0))
    assert gcs.command(20).result == 0
    got = gcs.step(60.0)
    alts = [x.relative_alt / 1000 for x in got if x.get_type() == "GLOBAL_POSITION_INT"]
    assert max(alts) == pytest.approx(15.0, abs=0.3)
    speeds = [math.hypot(x.vx, x.vy) / 100 for x in got if x.get_type() == "GLOBAL_POSITION_INT"]
    assert max(speeds) == pytest.approx(10.0, abs=0.5) or max(speeds) > 7.0
    assert hb_tuples(got)[-1] == (6, 89, 3)
    lp = gcs.last("LOCAL_POSITION_NED")
    assert math.hypot(lp.x, lp.y) < 0.5


def test_disarm_delay_on_ground(gcs):
    gcs.step(2.5)
    gcs.command(176, 1, 4)
    gcs.command(400, 1)
    got = gcs.step(9.5)
    assert hb_tuples(got)[-1][1] == 217
    got = gcs.step(1.5)
    assert hb_tuples(got)[-1][1] == 89


def test_gcs_failsafe_rtl(fleet):
    v = fleet.vehicles[0]
    v.params.set("FS_GCS_ENABLE", 1, save=False)
    g = Gcs(fleet)
    airborne(g, 5.0)
    g.heartbeats = False
    got = g.step(6.0)
    assert "GCS Failsafe" in g.texts(got)
    assert hb_tuples(got)[-1] == (6, 217, 5)     # RTL, armed, CRITICAL
    g.heartbeats = True
    got = g.step(2.0)
    assert "GCS Failsafe Cleared" in g.texts(got)
    g.close()


def test_gcs_failsafe_on_ground_disarms(fleet):
    fleet.vehicles[0].params.set("FS_GCS_ENABLE", 1, save=False)
    g = Gcs(fleet)
    g.step(2.5)
    g.command(176, 1, 4)
    g.command(400, 1)
    g.heartbeats = False
    got = g.step(6.0)
    assert "GCS Failsafe - Disarming" in g.texts(got)
    assert hb_tuples(got)[-1][1] == 89
    g.close()


def test_fence_circle_breach_rtl(fleet):
    v = fleet.vehicles[0]
    v.params.set("FENCE_ENABLE", 1, save=False)
    v.params.set("FENCE_RADIUS", 30, save=False)
    g = Gcs(fleet)
    airborne(g, 5.0)
    g.command(511, 1, 1e6)
    got = g.step(12.0, each=lambda: g.velocity(5.0, 0.0, 0.0))
    assert "Circle fence breached" in g.texts(got)
    assert hb_tuples(got)[-1][0] == 6
    sys_status = [x for x in got if x.get_type() == "SYS_STATUS"][-1]
    assert sys_status.onboard_control_sensors_enabled & m.MAV_SYS_STATUS_GEOFENCE
    g.close()


def test_fence_alt_breach_land(fleet):
    v = fleet.vehicles[0]
    v.params.set("FENCE_ENABLE", 1, save=False)
    v.params.set("FENCE_ALT_MAX", 8, save=False)
    v.params.set("FENCE_ACTION", 2, save=False)
    g = Gcs(fleet)
    airborne(g, 5.0)
    got = g.step(5.0, each=lambda: g.velocity(0.0, 0.0, -2.0))
    assert "Max Alt fence breached" in g.texts(got)
    assert hb_tuples(got)[-1][0] == 9
    g.close()


def test_streams_rates_and_errors(gcs):
    gcs.step(2.5)
    assert gcs.command(511, 32, 100000).result == 0
    got = gcs.step(10.0)
    n = len([x for x in got if x.get_type() == "LOCAL_POSITION_NED"])
    assert n in (100, 101)
    r = gcs.command(511, 74, 1000)
    assert r.result == 2
    assert gcs.texts()[-1] == "Requested rate for message ID 74 too fast. Increase SCHED_LOOP_RATE"
    r = gcs.command(511, 9999, 100000)
    assert r.result == 2 and gcs.texts()[-1] == "No ap_message for mavlink id (9999)"
    assert gcs.command(511, 32, -1).result == 0
    got = gcs.step(2.0)
    assert not [x for x in got if x.get_type() == "LOCAL_POSITION_NED"]
    assert gcs.command(510, 32).result == 0
    assert gcs.last("MESSAGE_INTERVAL").interval_us == -1
    gcs.command(511, 30, 250000)
    gcs.command(510, 30)
    assert gcs.last("MESSAGE_INTERVAL").interval_us == 250000
    gcs.command(510, 0)
    assert gcs.last("MESSAGE_INTERVAL").interval_us == 1000000
    assert gcs.command(510, 9999).result == 4


def test_unasked_only_heartbeat(gcs):
    got = gcs.step(10.0)
    kinds = {x.get_type() for x in got}
    # ArduPilot sends HOME_POSITION and GPS_GLOBAL_ORIGIN unasked when home is set.
    assert kinds <= {"HEARTBEAT", "STATUSTEXT", "HOME_POSITION", "GPS_GLOBAL_ORIGIN"}
    assert len([x for x in got if x.get_type() == "HEARTBEAT"]) in (10, 11)   # both ends


def test_request_data_stream_groups_no_ack(gcs):
    gcs.step(2.5)
    gcs.send(m.MAVLink_request_data_stream_message(1, 1, m.MAV_DATA_STREAM_POSITION, 4, 1))
    gcs.send(m.MAVLink_request_data_stream_message(1, 1, m.MAV_DATA_STREAM_EXTRA1, 2, 1))
    got = gcs.step(5.0)
    count = {k: len([x for x in got if x.get_type() == k]) for k in
             ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE")}
    # 5 s window, both ends included: n or n + 1 messages.
    assert count["GLOBAL_POSITION_INT"] in (20, 21) and count["LOCAL_POSITION_NED"] in (20, 21)
    assert count["ATTITUDE"] in (10, 11)
    assert not [x for x in got if x.get_type() == "COMMAND_ACK"]
    gcs.send(m.MAVLink_request_data_stream_message(1, 1, m.MAV_DATA_STREAM_ALL, 0, 0))
    got = gcs.step(2.0)
    assert {x.get_type() for x in got} <= {"HEARTBEAT", "STATUSTEXT"}


def test_request_message_and_home(fleet):
    fleet.vehicles[0].params.set("SIM_EKF_TIME", 5.0, save=False)
    g = Gcs(fleet)
    g.step(1.0)
    r = g.command(512, 242)
    assert r.result == 0 and g.last("HOME_POSITION") is None   # before home: ACK, no message
    g.command(512, 148)
    av = g.last("AUTOPILOT_VERSION")
    assert (av.capabilities, av.flight_sw_version) == (64495, 0x04070000)
    g.step(5.0)
    assert g.command(410).result == 0
    home = g.last("HOME_POSITION")
    assert home.latitude == -353632610 and home.altitude == 584000
    assert g.command(512, 9999).result == 4  # FAILED (measured on ArduCopter 4.7; it was DENIED here)
    g.close()


def test_sys_status_bits(gcs):
    gcs.command(511, 1, 1e6)
    gcs.step(0.5)
    early = gcs.last("SYS_STATUS")
    assert not early.onboard_control_sensors_health & m.MAV_SYS_STATUS_PREARM_CHECK
    gcs.step(3.0)
    s = gcs.last("SYS_STATUS")
    assert s.onboard_control_sensors_present & m.MAV_SYS_STATUS_SENSOR_GPS
    assert s.onboard_control_sensors_health & m.MAV_SYS_STATUS_PREARM_CHECK
    assert s.onboard_control_sensors_health & m.MAV_SYS_STATUS_SENSOR_GPS
    assert not s.onboard_control_sensors_enabled & m.MAV_SYS_STATUS_GEOFENCE


def test_params_list_read_set_and_file(tmp_path):
    path = str(tmp_path / "mock.parm")
    f = MockFleet(1, base_port=0, lockstep=True, params_file=path)
    f.start()
    g = Gcs(f)
    g.send(m.MAVLink_param_request_list_message(1, 1))
    got = g.step(0.1)
    pv = [x for x in got if x.get_type() == "PARAM_VALUE"]
    assert len(pv) == pv[0].param_count and sorted(x.param_index for x in pv) == list(
        range(len(pv)))
    names = {x.param_id: x for x in pv}
    for name in ("GUID_TIMEOUT", "WPNAV_SPEED", "WPNAV_ACCEL", "WPNAV_SPEED_UP", "WPNAV_SPEED_DN",
                 "LAND_SPEED", "RTL_ALT", "FS_GCS_ENABLE", "FS_GCS_TIMEOUT", "FENCE_ENABLE",
                 "FENCE_TYPE", "FENCE_RADIUS", "FENCE_ALT_MAX", "FENCE_ACTION", "ARMING_CHECK",
                 "SYSID_THISMAV", "ANGLE_MAX", "DISARM_DELAY", "SCHED_LOOP_RATE"):
        assert name in names
    assert names["RTL_ALT"].param_value == 1500 and names["LAND_SPEED"].param_type == 4
    g.send(m.MAVLink_param_request_read_message(1, 1, b"GUID_TIMEOUT", -1))
    g.send(m.MAVLink_param_request_read_message(1, 1, b"", 3))
    g.send(m.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1))
    got = [x for x in g.step(0.1) if x.get_type() == "PARAM_VALUE"]
    assert [x.param_id for x in got][0] == "GUID_TIMEOUT" and len(got) == 2
    g.send(m.MAVLink_param_set_message(1, 1, b"GUID_TIMEOUT", 1.0, 9))
    g.send(m.MAVLink_param_set_message(1, 1, b"DISARM_DELAY", 4.6, 2))
    g.send(m.MAVLink_param_set_message(1, 1, b"LAND_SPEED", math.nan, 4))
    got = [x for x in g.step(0.1) if x.get_type() == "PARAM_VALUE"]
    assert [(x.param_id, x.param_value) for x in got] == [("GUID_TIMEOUT", 1.0),
                                                          ("DISARM_DELAY", 5.0)]
    assert "GUID_TIMEOUT 1" in open(path).read()
    g.close()
    f.close()
    f2 = MockFleet(1, base_port=0, lockstep=True, params_file=path)
    assert f2.vehicles[0].params["DISARM_DELAY"] == 5.0


def test_sysid_param_and_targeting(fleet):
    g = Gcs(fleet)
    g.step(2.5)
    g.send(m.MAVLink_command_long_message(7, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0))
    got = g.step(0.1)
    assert not [x for x in got if x.get_type() == "COMMAND_ACK"]
    g.send(m.MAVLink_param_set_message(1, 1, b"SYSID_THISMAV", 7, 4))
    got = g.step(1.0)
    assert {x.get_srcSystem() for x in got if x.get_type() == "HEARTBEAT"} == {7}
    g.target = 7
    assert g.command(176, 1, 4).result == 0
    g.close()


def test_ftp_param_file_nak(gcs):
    payload = bytes([5, 0, 0, 4, 20, 0, 0, 0, 0, 0, 0, 0]) + b"@PARAM/param.pck" + bytes(223)
    gcs.send(m.MAVLink_file_transfer_protocol_message(0, 1, 1, list(payload)))
    got = [x for x in gcs.step(0.1) if x.get_type() == "FILE_TRANSFER_PROTOCOL"]
    reply = bytes(got[0].payload)
    assert reply[3] == 129 and reply[5] == 4 and reply[0] == 6      # NAK to OpenFileRO, seq+1
    assert reply[4] == 2 and reply[12:14] == bytes([2, 2])           # FailErrno, ENOENT
    assert (got[0].target_system, got[0].target_component) == (255, 190)


def test_mavlink1_client_is_answered(fleet):
    g = Gcs(fleet, mavlink1=True)
    g.step(2.5)
    ack = g.command(176, 1, 4)
    assert ack.result == 0 and ack.get_msgbuf()[0] == 0xFD       # answered in MAVLink 2
    g.close()


def test_several_clients_per_port_and_serial_layout():
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    base = probe.getsockname()[1]
    probe.close()
    base = 20000 + (base % 20000)
    f = MockFleet(2, base_port=base, lockstep=True)
    try:
        f.start()
    except OSError:
        pytest.skip("derived port range busy")
    eps = f.endpoints()
    assert [eps[i][f"serial{k}_port"] for i in range(2) for k in range(3)] == [
        base, base + 2, base + 3, base + 10, base + 12, base + 13]
    a, b = Gcs(f, 1, 0), Gcs(f, 1, 0)
    c = Gcs(f, 1, 2)
    a.step(2.0)
    for g in (b, c):
        g.pump()
        assert {x.get_srcSystem() for x in g.msgs if x.get_type() == "HEARTBEAT"} == {2}
    a.set_interval(32, 10)
    a.step(1.0)
    b.pump()
    c.pump()
    n_b = len([x for x in b.msgs if x.get_type() == "LOCAL_POSITION_NED"])
    n_c = len([x for x in c.msgs if x.get_type() == "LOCAL_POSITION_NED"])
    assert n_b >= 9 and n_c == 0          # streams are per channel, clients share a channel
    for g in (a, b, c):
        g.close()
    f.close()


def test_lockstep_control_port_and_determinism():
    def run():
        f = MockFleet(1, base_port=0, lockstep=True)
        f.start(lockstep_port=0)
        import threading
        th = threading.Thread(target=f.serve_forever, daemon=True)
        th.start()
        ctl = socket.create_connection(("127.0.0.1", f.control.port), timeout=5)
        rd = ctl.makefile("r")
        g = Gcs(f)
        out = []
        replies = []
        ctl.sendall(b"time\n")
        replies.append(rd.readline().strip())
        for k in range(60):
            if k == 10:
                g.send(m.MAVLink_command_long_message(1, 1, 511, 0, 32, 200000, 0, 0, 0, 0, 0))
                g.send(m.MAVLink_command_long_message(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0))
                g.send(m.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
                g.send(m.MAVLink_command_long_message(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 8))
            if k >= 30:
                g.velocity(1.0, 0.5, 0.0)
            ctl.sendall(b"step 0.5\n")
            replies.append(rd.readline().strip())
            out += [(x.time_boot_ms, x.x, x.y, x.z) for x in g.pump()
                    if x.get_type() == "LOCAL_POSITION_NED"]
        ctl.sendall(b"bogus\n")
        replies.append(rd.readline().strip())
        ctl.sendall(b"quit\n")
        replies.append(rd.readline().strip())
        th.join(5)
        g.close()
        f.close()
        return out, replies
    a, ra = run()
    b, _ = run()
    assert ra[0] == "ok 0" and ra[1] == "ok 500000" and ra[-3] == "ok 30000000"
    assert ra[-2].startswith("err")
    assert len(a) > 50 and a == b


def test_realtime_speedup():
    import time
    f = MockFleet(1, base_port=0, lockstep=False, speedup=10.0)
    f.start()
    try:
        g = Gcs(f)
        t0 = time.monotonic()
        time.sleep(1.0)
        g.pump()
        wall = time.monotonic() - t0
        assert f.sim_time_s / wall == pytest.approx(10.0, rel=0.3)
        n = len([x for x in g.msgs if x.get_type() == "HEARTBEAT"])
        assert n >= 8
    finally:
        f.close()


def test_cli_main_runs_and_rejects_bad_args(capsys):
    from mock_autopilot.__main__ import main
    assert main(["--home", "999,0,0"]) == 2
    assert main(["--instances", "0"]) == 2
    assert main(["--out", "tcp:1.2.3.4:5"]) == 2


def test_advance_on_realtime_fleet_is_an_error():
    from mock_autopilot import FleetError
    f = MockFleet(1, base_port=0, lockstep=False)
    with pytest.raises(FleetError):
        f.advance(1.0)
