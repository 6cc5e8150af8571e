"""The PX4 profile of the mock (MockFleet(firmware="px4")), over loopback UDP in lockstep.

Each behaviour is PX4 v1.15.2 SIH's as measured (../shared/px4/README.md, docs/MOCK_AUTOPILOT.md
"PX4 profile") or as its source does it (mock_autopilot/px4/*.py say where).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from mock_autopilot import MockFleet
from mock_autopilot.px4 import modes
from tests.mock_autopilot.px4_gcs import Px4Gcs, custom_mode

pytestmark = pytest.mark.e2e
POSCTL, AUTO, OFFBOARD = 3, 4, 6
TAKEOFF, LOITER, LAND = 2, 3, 6


@pytest.fixture
def px4():
    fleets = []

    def make(n: int = 1, exact_height: bool = True, **kw) -> MockFleet:
        """``exact_height``: EKF2's height wander off (SIM_HGT_WANDER 0), for the flight's own figures."""
        if exact_height:
            kw["param_overrides"] = {"SIM_HGT_WANDER": 0.0, **kw.get("param_overrides", {})}
        f = MockFleet(n, base_port=0, lockstep=True, firmware="px4", **kw)
        f.start()
        fleets.append(f)
        return f
    yield make
    for f in fleets:
        f.close()


def gcs(fleet, **kw) -> Px4Gcs:
    g = Px4Gcs(fleet, **kw)
    g.step(0.1)
    return g


def test_heartbeat_identity_modes_and_status_through_boot(px4):
    g = Px4Gcs(px4())
    g.step(1.0)
    assert g.last("HEARTBEAT") is None              # MAVLink starts at ~1.5 s (measured 1.3-2.3)
    g.step(1.5)
    hb = g.last("HEARTBEAT")
    assert (hb.autopilot, hb.type, hb.get_srcSystem()) == (m.MAV_AUTOPILOT_PX4, m.MAV_TYPE_QUADROTOR, 1)
    # AUTO.LOITER (UserModeIntention's initial mode), custom flag + auto + guided + stabilize,
    # system_status UNINIT while the preflight checks fail
    assert (hb.custom_mode, hb.base_mode, hb.system_status) == (custom_mode(AUTO, LOITER), 29, 0)
    g.wait_armable()
    g.step(1.1)
    assert g.last("HEARTBEAT").system_status == m.MAV_STATE_STANDBY
    assert g.command(400, 1).result == 0
    g.step(1.1)
    hb = g.last("HEARTBEAT")
    assert (hb.base_mode, hb.system_status) == (29 | 128, m.MAV_STATE_ACTIVE)   # armed: ACTIVE on the ground too


def test_mode_numbers_and_do_set_mode_decoding():
    assert modes.custom_mode(modes.NavState.POSCTL) == 3 << 16
    assert modes.custom_mode(modes.NavState.AUTO_TAKEOFF) == (4 << 16) | (2 << 24)
    assert modes.custom_mode(modes.NavState.DESCEND) == modes.custom_mode(modes.NavState.AUTO_LAND)
    assert modes.custom_mode(modes.NavState.AUTO_MISSION) == 67371008   # what ArduPilot's GUIDED (4) asks for
    decode = modes.nav_state_for_set_mode
    assert decode(1, 6, 0) == modes.NavState.OFFBOARD
    assert decode(1, 4, 0) == modes.NavState.AUTO_MISSION and decode(1, 4, 3) == modes.NavState.AUTO_LOITER
    assert decode(1, 4, 99) == modes.UNSUPPORTED_AUTO
    assert decode(0, 6, 0) is None                                      # no custom flag, no base flags
    assert decode(m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | m.MAV_MODE_FLAG_GUIDED_ENABLED, 0, 0) == modes.NavState.POSCTL
    assert modes.to_uint8(float("nan")) == 0 and modes.to_uint8(257.0) == 1
    assert modes.base_mode(modes.NavState.POSCTL, True, False) == 1 | 64 | 16 | 128
    assert modes.base_mode(modes.NavState.OFFBOARD, False, False) == 1
    assert modes.base_mode(modes.NavState.OFFBOARD, True, True) == 1 | 16 | 128


def test_arming_refused_for_35_s_then_accepted_and_fast_boot_for_sweeps(px4):
    g = gcs(px4())
    g.step(2.0)
    results = []
    while g.fleet.sim_time_s < 40.0:
        results.append((round(g.fleet.sim_time_s), g.command(400, 1).result))
        if results[-1][1] == 0:
            break
        g.step(1.0)
    refused = [t for t, r in results if r != 0]
    assert {r for _, r in results[:-1]} == {m.MAV_RESULT_TEMPORARILY_REJECTED}
    assert 33 <= refused[-1] < results[-1][0] <= 38                      # measured 34-38 s
    assert any("Arming denied" in t for t in g.texts())                   # (a GCS is connected here)
    # fast boot: an explicit switch
    f = MockFleet(1, base_port=0, lockstep=True, firmware="px4", boot="fast")
    f.start()
    try:
        g2 = gcs(f)
        g2.step(2.0)
        assert g2.command(400, 1).result == 0
    finally:
        f.close()


def test_no_statustext_without_a_gcs_heartbeat(px4):
    g = gcs(px4(boot="fast"), gcs_heartbeat=False)
    g.step(0.5)
    assert g.command(400, 1).result == 1          # before the checks pass
    g.step(1.0)
    assert g.texts() == []                        # measured: the reason is only in PX4's log


def test_offboard_disarmed_is_accepted_then_arming_is_refused_until_setpoints_stream(px4):
    g = gcs(px4(boot="fast"))
    g.step(3.0)
    assert g.set_mode(OFFBOARD).result == 0
    g.step(1.1)
    assert g.mode() == (OFFBOARD, 0)
    assert g.command(400, 1).result == 1          # OFFBOARD can not run without a setpoint stream
    g.streaming = (0.0, 0.0, 0.0)
    g.step(0.5)
    assert g.command(400, 1).result == 0          # with one it arms
    g.step(1.1)
    assert g.mode() == (OFFBOARD, 0) and g.last("HEARTBEAT").base_mode & 128


def test_offboard_in_the_air_refused_without_setpoints_accepted_with_them(px4):
    g = gcs(px4(boot="fast"))
    g.airborne()
    assert g.set_mode(OFFBOARD).result == m.MAV_RESULT_TEMPORARILY_REJECTED
    g.step(1.2)
    assert g.mode() == (AUTO, LOITER)
    g.streaming = (0.0, 0.0, 0.0)
    g.step(1.5)
    assert g.set_mode(OFFBOARD).result == 0
    g.step(1.2)
    assert g.mode() == (OFFBOARD, 0)
    # setpoints older than COM_OF_LOSS_T (1 s) do not count
    g.streaming = None
    g.set_mode(AUTO, LOITER)
    g.step(1.5)
    assert g.set_mode(OFFBOARD).result == m.MAV_RESULT_TEMPORARILY_REJECTED


def test_offboard_loss_falls_back_to_posctl_descends_lands_and_disarms(px4):
    f = px4(boot="fast")
    g = gcs(f)
    g.airborne()
    g.streaming = (0.0, 0.0, 0.0)
    g.step(1.5)
    assert g.set_mode(OFFBOARD).result == 0
    g.step(2.0)
    v = f.vehicles[0]
    g.streaming = None
    t_last = g.last_setpoint_s
    trace = []
    for _ in range(200):
        g.step(0.1)
        trace.append((f.sim_time_s - t_last, v.nav_state, v.armed, v.landed, -float(f.state.position_ned_m[0, 2])))
    exit_t = next(t for t, nav, *_ in trace if nav != modes.NavState.OFFBOARD)
    assert 1.0 <= exit_t <= 1.2                                   # COM_OF_LOSS_T 1 s (measured 0.8-1.0)
    assert {nav for t, nav, armed, *_ in trace if t >= exit_t and armed} == {modes.NavState.POSCTL}
    hb_after = [x for x in g.msgs if x.get_type() == "HEARTBEAT" and x.base_mode & 128][-1]
    assert ((hb_after.custom_mode >> 16) & 0xFF, hb_after.system_status) == (POSCTL, m.MAV_STATE_CRITICAL)
    # no RC: the position task can not run, PX4's Descend task comes down at MPC_LAND_SPEED
    alts = [(t, a) for t, _, _, _, a in trace if exit_t + 1.5 <= t <= exit_t + 3.0]
    rate = (alts[0][1] - alts[-1][1]) / (alts[-1][0] - alts[0][0])
    assert rate == pytest.approx(0.7, abs=0.1)                   # (measured 0.61-0.73)
    landed_t = next(t for t, _, armed, landed, _ in trace if landed and t > exit_t)
    disarm_t = next(t for t, _, armed, *_ in trace if not armed)
    assert disarm_t - landed_t == pytest.approx(2.0, abs=0.15)   # COM_DISARM_LAND
    g.step(1.2)
    assert g.mode() == (OFFBOARD, 0)                              # disarmed: the intended mode again


def test_takeoff_default_altitude_then_loiter_land_and_disarm(px4):
    f = px4(boot="fast")
    g = gcs(f)
    g.wait_armable()
    assert g.command(400, 1).result == 0
    t0 = f.sim_time_s
    assert g.command(22, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result == 0
    g.step(1.2)
    assert g.mode() == (AUTO, TAKEOFF)
    assert any("Using default takeoff altitude: 2.5 m" in t for t in g.texts())
    while g.mode() != (AUTO, LOITER):
        g.step(0.1)
        assert f.sim_time_s - t0 < 20
    g.step(4.0)
    assert g.altitude() == pytest.approx(2.5, abs=0.1)            # MIS_TAKEOFF_ALT
    assert g.last("EXTENDED_SYS_STATE").landed_state == m.MAV_LANDED_STATE_IN_AIR
    assert g.command(21).result == 0
    g.step(1.2)
    assert g.mode() == (AUTO, LAND)
    assert g.last("EXTENDED_SYS_STATE").landed_state == m.MAV_LANDED_STATE_LANDING
    for _ in range(300):
        g.step(0.1)
        if not g.last("HEARTBEAT").base_mode & 128:
            break
    assert not f.vehicles[0].armed and g.altitude() == pytest.approx(0.0, abs=0.05)
    g.step(1.2)
    assert g.mode() == (AUTO, LOITER)          # after AUTO.LAND (which prevents arming): the last armable mode


def test_land_while_flying_descends_at_once_and_returns_to_where_it_began(px4):
    """Land::on_activation takes the position where AUTO.LAND began as the land point and the
    descent starts at once (real PX4 v1.15.2 SIH, LAND at 2.3 m/s from 10 m: descending within
    0.2 s, disarmed 25-26 s later). The mock braked to a stop first: 17 s before it went down."""
    f = px4(boot="fast")
    g = gcs(f)
    g.airborne(10.0)
    g.streaming = (2.0, 0.0, 0.0)
    g.step(1.5)
    assert g.set_mode(OFFBOARD).result == 0
    g.step(4.0)
    start = f.state.position_ned_m[0].copy()
    assert np.hypot(*f.state.velocity_ned_m_s[0, :2]) > 1.5
    g.streaming = None
    assert g.set_mode(AUTO, LAND).result == 0
    t0, trace = f.sim_time_s, []
    while f.vehicles[0].armed and f.sim_time_s - t0 < 60:
        g.step(0.1)
        trace.append((f.sim_time_s - t0, -float(f.state.position_ned_m[0, 2])))
    h0 = trace[0][1]
    assert next(t for t, h in trace if h < h0 - 0.3) <= 1.5          # going down within a second or so
    assert trace[-1][0] <= 30.0                                       # disarmed (real: 25-26 s)
    end = f.state.position_ned_m[0]
    assert np.hypot(*(end[:2] - start[:2])) <= 4.0                    # back near where LAND began


def test_takeoff_to_a_given_amsl_altitude_and_never_down(px4):
    f = px4(boot="fast")
    g = gcs(f)
    g.airborne(alt_m=6.0)
    g.step(5.0)
    assert g.altitude() == pytest.approx(6.0, abs=0.15)
    home_amsl = g.last("HOME_POSITION").altitude * 1e-3
    assert g.command(22, 0, 0, 0, math.nan, math.nan, math.nan, home_amsl + 1.0).result == 0
    g.step(4.0)
    assert g.altitude() == pytest.approx(6.0, abs=0.2)          # "Already higher than takeoff altitude"


def test_return_to_launch_climbs_returns_and_lands(px4):
    f = px4(boot="fast")
    g = gcs(f)
    g.airborne(alt_m=5.0)
    g.streaming = (0.0, 0.0, 0.0)
    g.step(1.5)
    g.set_mode(OFFBOARD)
    g.streaming = (5.0, 0.0, 0.0)
    g.step(8.0)
    g.streaming = (0.0, 0.0, 0.0)
    g.step(3.0)
    far = float(f.state.position_ned_m[0, 0])
    assert far > 25.0
    assert g.command(20).result == 0
    top = 0.0
    for _ in range(1200):
        g.step(0.1)
        top = max(top, g.altitude())
        if not f.vehicles[0].armed:
            break
    assert not f.vehicles[0].armed
    assert top > 15.0                                   # the return altitude (RTL_RETURN_ALT, cone)
    assert abs(float(f.state.position_ned_m[0, 0])) < 1.5


def test_velocity_response_shape_as_measured_on_px4():
    """PX4 v1.15.2 SIH, 0 -> 5 m/s north in OFFBOARD (benchmarks/mock_vs_px4.py, 2026-12-23): 3.95
    m/s at 3 s, 4.26 at 6 s, 4.50 at 10 s (its integrator closes the drag's gap slowly; earlier
    measurements: t63 0.92-0.99 s, 4.43-4.70 m/s, 1.2-2.0 m of altitude drift); 3 m/s from rest
    flies 2.49-2.54 m/s. A first-order lag to the command, ArduCopter's model, is not that."""
    import numpy as np

    from mock_autopilot import dynamics as dyn
    from mock_autopilot import step_response as sr
    from mock_autopilot.px4.flight import PX4_BASE
    p = PX4_BASE

    def at(trace, t_s: float) -> float:
        return float(np.interp(t_s, trace.t_s, trace.v_m_s))
    s5 = sr.simulate_step(p, 0.0, 5.0, duration_s=12.0)
    t63 = float(s5.t_s[np.argmax(s5.v_m_s >= 0.632 * 5.0)])
    assert 0.75 <= t63 <= 1.0
    assert 3.85 <= at(s5, 3.0) <= 4.1 and 4.15 <= at(s5, 6.0) <= 4.4 and 4.4 <= at(s5, 10.0) <= 4.7
    s3 = sr.simulate_step(p, 0.0, 3.0, duration_s=12.0)
    assert 2.45 <= at(s3, 2.0) <= 2.6
    state = dyn.initial_state(np.array([[0.0, 0.0, -20.0]]), params=p)
    climb = []
    for _ in range(100):
        state = dyn.advance(state, dyn.velocity_target(np.array([[5.0, 0.0, 0.0]])), 0.1, p)
        climb.append(-20.0 - float(state.position_ned_m[0, 2]))
    assert 0.7 <= max(climb) <= 2.0                          # the altitude wanders (up, as measured)
    # ArduCopter's model has none of it
    a = dyn.DynamicsParams.from_defaults()
    assert sr.simulate_step(a, 0.0, 5.0).v_m_s[-1] == pytest.approx(5.0, abs=0.02)


