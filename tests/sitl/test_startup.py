"""The bridge's start-up against the mock's ArduCopter-like boot (the old one fails there: see
tests/mock_autopilot/test_boot.py::test_old_startup_fails_against_ardupilot_boot).

The mock boots as ArduCopter SITL was measured to: zeros in GLOBAL_POSITION_INT, a GPS position at
~10 s, the EKF origin at ~20 s, GUIDED armable at ~42 s, and the flight-mode RC channel read once
0.2 s after "ArduPilot Ready", silently replacing a GUIDED set before it.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from bridge.config import scenario_from_dict
from bridge.run.geometry import geodetic_origin
from bridge.sitl.engine import run_sitl
from bridge.sitl.mavlink import codec
from bridge.sitl.mavlink.link import connect
from bridge.sitl.vehicle.client import VehicleClient, drive
from bridge.sitl.vehicle.connection import ClientConfig
from bridge.sitl.vehicle.errors import LinkTimeout
from mock_autopilot.geodesy import GeoOrigin
from mock_autopilot.modes import CopterMode

pytestmark = pytest.mark.e2e


def _client(fleet, source: str, **cfg) -> VehicleClient:
    link = connect(str(fleet.endpoints()[0]["serial0"]), codec.PLANNER_SYSID, codec.PLANNER_COMPID,
                   lambda: fleet.sim_time_s)
    return VehicleClient(link, lambda: fleet.sim_time_s, ClientConfig(position_source=source, **cfg))


@pytest.mark.parametrize("source", ["local", "global"])
def test_careful_start_up_waits_for_the_ekf_and_holds_guided(ap_fleet, source):
    client = _client(ap_fleet, source)
    drive([client.prepare()], lambda: ap_fleet.advance(0.1))
    assert client.mode == CopterMode.GUIDED and client.armed and client.altitude_m >= 9.5
    # it waited for the EKF origin (20 s) and GUIDED arming (~42 s), never taking the zeros for a fix
    assert client.home_known and ap_fleet.sim_time_s > 40.0
    assert np.hypot(*client.position_ned_m[:2]) < 1.0  # at the origin, not 3,900 km away at lat 0
    client.link.close()


def test_a_flight_mode_switch_moved_during_start_up_is_undone(ap_fleet):
    client = _client(ap_fleet, "global")
    task = client.prepare()
    moved = []

    def tick() -> None:
        ap_fleet.advance(0.1)
        # a pilot flicks the mode switch (RC 5 to position 5, LOITER) once GUIDED has been set
        if client.mode == CopterMode.GUIDED and not moved:
            client.link.send(m.MAVLink_param_set_message(1, 1, b"SIM_RCIN5", 1700, m.MAV_PARAM_TYPE_INT16))
            moved.append(ap_fleet.sim_time_s)

    drive([task], tick)
    assert moved and client.mode == CopterMode.GUIDED and client.altitude_m >= 9.5
    assert any("replaced GUIDED" in t for t in client.statustext)  # it saw LOITER and set GUIDED again
    client.link.close()


def test_timeouts_say_what_they_waited_for_and_what_they_saw(ap_fleet):
    client = _client(ap_fleet, "global", ready_timeout_s=5.0)  # the EKF origin comes at ~20 s
    with pytest.raises(LinkTimeout) as exc:
        drive([client.prepare()], lambda: ap_fleet.advance(0.1))
    text = str(exc.value)
    assert "EKF origin" in text and "mode STABILIZE" in text and "no position yet" in text
    client.link.close()


@pytest.mark.parametrize("source", ["local", "global"])
def test_a_sitl_run_against_the_realistic_boot_flies_its_mission(source):
    sc = scenario_from_dict({"seed": 2, "steps": 20, "engine": "sitl", "uav": {"mobility": "multicopter"},
                             "ground": {"n_agents": 40}, "planner": {"kind": "relay"}, "output": {"plots": False},
                             "sitl": {"mock_base_port": 0, "mock_boot": "ardupilot", "position_source": source}})
    r = run_sitl(sc)
    assert r.steps_done == 20 and not r.partial and not r.extra["events"], r.extra
    assert geodetic_origin(sc) == GeoOrigin()


def test_arming_checks_off_start_up_does_not_wait_for_a_pre_arm_bit_that_never_comes():
    """ARMING_CHECK 0 (a common SITL setting): ArduCopter then reports the pre-arm bit present but
    neither enabled nor healthy, armed or not (measured). The client used to wait ``arm_timeout_s``
    (90 s of vehicle time) for it before arming; it must arm as soon as the vehicle can (~42 s)."""
    from mock_autopilot.fleet import MockFleet

    fleet = MockFleet(1, base_port=0, lockstep=True, boot="ardupilot", param_overrides={"ARMING_CHECK": 0})
    fleet.start()
    try:
        client = _client(fleet, "global")
        drive([client.prepare()], lambda: fleet.advance(0.1))
        assert client.armed and client.altitude_m >= 9.5 and client.prearm_ok is None
        assert fleet.sim_time_s < 60.0, fleet.sim_time_s
        assert "Warning: Arming Checks Disabled" in client.statustext
        client.link.close()
    finally:
        fleet.close()


@pytest.mark.parametrize("run_speedup, fails", [(10.0, False), (5.0, True)])
def test_the_speed_up_check_of_external_autopilots_is_right_at_10x(run_speedup, fails):
    """Four mocks in their own process at --speedup 10 (`survnet mock`), flown with --autopilot:
    the start-up's clock check read 13-18x for them (its window, 0.5 wall s at 10x, was no longer
    than the lag of the first clock message read) and refused the run. A real mismatch still fails."""
    mock = subprocess.Popen([str(Path(sys.executable).parent / "survnet"), "mock", "--instances", "4",
                             "--base-port", "0", "--speedup", "10"], stdout=subprocess.PIPE, text=True)
    try:
        urls = [re.search(r"(tcp:\S+) \(SERIAL0\)", mock.stdout.readline()).group(1) for _ in range(4)]
        time.sleep(3.0)  # as a user would start it, then the run (its clock has been running for a while)
        sc = scenario_from_dict({"seed": 2, "steps": 10, "engine": "sitl", "uav": {"mobility": "multicopter"},
                                 "ground": {"n_agents": 40}, "output": {"plots": False},
                                 "sitl": {"autopilots": ",".join(urls), "speedup": run_speedup,
                                          "position_source": "global"}})
        r = run_sitl(sc)
    finally:
        mock.kill()
        mock.wait()
    if fails:
        assert r.partial and "started at --speedup 10" in r.extra["failure"], r.extra
        assert "sitl.speedup is 5" in r.extra["failure"], r.extra
    else:
        assert r.steps_done == 10 and not r.partial, r.extra


def _external_run(urls, speedup, steps=5, **sitl):
    sc = scenario_from_dict({"seed": 2, "steps": steps, "engine": "sitl", "uav": {"mobility": "multicopter",
                                                                                   "n_uavs": len(urls)},
                             "ground": {"n_agents": 40}, "output": {"plots": False},
                             "sitl": {"autopilots": ",".join(urls), "speedup": speedup, "position_source": "global",
                                      **sitl}})
    return run_sitl(sc)


@pytest.mark.parametrize("runs_at", [7, 2])
def test_an_autopilot_slower_than_sitl_speedup_starts_with_a_warning_and_flies(runs_at):
    """A SITL falls behind its --speedup on a loaded machine (7.1x at 10 was refused before; 4
    ArduCopter SITLs at 10x measured 1.6-2.7x at load 9-15 on 2 cores): it says it was started at 10x
    (SIM_SPEEDUP), so the run starts, says the measured rate, and is paced by the vehicle's clock.
    The mock is made that loaded machine: it runs at ``runs_at`` and declares 10."""
    from tests.sitl.mock_process import mock_process

    with mock_process(1, runs_at, "fast", "--set", "SIM_SPEEDUP=10") as mock:
        r = _external_run(mock.serial0, 10.0)
    assert r.steps_done == 5 and not r.partial, r.extra
    slow = [e for e in r.extra["events"] if "runs at" in e]
    assert len(slow) == 1 and f"autopilot 0 runs at {runs_at}" in slow[0] and "below sitl.speedup 10" in slow[0], slow
    assert 0.8 * runs_at < r.extra["autopilot_speedups"][0] < 1.15 * runs_at, r.extra["autopilot_speedups"]


@pytest.mark.parametrize("mock_speedup, run_speedup", [(1, 10), (10, 1)])
def test_a_clear_speedup_mismatch_fails_at_start_up_naming_both_rates(mock_speedup, run_speedup):
    """A SITL started at another --speedup than the scenario's: its SIM_SPEEDUP says so."""
    from tests.sitl.mock_process import mock_process

    with mock_process(1, speedup=mock_speedup) as mock:
        r = _external_run(mock.serial0, float(run_speedup))
    failure = r.extra.get("failure", "")
    assert r.partial and r.steps_done == 0 and failure.startswith("at start-up: VehicleError: "), r.extra
    assert f"autopilot 0 was started at --speedup {mock_speedup} (its SIM_SPEEDUP; it runs at " in failure, failure
    assert f"but sitl.speedup is {run_speedup}" in failure, failure


