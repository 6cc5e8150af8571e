"""boot="ardupilot": the mock comes up as ArduCopter V4.7.0-dev SITL does (measured on the
real binary, docs/MOCK_AUTOPILOT.md "Boot, measured"), on its own lockstep clock."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from mock_autopilot import CopterMode, MockFleet
from mock_autopilot.__main__ import main as mock_main
from mock_autopilot.fleet import FleetError
from tests.mock_autopilot.conftest import Gcs

GUIDED, STABILIZE, LOITER, CIRCLE = (CopterMode.GUIDED, CopterMode.STABILIZE, CopterMode.LOITER,
                                     CopterMode.CIRCLE)
PREARM = m.MAV_SYS_STATUS_PREARM_CHECK


@pytest.fixture
def ap(ap_fleet):
    g = Gcs(ap_fleet)
    yield g
    g.close()


def _t(x) -> float:
    return x.time_boot_ms / 1000.0


def _hb_modes(msgs) -> list[int]:
    """custom_mode of each vehicle HEARTBEAT, consecutive repeats collapsed."""
    out: list[int] = []
    for x in msgs:
        if x.get_type() == "HEARTBEAT" and x.get_srcSystem() == 1:
            if not out or out[-1] != x.custom_mode:
                out.append(x.custom_mode)
    return out


def _arm_texts(g: Gcs, got) -> list[str]:
    return [t for t in g.texts(got) if t.startswith("Arm:")]


def test_position_and_estimator_timeline(ap):
    for mid, hz in ((33, 4), (32, 4), (1, 2), (193, 2), (24, 1), (2, 1)):
        assert ap.command(511, mid, 1e6 / hz).result == 0     # ACKed while booting
    got = ap.step(45.0)
    gpi = [x for x in got if x.get_type() == "GLOBAL_POSITION_INT"]
    # Nothing is streamed before "ArduPilot Ready" (2.4 s); the streams start right then
    # (not at their next due time: a client sees a position message with "Ready"), with
    # zeros until the GPS fix.
    assert _t(gpi[0]) == 2.4 and _t(gpi[1]) == 2.65
    zeros = [x for x in gpi if (x.lat, x.lon, x.alt) == (0, 0, 0)]
    real = [x for x in gpi if x.lat != 0]
    assert zeros and all(_t(x) < 10.2 for x in zeros) and all(x.hdg == 0 for x in zeros)
    assert 10.2 <= _t(real[0]) <= 10.5 and real[0].lat == -353632610
    assert len(zeros) + len(real) == len(gpi)
    # LOCAL_POSITION_NED only once the EKF uses GPS (41.7 s).
    lpn = [x for x in got if x.get_type() == "LOCAL_POSITION_NED"]
    assert lpn and 41.7 <= _t(lpn[0]) <= 42.1
    gps = [x for x in got if x.get_type() == "GPS_RAW_INT"]
    assert gps[0].fix_type == 0 and gps[0].eph == 65535 and gps[-1].fix_type == 6
    st = [x for x in got if x.get_type() == "SYSTEM_TIME"]
    assert st[0].time_unix_usec == 0 and st[-1].time_unix_usec > 0     # GPS is the clock
    flags = []
    for x in got:
        if x.get_type() == "EKF_STATUS_REPORT" and (not flags or flags[-1] != x.flags):
            flags.append(x.flags)
    assert flags == [0x400, 0xA7, 0x33F]


def test_boot_texts_home_and_origin_unasked(ap):
    got = ap.step(45.0)
    texts = [(x.severity, x.text) for x in got if x.get_type() == "STATUSTEXT"]
    order = ["ArduPilot Ready", "EKF3 IMU0 initialised", "EKF3 IMU0 tilt alignment complete",
             "GPS 1: detected u-blox", "EKF3 IMU0 origin set", "Field Elevation Set: 584m",
             "EKF3 IMU0 is using GPS"]
    seen = [t for _, t in texts]
    assert [t for t in seen if t in order] == order
    assert all(sev == 6 for sev, t in texts if t in order)
    home = [x for x in got if x.get_type() == "HOME_POSITION"]
    origin = [x for x in got if x.get_type() == "GPS_GLOBAL_ORIGIN"]
    assert len(home) == 1 and len(origin) == 1          # unasked, once, when home is set
    assert 20.0 <= origin[0].time_usec / 1e6 <= 20.2
    assert (origin[0].latitude, origin[0].altitude) == (-353632610, 584000)
    assert home[0].latitude == -353632610 and all(math.isnan(q) for q in home[0].q)


def test_arm_refusals_follow_the_boot(ap):
    steps = [(1.0, "Arm: System not initialised"), (3.0, "Arm: Accels inconsistent"),
             (8.0, "Arm: Accels inconsistent"), (15.0, "Arm: Gyros inconsistent")]
    for t, text in steps:
        ap.step(t - ap.fleet.sim_time_s)
        before = len(ap.msgs)
        ack = ap.command(400, 1)
        assert ack.result == 4
        new = ap.msgs[before:]
        assert _arm_texts(ap, new)[0] == text
        assert all(x.severity == 2 for x in new if x.get_type() == "STATUSTEXT")
    # GUIDED needs a position estimate: refused until the EKF uses GPS, even after the
    # sensor checks have passed (22.5 s).
    assert ap.command(176, 1, GUIDED).result == 0
    ap.step(25.0 - ap.fleet.sim_time_s)
    before = len(ap.msgs)
    assert ap.command(400, 1).result == 4
    assert _arm_texts(ap, ap.msgs[before:]) == ["Arm: Need Position Estimate"]
    ap.step(42.0 - ap.fleet.sim_time_s)
    assert ap.command(400, 1).result == 0
    assert "Arming motors" in ap.texts()


def test_stabilize_arms_after_sensor_checks_then_disarm_delay(ap):
    ap.command(511, 1, 5e5)
    ap.step(22.0)
    assert not ap.last("SYS_STATUS").onboard_control_sensors_health & PREARM
    assert ap.command(400, 1).result == 4
    ap.step(1.0)
    assert ap.last("SYS_STATUS").onboard_control_sensors_health & PREARM
    assert ap.command(400, 1).result == 0                 # STABILIZE, no GPS needed
    got = ap.step(9.8)
    assert "Disarming motors" not in ap.texts(got)
    got = ap.step(0.4)                                    # DISARM_DELAY 10 s on the ground
    assert "Disarming motors" in ap.texts(got)


def _prearm(g: Gcs, got) -> list[str]:
    return [t for t in g.texts(got) if t.startswith("PreArm:")]


def test_periodic_prearm_text(ap):
    ap.fleet.vehicles[0].params.set("SIM_EKF_TIME", 75.0, save=False)   # a slow EKF (seen)
    ap.step(3.0)
    ap.command(176, 1, GUIDED)
    got = ap.step(26.0)
    assert not _prearm(ap, got)
    got = ap.step(2.0)                                    # 30 s since boot
    pre = [x for x in got if x.get_type() == "STATUSTEXT" and x.text.startswith("PreArm:")]
    assert [x.text for x in pre] == ["PreArm: Need Position Estimate"] and pre[0].severity == 2
    assert not _prearm(ap, ap.step(25.0))
    assert _prearm(ap, ap.step(6.0)) == ["PreArm: Need Position Estimate"]   # every 30 s


def test_prearm_text_at_once_when_checks_start_failing(ap):
    ap.step(25.0)                                         # STABILIZE passes from 22.5 s
    assert not _prearm(ap, ap.msgs)
    ap.command(176, 1, GUIDED)                            # GUIDED fails (no position yet)
    assert _prearm(ap, ap.step(1.0)) == ["PreArm: Need Position Estimate"]


def test_guided_before_the_mode_switch_reading_is_overridden_silently(ap):
    assert ap.command(176, 1, GUIDED).result == 0         # while booting: accepted
    assert ap.last("HEARTBEAT").custom_mode == GUIDED
    got = ap.step(2.4)                                    # "Ready": INITIAL_MODE STABILIZE
    assert _hb_modes(got)[-1] == STABILIZE and "ArduPilot Ready" in ap.texts(got)
    n = len(ap.msgs)
    assert ap.command(176, 1, GUIDED).result == 0         # just after "Ready" (2.42 s)
    ap.step(0.5)
    new = ap.msgs[n:]
    assert _hb_modes(new) == [GUIDED, STABILIZE]          # the switch (1800 = FLTMODE6)
    assert not [t for t in ap.texts(new) if "mode" in t.lower()]
    # Read once: a GUIDED set afterwards holds.
    n = len(ap.msgs)
    assert ap.command(176, 1, GUIDED).result == 0
    ap.step(10.0)
    assert _hb_modes(ap.msgs[n:]) == [GUIDED]


def test_mode_switch_follows_a_moved_rc_channel(ap):
    ap.step(3.0)
    ap.send(m.MAVLink_param_set_message(1, 1, b"SIM_RCIN5", 1700, m.MAV_PARAM_TYPE_INT16))
    got = ap.step(0.1)
    assert LOITER not in _hb_modes(got)                   # debounce: 200 ms
    got = ap.step(0.5)
    assert _hb_modes(got) == [LOITER]                     # 1700 = position 5 = FLTMODE5
    # RC_CHANNELS_OVERRIDE from our GCS (SYSID_MYGCS 255): 1100 = FLTMODE1 (CIRCLE) ...
    ap.send(m.MAVLink_rc_channels_override_message(1, 1, 0xFFFF, 0xFFFF, 0xFFFF, 0xFFFF, 1100,
                                                   0xFFFF, 0xFFFF, 0xFFFF))
    got = ap.step(1.0)
    assert _hb_modes(got)[-1] == CIRCLE
    ap.command(511, 65, 2e5)
    ap.step(0.3)
    assert ap.last("RC_CHANNELS").chan5_raw == 1100 and ap.last("RC_CHANNELS").chancount == 8
    # ... until RC_OVERRIDE_TIME (3 s) passes: back to the receiver's 1700.
    got = ap.step(2.5)
    assert _hb_modes(got)[-1] == LOITER and ap.last("RC_CHANNELS").chan5_raw == 1700


def test_rc_override_from_another_sysid_is_ignored(ap_fleet):
    g = Gcs(ap_fleet, sysid=42)
    g.step(3.0)
    g.send(m.MAVLink_rc_channels_override_message(1, 1, 0, 0, 0, 0, 1100, 0, 0, 0))
    got = g.step(1.0)
    assert CIRCLE not in _hb_modes(got)
    g.close()


def test_get_home_before_home_fails(ap):
    ap.step(3.0)
    assert ap.command(410).result == 4                    # no home yet
    assert ap.command(512, 242).result == 0 and ap.last("HOME_POSITION") is None
    ap.step(18.0)
    assert ap.command(410).result == 0
    ap.step(0.1)
    assert ap.last("HOME_POSITION") is not None and ap.last("GPS_GLOBAL_ORIGIN") is not None


# ---- start-up clients ---------------------------------------------------------------------

def _old_startup(g: Gcs) -> str:
    """What the bridge's old start-up did: first GLOBAL_POSITION_INT, one DO_SET_MODE GUIDED,
    wait up to 5 s for the HEARTBEAT to show it, arm (retrying FAILED), take off."""
    g.command(511, 33, 2.5e5)
    while not any(x.get_type() == "GLOBAL_POSITION_INT" for x in g.msgs):
        g.step(0.1)
        assert g.fleet.sim_time_s < 30
    g.command(176, 1, GUIDED)
    t_end = g.fleet.sim_time_s + 5.0
    while g.last("HEARTBEAT").custom_mode != GUIDED and g.fleet.sim_time_s < t_end:
        g.step(0.1)
    if g.last("HEARTBEAT").custom_mode != GUIDED:
        return "mode timeout"
    while g.command(400, 1).result != 0:
        g.step(1.0)
        assert g.fleet.sim_time_s < 90
    if g.command(22, 0, 0, 0, 0, 0, 0, 10.0).result != 0:
        return "takeoff refused"
    return "ok"


def _careful_startup(g: Gcs) -> str:
    """Wait for the EKF origin, set GUIDED and see it hold for 3 heartbeats (resend if
    overridden), arm (retrying FAILED), take off."""
    while g.last("GPS_GLOBAL_ORIGIN") is None:
        g.step(0.1)
        assert g.fleet.sim_time_s < 60
    held = 0
    while held < 3:
        if g.last("HEARTBEAT").custom_mode != GUIDED:
            g.command(176, 1, GUIDED)
            held = 0
        got = g.step(1.0)
        beats = [x for x in got if x.get_type() == "HEARTBEAT" and x.get_srcSystem() == 1]
        held = held + len(beats) if all(x.custom_mode == GUIDED for x in beats) else 0
    while g.command(400, 1).result != 0:
        g.step(1.0)
        assert g.fleet.sim_time_s < 90
    return "ok" if g.command(22, 0, 0, 0, 0, 0, 0, 10.0).result == 0 else "takeoff refused"


def test_old_startup_fails_against_ardupilot_boot(ap):
    assert _old_startup(ap) == "takeoff refused"
    assert ap.last("HEARTBEAT").custom_mode == STABILIZE
    assert GUIDED in _hb_modes(ap.msgs)          # it did see GUIDED, briefly


def test_old_startup_still_works_against_fast_boot(gcs):
    assert _old_startup(gcs) == "ok"


def test_careful_startup_flies_against_ardupilot_boot(ap):
    assert _careful_startup(ap) == "ok"
    ap.command(511, 32, 2e5)
    ap.step(12.0)
    assert ap.last("HEARTBEAT").custom_mode == GUIDED
    assert ap.last("LOCAL_POSITION_NED").z == pytest.approx(-10.0, abs=0.5)


# ---- selection ----------------------------------------------------------------------------

def test_boot_profile_selection_and_timing_params():
    with pytest.raises(FleetError):
        MockFleet(1, base_port=0, lockstep=True, boot="slow")
    f = MockFleet(1, base_port=0, lockstep=True, boot="ardupilot",
                  param_overrides={"SIM_ORIGIN_TIME": 12.0})
    p = f.vehicles[0].params
    assert (p["SIM_BOOT_TIME"], p["SIM_GPS_TIME"], p["SIM_ORIGIN_TIME"], p["SIM_EKF_TIME"]) == \
        pytest.approx((2.4, 10.2, 12.0, 41.7))
    assert MockFleet(1, base_port=0, lockstep=True).vehicles[0].params["SIM_EKF_TIME"] == 2.0


def test_cli_boot_flag(capsys):
    assert mock_main(["--boot", "slow"]) == 2
    assert "--boot" in capsys.readouterr().err


# ---- power-up (found comparing the mock with the real binary) -------------------------------

def test_powers_up_when_serial0_gets_a_client(ap_fleet):
    ap_fleet.advance(30.0)                                # nobody connected: still off
    s1 = Gcs(ap_fleet, serial=1)
    s1.step(3.0)
    assert not s1.msgs                                    # SERIAL1 alone does not boot it
    g = Gcs(ap_fleet)
    g.command(511, 33, 2.5e5)
    got = g.step(3.0)
    hb = [x for x in got if x.get_type() == "HEARTBEAT"]
    assert hb[0].system_status == m.MAV_STATE_BOOT        # booting, not 33 s into a boot
    gpi = [x for x in got if x.get_type() == "GLOBAL_POSITION_INT"]
    assert 2.4 <= _t(gpi[0]) <= 2.5 and (gpi[0].lat, gpi[0].lon) == (0, 0)
    assert "ArduPilot Ready" in s1.texts(s1.step(0.1) + s1.msgs)
    g.close()
    s1.close()


def test_realtime_boot_is_not_compressed_into_a_burst():
    import socket
    import time
    f = MockFleet(1, base_port=0, lockstep=False, speedup=5.0, boot="ardupilot")
    f.start()
    try:
        time.sleep(1.0)                                   # the loop runs before anyone connects
        mav = m.MAVLink(None, srcSystem=255, srcComponent=190)
        mav.robust_parsing = True
        sock = socket.create_connection(("127.0.0.1", f.endpoints()[0]["serial0_port"]), timeout=5)
        t0 = time.monotonic()
        ready_at = None
        while ready_at is None and time.monotonic() - t0 < 5.0:
            for x in mav.parse_buffer(sock.recv(65536)) or []:
                if x.get_type() == "STATUSTEXT" and x.text == "ArduPilot Ready":
                    ready_at = time.monotonic() - t0
        sock.close()
        # 2.4 s of vehicle time at 5x is 0.48 s after the connection, not at once.
        assert ready_at is not None and 0.35 <= ready_at <= 2.0
    finally:
        f.close()


def _prearm_bits(x) -> tuple[bool, bool, bool]:
    return (bool(x.onboard_control_sensors_present & PREARM), bool(x.onboard_control_sensors_enabled & PREARM),
            bool(x.onboard_control_sensors_health & PREARM))


def test_arming_checks_off_as_arducopter():
    """ARMING_CHECK 0, measured on ArduCopter 4.7 SITL: SYS_STATUS's pre-arm bit present only (never
    enabled or healthy, armed or not); GUIDED still refused without a position estimate (a
    mandatory check), "PreArm: ..." still shown at 30 s; arming warns that the checks are off."""
    fleet = MockFleet(1, base_port=0, lockstep=True, boot="ardupilot", param_overrides={"ARMING_CHECK": 0})
    fleet.start()
    g = Gcs(fleet)
    try:
        g.command(511, m.MAVLINK_MSG_ID_SYS_STATUS, 5e5)
        g.step(3.0)
        assert g.command(176, 1, GUIDED).result == 0
        got = g.step(27.5)
        assert g.command(400, 1).result == 4
        assert _arm_texts(g, g.msgs[-5:]) == ["Arm: Need Position Estimate"]
        assert "PreArm: Need Position Estimate" in g.texts(got)
        got += g.step(12.0)  # the EKF uses GPS at 41.7 s
        before = len(g.msgs)
        assert g.command(400, 1).result == 0
        texts = g.texts(g.msgs[before:])
        assert texts.index("Warning: Arming Checks Disabled") < texts.index("Arming motors")
        got += g.step(2.0)
        bits = {_prearm_bits(x) for x in got if x.get_type() == "SYS_STATUS"}
        assert bits == {(True, False, False)}
    finally:
        g.close()
        fleet.close()


def test_pre_arm_bit_is_healthy_while_armed(ap):
    """GCS::update_sensor_status_flags: healthy when armed or the checks pass."""
    ap.command(511, m.MAVLINK_MSG_ID_SYS_STATUS, 5e5)
    ap.step(3.0)
    ap.command(176, 1, GUIDED)
    ap.step(40.0)
    assert ap.command(400, 1).result == 0
    got = ap.step(2.0)
    assert {_prearm_bits(x) for x in got if x.get_type() == "SYS_STATUS"} == {(True, True, True)}