def test_malformed_and_nan_input_gets_px4_answers_and_never_crashes(px4):
    f = px4(boot="fast")
    g = gcs(f)
    g.step(3.0)
    assert g.command(176, math.nan, OFFBOARD).result == 0          # (uint8_t)NaN = 0: nothing asked
    assert g.command(176, 1, AUTO, 99).result == 1                 # "Unsupported auto mode"
    assert g.command(400, math.nan).result == 0                    # lroundf(NaN) -> disarm: already
    assert g.command(400, 5.0) is None                             # "Unsupported ARM_DISARM param": no ACK
    assert g.command(31999).result == m.MAV_RESULT_UNSUPPORTED
    assert g.command(511, 0, 1e6).result == m.MAV_RESULT_FAILED    # HEARTBEAT's rate is fixed
    assert g.command(511, 9999, 1e6).result == m.MAV_RESULT_FAILED
    assert g.command(400, 0, target=0).result == m.MAV_RESULT_FAILED
    assert g.command(m.MAV_CMD_DO_CHANGE_SPEED, 1, 5) is None      # taken by the navigator: no ACK
    g.send(m.MAVLink_command_long_message(1, 1, 22, 0, 0, 0, 0, 0, 2**31 - 1, 2**31 - 1, 5))
    g.step(0.1)
    assert g.acks_for(22)[-1].result == m.MAV_RESULT_DENIED        # INT32_MAX in a COMMAND_LONG
    g.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 3527, 0, 0, 0, math.nan, math.nan,
                                                           math.nan, 0, 0, 0, 0, 0))
    g.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, 7, 3527, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0))
    g.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 3527 & ~(7 << 6) | 512, 0, 0, 0,
                                                           1, 0, 0, 1, 0, 0, 0, 0))
    g.send_raw(b"\xfd\x09junk" * 50 + bytes(range(253)))   # (no cut frame at the end)
    g.step(1.0)
    texts = " ".join(g.texts())
    assert "SET_POSITION_TARGET_LOCAL_NED invalid" in texts
    assert "coordinate frame 7 unsupported" in texts and "force not supported" in texts
    assert f.vehicles[0].offboard.last_us is None                  # none of them counted as a setpoint
    g.airborne()
    g.streaming = (math.inf, 1e30, math.nan)
    g.step(1.5)
    assert g.set_mode(OFFBOARD).result == 0
    g.step(2.0)
    pos = f.state.position_ned_m[0]
    assert all(math.isfinite(x) for x in pos) and f.vehicles[0].handler_errors == 0
    assert g.last("HEARTBEAT") is not None