def test_the_clock_rate_judgement_trusts_a_declared_speed_up_and_falls_back_on_the_band():
    """With SIM_SPEEDUP known, only it decides a mismatch (slow is load, however slow); without it
    (PX4 has no such parameter) a measured rate outside the band is the mismatch; faster than
    declared is a mismatch either way (load cannot make a SITL faster)."""
    from bridge.sitl.pacing import judge_clock_rate
    from bridge.sitl.vehicle.errors import VehicleError

    assert "runs at 1.6x real time, below sitl.speedup 10" in judge_clock_rate(0, 0.16, 10.0, 10.0)
    assert judge_clock_rate(0, 1.0, 10.0, 10.0) is None
    with pytest.raises(VehicleError, match="was started at --speedup 1 .* but sitl.speedup is 10"):
        judge_clock_rate(0, 0.1, 10.0, 1.0)
    with pytest.raises(VehicleError, match="runs at 1x real time but sitl.speedup is 10"):
        judge_clock_rate(0, 0.1, 10.0, None)
    with pytest.raises(VehicleError, match="runs at 20x real time but sitl.speedup is 10"):
        judge_clock_rate(0, 2.0, 10.0, 10.0)
    assert "below sitl.speedup 10" in judge_clock_rate(0, 0.5, 10.0, None)


