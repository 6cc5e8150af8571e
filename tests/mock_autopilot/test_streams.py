"""REQUEST_DATA_STREAM groups (ArduPilot 4.7 STREAM_*_msgs) and the sensor/output messages."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from mock_autopilot.telemetry import STREAM_GROUPS
from tests.mock_autopilot.conftest import Gcs, airborne

pytestmark = pytest.mark.e2e

NEW_IDS = (27, 116, 29, 125, 152, 165, 42, 62, 65, 36, 163, 164, 178, 168, 241, 136)


def _floats(msg):
    for name in msg.get_fieldnames():
        v = getattr(msg, name)
        for x in (v if isinstance(v, (list, tuple)) else [v]):
            if isinstance(x, float):
                yield name, x


def _isa_hpa(alt_m: float) -> float:
    return 1013.25 * (1.0 - 2.25577e-5 * alt_m) ** 5.25588


def test_all_streams_4hz_give_many_types_all_decodable_and_finite(gcs):
    gcs.step(2.5)                                   # EKF (SIM_EKF_TIME 2 s) has a position
    # A second, independent stock pymavlink parser that keeps bad frames, to prove every
    # byte decodes (the Gcs parser drops bad data).
    raw = m.MAVLink(None)
    raw.robust_parsing = True
    start = len(gcs.msgs)
    gcs.send(m.MAVLink_request_data_stream_message(1, 1, m.MAV_DATA_STREAM_ALL, 4, 1))
    got = gcs.step(3.0)
    assert gcs.msgs[start:] == got
    kinds = {x.get_type() for x in got}
    assert len(kinds) >= 24, sorted(kinds)
    for need in ("RAW_IMU", "SCALED_IMU2", "SCALED_PRESSURE", "MEMINFO", "POWER_STATUS",
                 "MISSION_CURRENT", "NAV_CONTROLLER_OUTPUT", "RC_CHANNELS", "SERVO_OUTPUT_RAW",
                 "AHRS", "AHRS2", "SYSTEM_TIME", "WIND", "VIBRATION", "EKF_STATUS_REPORT",
                 "VFR_HUD", "ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED",
                 "GPS_RAW_INT", "SYS_STATUS", "BATTERY_STATUS", "SIMSTATE", "TERRAIN_REPORT"):
        assert need in kinds, need
    assert not [x for x in got if x.get_type() == "COMMAND_ACK"]
    for x in got:
        assert not isinstance(x, m.MAVLink_bad_data)
        again = raw.decode(x.get_msgbuf())           # round trip through stock pymavlink
        assert again.get_type() == x.get_type()
        for name, v in _floats(x):
            assert math.isfinite(v), (x.get_type(), name, v)
    # 4 Hz over 3 s (both ends): 12 or 13 of each stream message.
    n = len([x for x in got if x.get_type() == "RAW_IMU"])
    assert n in (12, 13)
    # On the ground, disarmed: gravity only, ISA pressure at home, motors at MOT_PWM_MIN.
    imu = gcs.last("RAW_IMU")
    assert (imu.xacc, imu.yacc) == (0, 0) and imu.zacc == pytest.approx(-1000, abs=2)
    sp = gcs.last("SCALED_PRESSURE")
    assert sp.press_abs == pytest.approx(_isa_hpa(584.0), abs=0.05)
    srv = gcs.last("SERVO_OUTPUT_RAW")
    assert [srv.servo1_raw, srv.servo2_raw, srv.servo3_raw, srv.servo4_raw] == [1000] * 4
    rc = gcs.last("RC_CHANNELS")
    assert (rc.chan1_raw, rc.chan2_raw, rc.chan3_raw, rc.chan4_raw) == (1500, 1500, 1000, 1500)
    gcs.send(m.MAVLink_request_data_stream_message(1, 1, m.MAV_DATA_STREAM_ALL, 0, 0))
    gcs.step(0.5)
    assert {x.get_type() for x in gcs.step(2.0)} <= {"HEARTBEAT", "STATUSTEXT"}


def test_groups_follow_arducopter_tables():
    raw = STREAM_GROUPS[m.MAV_DATA_STREAM_RAW_SENSORS]
    assert raw == (27, 116, 29)
    assert set(STREAM_GROUPS[m.MAV_DATA_STREAM_EXTENDED_STATUS]) == {1, 125, 152, 42, 24, 62}
    assert set(STREAM_GROUPS[m.MAV_DATA_STREAM_RC_CHANNELS]) == {36, 65}
    assert STREAM_GROUPS[m.MAV_DATA_STREAM_RAW_CONTROLLER] == ()
    assert set(STREAM_GROUPS[m.MAV_DATA_STREAM_EXTRA1]) == {30, 164, 178}
    assert 165 not in {i for g in STREAM_GROUPS.values() for i in g}   # HWSTATUS: 4.7 dropped it


def test_airborne_values_consistent(gcs):
    airborne(gcs, 10.0)
    for mid in (27, 29, 36, 62, 178):
        gcs.set_interval(mid, 10)
    got = gcs.step(2.0)
    imu = [x for x in got if x.get_type() == "RAW_IMU"][-1]
    assert imu.zacc == pytest.approx(-1000, abs=20)             # hovering: 1 g up
    sp = [x for x in got if x.get_type() == "SCALED_PRESSURE"][-1]
    assert sp.press_abs == pytest.approx(_isa_hpa(594.0), abs=0.1)
    assert sp.press_abs < _isa_hpa(584.0) - 1.0                 # ~1.1 hPa below ground
    srv = [x for x in got if x.get_type() == "SERVO_OUTPUT_RAW"][-1]
    assert 1300 <= srv.servo1_raw <= 1450 and srv.servo1_raw == srv.servo4_raw
    a2 = [x for x in got if x.get_type() == "AHRS2"][-1]
    assert a2.altitude == pytest.approx(594.0, abs=0.3)
    # Flying north: pitch forward shows in ATTITUDE, AHRS2, NAV_CONTROLLER_OUTPUT and the IMU.
    gcs.set_interval(30, 10)
    got = gcs.step(2.0, each=lambda: gcs.velocity(5.0, 0.0, 0.0))
    att = [x for x in got if x.get_type() == "ATTITUDE"][-1]
    nav = [x for x in got if x.get_type() == "NAV_CONTROLLER_OUTPUT"][-1]
    imu = [x for x in got if x.get_type() == "RAW_IMU"][-1]
    assert att.pitch < -0.05
    assert nav.nav_pitch == pytest.approx(math.degrees(att.pitch), abs=3.0)
    assert imu.xacc < -20                   # thrust tilted forward: -x specific force in body


@pytest.mark.parametrize("mid", NEW_IDS)
def test_new_messages_by_interval_and_request(fleet, mid):
    g = Gcs(fleet)
    g.step(2.5)
    name = m.mavlink_map[mid].msgname
    assert g.command(512, mid).result == 0
    assert g.last(name) is not None
    g.set_interval(mid, 5)
    got = g.step(2.0)
    assert len([x for x in got if x.get_type() == name]) in (10, 11)
    g.set_interval(mid, 0)
    assert not [x for x in g.step(1.0) if x.get_type() == name]
    g.close()