def test_udp_links_as_px4_sitl_send_to_the_offboard_port_unasked():
    """Instance N sends to remote_base + N from the start, listens on local_base + N, and answers
    whoever sends to it first; sysid N+1."""
    import socket

    from mock_autopilot.px4.link import Px4Ports
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    base = _consecutive_free_udp_ports(socks)
    f = MockFleet(2, base_port=0, lockstep=True, firmware="px4",
                  px4_ports=Px4Ports(0, base, 0, None, gcs=False))
    f.start()
    try:
        f.advance(2.0)
        for n, s in enumerate(socks):
            s.settimeout(1.0)
            data, addr = s.recvfrom(65536)
            msgs = m.MAVLink(None).parse_buffer(data)
            assert msgs[0].get_srcSystem() == n + 1
            assert addr[1] == f.endpoints()[n]["offboard_port"]
        assert f.endpoints()[1]["offboard_remote"] == f"udp:127.0.0.1:{base + 1}"
        # the first sender becomes the partner
        other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        other.bind(("127.0.0.1", 0))
        other.sendto(m.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(m.MAVLink(None, 255, 190)),
                     ("127.0.0.1", f.endpoints()[0]["offboard_port"]))
        f.advance(1.5)
        other.settimeout(1.0)
        assert other.recvfrom(65536)[0]
        other.close()
    finally:
        f.close()
        for s in socks:
            s.close()