def test_the_clock_rate_starts_from_the_freshest_sample_not_a_stale_first_one(monkeypatch):
    """The first clock message read can be seconds old (it waited in the socket, or came in a burst
    of an autopilot catching up): measured from it, a mock at 10x read 12.6-16x on a loaded machine.
    Here the autopilot runs exactly at sitl.speedup (rate 1) and its first message is 5 vehicle s old."""
    from bridge.sitl.vehicle import connection as vc

    wall = [100.0]
    monkeypatch.setattr(vc.time, "monotonic", lambda: wall[0])
    engine = lambda: (wall[0] - 100.0) * 10.0 + 20.0  # noqa: E731 - the engine clock at 10x
    client = VehicleClient(None, engine, ClientConfig())
    mav = m.MAVLink(None, srcSystem=1)

    def arrive(boot_s: float) -> None:
        msg = m.MAVLink_system_time_message(0, int(boot_s * 1000))
        msg.pack(mav)  # (sets its source system, as received)
        client.handle([msg])

    arrive(15.0)  # read at engine 20 s, sent at 15 s
    for _ in range(100):  # then fresh ones every 0.05 wall s (0.5 vehicle s), 5 wall s in all
        wall[0] += 0.05
        arrive(engine())
    assert client.clock_rate() is not None and abs(client.clock_rate() - 1.0) < 0.01, client.clock_rate()


@pytest.mark.parametrize("flag", ["--ardupilot", "--px4"])
def test_a_sitl_binary_that_exits_at_once_is_a_clear_failure_not_a_traceback(flag, tmp_path, capsys):
    """A launched SITL that dies before it listens (a wrong binary, a missing library) failed start-up
    before the world's servers existed, and reporting the run raised AttributeError ('SitlRun'
    object has no attribute 'radio'): a traceback. Now: the launcher's reason, exit 1, partial."""
    import json

    from bridge.cli import main

    (tmp_path / "build" / "bin").mkdir(parents=True)
    (tmp_path / "build" / "etc").mkdir()  # PX4's build tree: etc/ beside bin/
    fake = tmp_path / "build" / "bin" / "fake_sitl"
    fake.write_text("#!/bin/sh\nexit 1\n")
    fake.chmod(0o755)
    out = tmp_path / "run"
    rc = main(["run", "scenarios/paper_boids.yaml", "--steps", "5", "--set", "uav.n_uavs=1", flag, str(fake),
               "--out", str(out), "--quiet", "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err
    assert "run failed at start-up: LaunchError:" in err and "failed 3 starts" in err
    assert json.loads((out / "summary.json").read_text())["partial"] is True


def test_an_operation_without_a_battery_monitor_stops_at_start_up_saying_so():
    """ArduCopter with BATT_MONITOR 0 (the firmware's default, and what survnet's own SITL defaults
    left it at) sends no BATTERY_STATUS: an operation then flew on a pack it took for full forever,
    and no relief ever came, in a run that said it was complete. Now start-up stops, naming it."""
    from mock_autopilot.fleet import MockFleet

    fleet = MockFleet(1, base_port=0, lockstep=True, boot="fast", param_overrides={"BATT_MONITOR": 0})
    fleet.start()
    try:
        client = _client(fleet, "global", battery_rate_hz=1.0)
        with pytest.raises(LinkTimeout, match="BATTERY_STATUS .*BATT_MONITOR 4"):
            drive([client.prepare()], lambda: fleet.advance(0.1))
        assert not client.armed  # it never went up on an unknown pack
        client.link.close()
    finally:
        fleet.close()
    with_monitor = MockFleet(1, base_port=0, lockstep=True, boot="fast")
    with_monitor.start()
    try:
        client = _client(with_monitor, "global", battery_rate_hz=1.0)
        drive([client.prepare()], lambda: with_monitor.advance(0.1))
        assert client.armed and client.battery_consumed_mah is not None
        client.link.close()
    finally:
        with_monitor.close()
