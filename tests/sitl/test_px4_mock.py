"""The sitl engine against the bundled mock's PX4 v1.15.2 profile (issue 21): firmware told from the
HEARTBEAT, PX4's health gate, OFFBOARD entered PX4's way and left by PX4 itself, mixed fleets."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.cli import main
from bridge.config import scenario_from_dict
from bridge.run.loop import RunHooks
from bridge.sitl.engine import SitlRun, run_sitl
from bridge.sitl.faults import Faults
from bridge.sitl.mavlink.link import connect
from bridge.sitl.mavlink.tlog import read_tlog
from bridge.sitl.vehicle.client import VehicleClient, drive
from bridge.sitl.vehicle.connection import ClientConfig
from bridge.sitl.vehicle.errors import CommandRejected
from bridge.sitl.vehicle.firmware import FlightMode
from bridge.sitl.vehicle.profile_px4 import split
from mock_autopilot import MockFleet
from mock_autopilot.px4.link import Px4Ports
from tests.sitl.external_world import start_world_and_planners

pytestmark = pytest.mark.e2e
BOIDS = "scenarios/paper_boids.yaml"


def _scenario(n: int, steps: int, firmware, **sitl) -> object:
    return scenario_from_dict({"seed": 4, "steps": steps, "engine": "sitl", "ground": {"n_agents": 30},
                               "uav": {"n_uavs": n}, "planner": {"kind": "relay"}, "output": {"plots": False},
                               "sitl": {"firmware": firmware, "mock_base_port": 0, **sitl}})


def _tlog(path) -> list:
    """Every message of a tlog, decoded."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return [m for _, frame in read_tlog(path) for m in parser.parse_buffer(frame) or []]