def _consecutive_free_udp_ports(socks) -> int:
    """Bind ``socks`` to consecutive free UDP ports on 127.0.0.1; the first port."""
    for _ in range(50):
        probe = socket_bind_free()
        base = probe.getsockname()[1]
        probe.close()
        try:
            for k, s in enumerate(socks):
                s.bind(("127.0.0.1", base + k))
            return base
        except OSError:
            for s in socks:
                s.close()
            import socket
            socks[:] = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in socks]
    raise RuntimeError("no consecutive free UDP ports")


def socket_bind_free():
    import socket
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s


def test_an_ardupilot_style_startup_fails_against_the_px4_profile_and_the_px4_way_flies(px4):
    """What survnet's ArduPilot start-up does (GUIDED by number, arm, NAV_TAKEOFF, setpoints after)
    against PX4 (issue 21: "waiting for mode GUIDED (last: mode 67371008)"), and the same with
    OFFBOARD but no setpoints before it; then the PX4 way (setpoints first) flies."""
    g = gcs(px4())
    g.wait_armable()
    # ArduPilot's GUIDED is custom mode 4: PX4 reads param2 4 as AUTO with sub mode 0 = MISSION
    assert g.command(176, 1, 4).result == 0
    g.step(3.0)
    assert g.last("HEARTBEAT").custom_mode == 67371008 != 4       # the mode an ArduPilot client waits for never comes
    assert g.command(400, 1).result == 1                          # and arming there is refused (no mission)
    # OFFBOARD first, setpoints only after arming and takeoff (ArduPilot's order): refused
    assert g.set_mode(OFFBOARD).result == 0
    assert g.command(400, 1).result == 1
    assert g.command(22, 0, 0, 0, 0, 0, 0, 10).result == 0        # (a mode change: accepted disarmed)
    g.step(1.2)
    assert g.mode() == (AUTO, TAKEOFF) and not g.last("HEARTBEAT").base_mode & 128
    # the PX4 way: a takeoff, then setpoints streaming before OFFBOARD
    g.airborne()
    g.streaming = (0.0, 0.0, 0.0)
    g.step(1.0)
    assert g.set_mode(OFFBOARD).result == 0
    g.streaming = (2.0, 0.0, 0.0)
    g.step(3.0)
    assert g.mode() == (OFFBOARD, 0) and g.last("LOCAL_POSITION_NED").vx > 1.2


def test_the_height_estimate_wanders_on_the_ground_as_px4_sih_s_and_home_follows_it(px4):
    """Measured on PX4 v1.15.2 SIH at rest, cold, 70 s: LOCAL_POSITION_NED z within +-0.7 m, vz
    within +-0.35 m/s, HOME_POSITION's altitude moving with it while disarmed; a mock that read 0.00
    hid survnet's takeoff check measuring 'left the ground' from 0 (profile_px4.fly_up)."""
    f = px4(boot="fast", exact_height=False)
    g = gcs(f)
    zs, vzs, homes = [], [], set()
    for _ in range(70):
        g.step(1.0)
        zs.append(g.last("LOCAL_POSITION_NED").z)
        vzs.append(g.last("LOCAL_POSITION_NED").vz)
        if g.last("HOME_POSITION") is not None:
            homes.add(round(g.last("HOME_POSITION").altitude * 1e-3, 2))
    assert 0.15 < max(abs(z) for z in zs) < 1.2 and max(abs(v) for v in vzs) < 0.6
    assert float(np.std(zs)) > 0.05                 # it moves, not a fixed offset
    assert len(homes) > 1                           # home re-set from the estimate while disarmed
    assert f.state.position_ned_m[0, 2] == 0.0      # the vehicle itself sits on the ground