def test_px4_profile_mocks_fly_the_mission_in_offboard_after_the_measured_health_gate(tmp_path):
    """Cold PX4 boot (ARM refused ~36 s): refusals retried, then takeoff and OFFBOARD; the mission
    flies in OFFBOARD to the end, every UAV alive, and it lands and disarms."""
    r = run_sitl(_scenario(2, 20, "px4"), RunHooks(out_dir=tmp_path))
    assert not r.partial and r.steps_done == 20, r.extra
    assert r.extra["uavs_alive_at_end"] == 2 and r.extra["uavs_released"] == [] and r.extra["events"] == []
    msgs = _tlog(tmp_path / "tlogs" / "uav0.tlog")
    arm_acks = [m.result for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == 400]
    assert arm_acks.count(mavlink.MAV_RESULT_TEMPORARILY_REJECTED) >= 20 and arm_acks[-1] == 0, arm_acks
    beats = [m for m in msgs if m.get_type() == "HEARTBEAT" and m.autopilot == mavlink.MAV_AUTOPILOT_PX4]
    mains = [split(m.custom_mode)[0] for m in beats]
    assert mains.count(6) >= 20 and beats[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED == 0
    sps = [m for m in msgs if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    gaps = np.diff([m.time_boot_ms for m in sps])
    assert gaps.max() <= 250, gaps.max()  # never near PX4's 1 s offboard-loss timeout


def test_px4_positions_are_put_in_the_field_frame_from_each_vehicles_own_ekf_origin():
    """PX4's LOCAL_POSITION_NED starts where each vehicle booted; the planner must see field x/y."""
    run = SitlRun(_scenario(3, 5, "px4", mock_boot="fast"))
    try:
        run.start()
        own = np.array([run.nodes[i].client.position_ned_m[:2] for i in range(3)])
        assert np.abs(own - run.truth_xy()).max() < 0.5, (own, run.truth_xy())
        assert all(run.nodes[i].client.altitude_m > 8.5 for i in range(3))
    finally:
        run.land()
        run.close()


def test_an_offboard_switch_without_a_setpoint_stream_is_refused_as_px4_does():
    """ArduCopter's way (mode first, setpoints later) fails against the PX4 profile: OFFBOARD is
    refused in the air until setpoints stream; PX4's way then holds."""
    fleet = MockFleet(1, base_port=0, lockstep=True, boot="fast", firmware="px4", px4_ports=Px4Ports.free())
    fleet.start()
    try:
        link = connect(fleet.endpoints()[0]["url"], 255, 190, lambda: fleet.sim_time_s)
        client = VehicleClient(link, lambda: fleet.sim_time_s, ClientConfig(takeoff_altitude_m=5.0))
        tick = lambda: fleet.advance(0.1)  # noqa: E731
        client.send_heartbeat()
        drive([client.wait_heartbeat()], tick)
        assert client.profile.name == "px4"
        drive([client.request_streams(), ], tick)
        drive([client.wait_ready()], tick)
        drive([client.arm()], tick)
        from bridge.sitl.vehicle.profile_px4 import _takeoff
        drive([_takeoff(client, 5.0, client.altitude_m)], tick)
        with pytest.raises(CommandRejected) as exc:
            drive([client.set_mode(FlightMode.MISSION)], tick)
        assert exc.value.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        assert client.profile.mode_name(client.mode) == "AUTO.LOITER"
        drive([client.enter_offboard()], tick)
        assert client.in_mission_mode and client.armed
    finally:
        fleet.close()


def test_px4_leaving_offboard_by_itself_releases_that_uav_and_the_others_fly_on(tmp_path):
    """A 3 s setpoint gap on UAV 1: PX4's offboard loss (1 s) takes it out of OFFBOARD; that is an
    event, its planner stops commanding it, the others stay in OFFBOARD to the end."""
    r = run_sitl(_scenario(3, 25, "px4", mock_boot="fast"), RunHooks(out_dir=tmp_path), faults=Faults(setpoint_gap={8: [1]}))
    assert not r.partial and r.steps_done == 25, r.extra
    ev = r.extra["events"]
    assert r.extra["uavs_released"] == [1], ev
    assert any("UAV 1 left OFFBOARD (now mode POSCTL" in e or "UAV 1 left OFFBOARD (now mode AUTO.LAND" in e
               for e in ev), ev
    assert r.extra["uavs_alive_at_end"] == 3
    for i in (0, 2):
        beats = [m for m in _tlog(tmp_path / "tlogs" / f"uav{i}.tlog") if m.get_type() == "HEARTBEAT"
                 and m.autopilot == mavlink.MAV_AUTOPILOT_PX4]
        mission = [split(m.custom_mode)[0] for m in beats if m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED]
        assert 3 not in mission, mission  # never fell back to POSCTL


def test_a_mixed_fleet_flies_each_uav_with_its_own_firmware(tmp_path):
    r = run_sitl(_scenario(4, 15, ["ardupilot", "ardupilot", "px4", "px4"], mock_boot="fast"), RunHooks(out_dir=tmp_path))
    assert not r.partial and r.extra["uavs_alive_at_end"] == 4 and r.extra["events"] == [], r.extra
    autopilots = [{m.autopilot for m in _tlog(tmp_path / "tlogs" / f"uav{i}.tlog") if m.get_type() == "HEARTBEAT"
                   and m.get_srcSystem() == i + 1} for i in range(4)]
    assert autopilots == [{3}, {3}, {12}, {12}], autopilots


def test_a_px4_given_by_url_is_told_from_its_heartbeat_whatever_sitl_firmware_says(tmp_path):
    """--autopilot at a real-time PX4-profile mock, sitl.firmware left at ardupilot: flown in OFFBOARD,
    at its UAV's start corner although its home is elsewhere."""
    # the mock runs in this process: a loaded machine pausing it and the run for 0.5 wall s (PX4's
    # offboard-loss timeout at any speed factor, 0.5 x factor of its clock) lost OFFBOARD 1 run in 8
    fleet = MockFleet(1, base_port=0, lockstep=False, speedup=10, boot="fast", firmware="px4",
                      px4_ports=Px4Ports.free(), param_overrides={"COM_OF_LOSS_T": 20.0})
    fleet.start()
    try:
        out = tmp_path / "r"
        rc = main(["run", BOIDS, "--engine", "sitl", "--steps", "15", "--out", str(out), "--no-plots", "--quiet",
                   "--autopilot", fleet.endpoints()[0]["url"], "--set", "uav.n_uavs=1", "--set", "sitl.speedup=10"])
        summary = json.loads((out / "summary.json").read_text())
        assert rc == 0 and not summary["partial"], summary["sitl"]
        assert summary["sitl"]["uavs_alive_at_end"] == 1 and summary["sitl"]["uavs_released"] == []
        # the mock's home is the field's south-west corner, UAV 0's start corner is 0.5 km from it
        assert summary["sitl"]["events"] == ["UAV 0: home at -35.363261, 149.165230 is 0.5 km from its start "
                                             "corner: flown relative to its home, as if it were there"]
    finally:
        fleet.close()


@pytest.mark.parametrize("value, says", [("px5", "sitl.firmware: expected ardupilot or px4"),
                                         ("px4,px4", "sitl.firmware: 2 names for 4 UAVs")])
def test_a_bad_sitl_firmware_is_one_error_line_and_exit_2(value, says, capsys):
    assert main(["run", BOIDS, "--engine", "sitl", "--steps", "2", "--set", f"sitl.firmware={value}"]) == 2
    err = capsys.readouterr().err
    assert "survnet: error: " in err and says in err and "Traceback" not in err, err


def test_px4_without_a_binary_beside_its_etc_is_refused(tmp_path, capsys):
    fake = tmp_path / "px4"
    fake.write_text("#!/bin/sh\n")
    fake.chmod(0o755)
    assert main(["run", BOIDS, "--px4", str(fake), "--steps", "2"]) == 2
    err = capsys.readouterr().err
    assert "sitl.px4.binary" in err and "no etc/ folder" in err, err


def test_print_homes_prints_runnable_px4_lines_at_the_start_corners(capsys):
    assert main(["run", BOIDS, "--print-homes", "--set", "sitl.firmware=ardupilot,px4,px4,px4",
                 "--set", "sitl.speedup=5"]) == 0
    out = capsys.readouterr().out.splitlines()
    px4 = [line for line in out if "PX4_SYS_AUTOSTART=10040" in line]
    assert len(px4) == 3 and all("PX4_SIM_MODEL=sihsim_quadx" in line and "PX4_SIM_SPEED_FACTOR=5" in line
                                 for line in px4), out
    lat = int(px4[0].split("PX4_HOME_LAT=")[1].split()[0])
    assert abs(lat / 1e7 - (-35.363261)) < 0.01  # PX4 reads its home in 1e-7 degree
    assert out[-1].startswith("# --autopilot tcp:127.0.0.1:5760,udpin:127.0.0.1:14541,"), out[-1]


def test_a_px4_uav_planned_elsewhere_keeps_offboard_through_the_others_start_up(tmp_path):
    """`survnet plan` flying a PX4-profile mock while the world hosts ArduPilot ones: its setpoint
    stream goes on between its start-up and the mission, and at PX4's rate during it."""
    world, planners = start_world_and_planners(tmp_path / "ext", "1", sets=(
        "sitl.firmware=ardupilot,px4,ardupilot,ardupilot", "sitl.mock_boot=fast"))
    out, _ = world.communicate(timeout=300)
    plan_out, _ = planners[0].communicate(timeout=60)
    assert world.returncode == 0 and planners[0].returncode == 0, (out, plan_out)
    summary = json.loads((tmp_path / "ext" / "summary.json").read_text())
    assert summary["sitl"]["uavs_released"] == [] and summary["sitl"]["events"] == [], summary["sitl"]
    beats = [m for m in _tlog(tmp_path / "ext" / "tlogs" / "uav1.tlog") if m.get_type() == "HEARTBEAT"
             and m.autopilot == mavlink.MAV_AUTOPILOT_PX4 and m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED]
    armed = [split(m.custom_mode) for m in beats]
    k = armed.index((6, 0))
    assert set(armed[k:]) <= {(6, 0), (4, 6)}, armed


def test_px4_flight_termination_is_named_in_a_start_up_failure():
    """A cold PX4 SIH on a loaded machine went to flight termination before take-off; the failure
    read `last: mode 655360`. PX4's main mode 10 (px4_custom_mode.h) is TERMINATION."""
    from bridge.sitl.vehicle.profile_px4 import Px4Profile

    assert Px4Profile().mode_name(10 << 16) == "TERMINATION"
    assert Px4Profile().mode_name(4 << 16 | 3 << 24) == "AUTO.LOITER"


def test_a_px4_flying_swarm_ga_for_15_minutes_keeps_its_height(tmp_path):
    """OFFBOARD velocity setpoints leave PX4's height uncontrolled: a PX4 mock flying swarm-ga's
    changing velocities at vz 0 sank from 10 m to the ground in 900 s and was disarmed on station by
    its land detector (found in a 4000-step operation: two of four UAVs never came home). survnet
    now adds a height hold to level setpoints on PX4 (bridge/sitl/vehicle/offboard.py)."""
    sc = scenario_from_dict({"seed": 4, "steps": 900, "engine": "sitl", "uav": {"n_uavs": 2, "mobility": "multicopter"},
                             "planner": {"kind": "swarm-ga"}, "output": {"plots": False},
                             "sitl": {"firmware": "px4", "mock_base_port": 0}})
    r = run_sitl(sc, RunHooks(out_dir=tmp_path))
    assert not r.partial and r.extra["uavs_alive_at_end"] == 2 and r.extra["events"] == [], r.extra
    for uav in (0, 1):
        msgs = _tlog(tmp_path / "tlogs" / f"uav{uav}.tlog")
        beats = [m for m in msgs if m.get_type() == "HEARTBEAT" and m.autopilot == mavlink.MAV_AUTOPILOT_PX4]
        armed_offboard = [split(m.custom_mode)[0] == 6 and m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                          for m in beats]
        assert sum(armed_offboard) >= 0.9 * 900, uav          # armed in OFFBOARD the whole mission
        z = np.array([m.z for m in msgs if m.get_type() == "LOCAL_POSITION_NED" and m.get_srcSystem() == uav + 1])
        flying = z[len(z) // 10: -len(z) // 20]
        assert np.all(np.abs(flying + 10.0) < 2.5), (flying.min(), flying.max())
