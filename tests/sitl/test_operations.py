"""The operation flown over MAVLink against the bundled mocks (issue 22): batteries that run out,
relief from a base, losses, wind (bridge/sitl/operations.py).

Acceptance 1 and 2 of issue 22 in sitl, a handover seen in the tlogs (the relieved UAV flies home
and LANDs, the spare arms, takes off and its planner flies it), a loss, and a battery failsafe
of the autopilot's own followed home.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge import cli
from bridge.config import load_scenario
from bridge.engines import make_engine, run_scenario
from bridge.run.loop import RunHooks, run_loop
from tests.sitl.test_ardupilot import _modes_in_tlog

pytestmark = pytest.mark.e2e

ROOT = Path(__file__).resolve().parents[2]
BOIDS = str(ROOT / "scenarios" / "paper_boids.yaml")
GUIDED, LAND = 4, 9


def scenario(**kw):
    base = {"steps": 1300, "engine": "sitl", "planner.kind": "static", "uav.mobility": "multicopter",
            "sitl.mock_base_port": 0, "output.plots": False}
    base.update(kw)
    return load_scenario(BOIDS, base)


def tlog_messages(path: Path, sysid: int) -> list:
    """Every message from the autopilot ``sysid`` in a tlog (8-byte timestamp + frame records)."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    data, out, i = path.read_bytes(), [], 0
    while i + 8 < len(data):
        i += 8
        ln = data[i + 1] + 12 + (13 if data[i + 2] & 1 else 0) if data[i] == 0xFD else data[i + 1] + 8
        out += [m for m in parser.parse_buffer(data[i:i + ln]) or [] if m.get_srcSystem() == sysid]
        i += ln
    return out


def armed_in_tlog(path: Path, sysid: int) -> list[bool]:
    """The armed bit of every vehicle HEARTBEAT from ``sysid`` in a tlog."""
    return [bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) for m in tlog_messages(path, sysid)
            if m.get_type() == "HEARTBEAT" and m.type == mavlink.MAV_TYPE_QUADROTOR]


def test_acceptance_1_in_sitl_25_minutes_no_spares_every_uav_lands_at_the_base_with_its_reserve():
    sc = scenario(**{"uav.endurance_min": 25})
    r = run_scenario(sc)
    ops = r.extra["operations"]
    on = r.metrics["on_station"]
    assert not r.partial and ops["uavs_lost"] == 0, r.extra.get("failure")
    assert ops["landings"] == 4 and ops["min_landing_battery_pct"] >= sc.uav.reserve_pct
    assert on[0] == 4 and on[-1] == 0 and r.metrics["on_ground"][-1] == 4
    assert r.metrics["in_transit"].max() >= 1
    # the network without its relays, honestly: nobody covers the ground from the base
    assert np.all(r.metrics["coverage"][-20:] == 0)
    base = np.array([sc.field_size_m / 2] * 2)
    assert np.all(np.hypot(*(r.uav_xy[-1] - base).T) <= 5.0)       # they landed at the base


def test_a_spare_relieves_a_uav_over_mavlink_and_its_planner_takes_over(tmp_path):
    out = tmp_path / "run"
    rc = cli.main(["run", BOIDS, "--engine", "sitl", "--steps", "420", "--out", str(out), "--quiet", "--no-plots",
                   "--set", "uav.mobility=multicopter", "--set", "uav.n_uavs=1", "--set", "uav.spares=1",
                   "--set", "uav.endurance_min=6", "--set", "uav.turnaround_min=1", "--set", "planner.kind=relay",
                   "--set", "sitl.mock_base_port=0"])
    s = json.loads((out / "summary.json").read_text())
    assert rc == 0 and not s["partial"], s["sitl"]
    ops = s["operations"]
    assert ops["handovers"] >= 1 and ops["landings"] >= 1 and ops["min_landing_battery_pct"] >= 20.0
    assert any("UAV 1 on station in place of UAV 0" in e for e in s["sitl"]["operation_events"])
    arrived = int(next(e for e in s["sitl"]["operation_events"] if "UAV 1 on station in place of UAV 0" in e).split()[1][:-1])
    rows = (out / "metrics.csv").read_text().splitlines()
    head = rows[0].split(",")
    cols = [dict(zip(head, r.split(","))) for r in rows[1:]]
    gene0 = np.array([float(c["speed_gene_uav0"]) for c in cols])
    gene1 = np.array([float(c["speed_gene_uav1"]) for c in cols])
    # the spare's genes are a planner's only once on station; UAV 0 is planned no more from then
    # until it is back out (relay holds with gene 0 at times: some, not all, steps have one)
    assert np.all(gene1[:arrived] == 0) and np.any(gene1[arrived:arrived + 150] > 0)
    assert np.all(gene0[arrived:arrived + 150] == 0) and np.any(gene0[:arrived] > 0)
    # UAV 0 (sysid 1): GUIDED, then LAND at the base and disarmed; UAV 1 (sysid 2): waited on the
    # ground disarmed, then armed in GUIDED, took off and flew
    modes0 = _modes_in_tlog(out / "tlogs" / "uav0.tlog", 1)
    assert GUIDED in modes0 and LAND in modes0[modes0.index(GUIDED):]
    armed1, modes1 = armed_in_tlog(out / "tlogs" / "uav1.tlog", 2), _modes_in_tlog(out / "tlogs" / "uav1.tlog", 2)
    assert not armed1[0] and True in armed1 and GUIDED in modes1
    xy = np.load(out / "trajectories.npz")["uav_xy"]
    base = np.array([500.0, 500.0])
    assert np.hypot(*(xy[arrived + 100, 0] - base)) <= 5.0   # UAV 0 is home
    assert np.hypot(*(xy[arrived, 1] - base)) > 100.0        # UAV 1 is out on station
    assert np.hypot(*(xy[arrived + 150, 1] - xy[arrived, 1])) > 5.0   # ...and its planner flies it


def test_the_same_seed_flies_the_same_operation_byte_for_byte(tmp_path):
    """Lockstep sitl with relief, a swap, a loss and a lossy relief radio: metrics.csv is the same bytes."""
    out = []
    for k in range(2):
        rc = cli.main(["run", BOIDS, "--engine", "sitl", "--steps", "300", "--out", str(tmp_path / f"r{k}"), "--quiet",
                       "--no-plots", "--set", "uav.mobility=multicopter", "--set", "uav.n_uavs=2",
                       "--set", "uav.spares=2", "--set", "uav.endurance_min=5", "--set", "uav.turnaround_min=1",
                       "--set", "planner.kind=relay", "--set", "sitl.radio.loss=0.3", "--set", "faults.uav_loss=[250]",
                       "--set", "sitl.mock_base_port=0"])
        assert rc == 0
        out.append((tmp_path / f"r{k}" / "metrics.csv").read_bytes())
    assert out[0] == out[1]
    ops = json.loads((tmp_path / "r0" / "summary.json").read_text())["operations"]
    assert ops["handovers"] >= 1 and ops["landings"] >= 1 and ops["uavs_lost"] == 1   # all of it happened


def test_a_lost_uav_stops_relaying_and_the_others_go_on():
    sc = scenario(**{"steps": 60, "planner.kind": "relay", "faults.uav_loss": [20]})
    r = run_scenario(sc)
    ops = r.extra["operations"]
    assert not r.partial and ops["uavs_lost"] == 1 and ops["losses"]
    assert r.metrics["on_station"][19] == 4 and np.all(r.metrics["on_station"][21:] == 3)
    assert r.extra["uavs_alive_at_end"] == 3 and any("lost (motors stopped)" in e for e in r.extra["events"])


def test_the_autopilots_own_battery_failsafe_is_followed_not_a_crash():
    """ArduCopter's battery failsafe (BATT_LOW_MAH, BATT_FS_LOW_ACT 2: RTL) set on UAV 0's mock at
    step 10: RTL takes it to its home, its start corner; the engine follows it down (an event, a
    landing, its battery) and, landed away from the base, it is lost to the operation. UAV 0 called
    for its station as its autopilot took it away: the spare flies out and holds it."""
    sc = scenario(**{"steps": 200, "uav.n_uavs": 1, "uav.spares": 1, "uav.endurance_min": 25})
    engine, streams = make_engine(sc)

    def on_step(step, *_):
        if step == 10:
            params = engine.run.autopilots.source.fleet.vehicles[0].params
            params.set("BATT_LOW_MAH", params["BATT_CAPACITY"])
            params.set("BATT_FS_LOW_ACT", 2)

    r = run_loop(sc, engine, streams, hooks=RunHooks(on_step=on_step))
    ops = r.extra["operations"]
    assert not r.partial, r.extra.get("failure")
    assert any("UAV 0 left GUIDED (now mode RTL" in e and "Battery Failsafe" in e for e in r.extra["events"])
    assert ops["energy_wh"] > 0 and ops["landings"] == 1 and ops["uavs_lost"] == 1 and "away from the base" in ops["losses"][0]
    assert r.metrics["in_transit"][12] == 1 and r.metrics["on_station"][12] == 0
    corner = np.array([350.0, 350.0])
    assert np.hypot(*(r.uav_xy[-1, 0] - corner)) <= 5.0
    assert any("UAV 1 on station in place of UAV 0" in e for e in r.extra["operation_events"])
    assert r.metrics["on_station"][-1] == 1 and ops["handovers"] == 1
    assert np.hypot(*(r.uav_xy[-1, 1] - corner)) <= 60.0   # the spare holds UAV 0's station


def test_the_wind_is_set_on_the_mocks_and_costs_energy():
    """world.wind_* as SIM_WIND_SPD/SIM_WIND_DIR on every mock (ArduPilot SITL's own meaning); in
    20 m/s the same 150 steps cost the fleet more than in still air, as in process."""
    used = {}
    for wind in (0.0, 20.0):
        sc = scenario(**{"steps": 150, "uav.n_uavs": 2, "uav.endurance_min": 25, "world.wind_m_s": wind,
                         "world.wind_dir_deg": 90})
        engine, streams = make_engine(sc)
        params = engine.run.autopilots.source.fleet.vehicles[1].params
        assert params["SIM_WIND_SPD"] == wind and params["SIM_WIND_DIR"] == (90 if wind else 180)
        r = run_loop(sc, engine, streams)
        assert not r.partial, r.extra.get("failure")
        used[wind] = r.extra["operations"]["energy_wh"]
    assert used[20.0] > 1.02 * used[0.0]   # at 10 m SITL's profile gives 41 %: 8 m/s of airspeed


def test_gusts_are_set_on_the_mocks_and_in_a_launched_sitls_parm_file(tmp_path):
    """world.wind_turb_m_s alone is a wind: SIM_WIND_TURB on every mock (which then draws its gusts in
    the air) and in the operation.parm a launched ArduCopter SITL is given after --defaults."""
    from bridge.sitl.autopilots import operation_params, with_operation

    sc = scenario(**{"steps": 40, "uav.n_uavs": 2, "world.wind_turb_m_s": 2.5})
    assert operation_params(sc) == {"SIM_WIND_SPD": 0.0, "SIM_WIND_DIR": 0.0, "SIM_WIND_TURB": 2.5}
    defaults = with_operation(sc, Path("/opt/ardupilot/copter.parm"), tmp_path)
    assert "SIM_WIND_TURB 2.5\n" in (tmp_path / "ardupilot" / "operation.parm").read_text()
    assert str(defaults) == f"/opt/ardupilot/copter.parm,{tmp_path / 'ardupilot' / 'operation.parm'}"
    engine, streams = make_engine(sc)
    vehicles = engine.run.autopilots.source.fleet.vehicles
    assert [v.params["SIM_WIND_TURB"] for v in vehicles] == [2.5, 2.5]
    r = run_loop(sc, engine, streams)
    assert not r.partial, r.extra.get("failure")
    assert all(np.any(v.wind_turb_iir_m_s != 0.0) for v in vehicles)   # gusts drawn in the air


@pytest.mark.parametrize("keys", [["sitl.external_planners=[1]"], ["sitl.firmware=px4", "world.wind_m_s=5"],
                                  ["sitl.firmware=px4", "world.wind_turb_m_s=2"]])
def test_an_operation_sitl_does_not_fly_yet_is_refused_before_anything_runs(capsys, keys):
    sets = [a for k in keys for a in ("--set", k)]
    rc = cli.main(["run", BOIDS, "--engine", "sitl", "--steps", "5", "--set", "uav.mobility=multicopter",
                   "--set", "uav.endurance_min=20", *sets, "--quiet", "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 2 and keys[-1].split("=")[0] in err and "Traceback" not in err


PX4_OFFBOARD, PX4_LAND = 6 << 16, (4 << 16) | (6 << 24)


def _one_handover(out: Path, firmware: str) -> dict:
    """1 UAV on station + 1 spare on the mocks of ``firmware`` (6-minute pack, 1-minute turnaround,
    420 steps): its summary.json, the run having completed."""
    rc = cli.main(["run", BOIDS, "--engine", "sitl", "--steps", "420", "--out", str(out), "--quiet", "--no-plots",
                   "--set", "uav.mobility=multicopter", "--set", "uav.n_uavs=1", "--set", "uav.spares=1",
                   "--set", "uav.endurance_min=6", "--set", "uav.turnaround_min=1", "--set", "planner.kind=relay",
                   "--set", "sitl.mock_base_port=0", "--set", f"sitl.firmware={firmware}"])
    s = json.loads((out / "summary.json").read_text())
    assert rc == 0 and not s["partial"], s["sitl"]
    return s


def test_a_px4_spare_relieves_a_px4_uav_offboard_auto_land_and_a_full_pack_after_disarm(tmp_path):
    """The handover on PX4-profile mocks: SITL's battery simulator set over MAVLink (SIM_BAT_DRAIN =
    the endurance), the pack read from BATTERY_STATUS battery_remaining, home in OFFBOARD, AUTO.LAND
    and PX4's auto-disarm, the pack full again once disarmed (no BATTERY_RESET on PX4)."""
    out = tmp_path / "run"
    s = _one_handover(out, "px4")
    ops = s["operations"]
    assert ops["handovers"] >= 1 and ops["landings"] >= 1 and ops["uavs_lost"] == 0
    assert ops["min_landing_battery_pct"] >= 20.0 and ops["energy_wh"] > 10.0
    assert any("UAV 1 on station in place of UAV 0" in e for e in s["sitl"]["operation_events"])
    msgs = tlog_messages(out / "tlogs" / "uav0.tlog", 1)
    assert {(m.param_id, m.param_value) for m in msgs if m.get_type() == "PARAM_VALUE"} >= {
        ("SIM_BAT_DRAIN", 360.0), ("SIM_BAT_MIN_PCT", 0.0), ("BAT1_V_LOAD_DROP", 0.0)}
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT" and m.type == mavlink.MAV_TYPE_QUADROTOR]
    modes = [m.custom_mode for m in hb]
    land = modes.index(PX4_LAND)
    assert PX4_OFFBOARD in modes[:land]
    assert any(not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED for m in hb[land:])   # PX4's auto-disarm
    # the pack: low at the landing, full again after the disarm, never reset by command
    batt = [m.battery_remaining for m in msgs if m.get_type() == "BATTERY_STATUS"]
    assert min(batt) <= 30 and max(batt[batt.index(min(batt)):]) >= 95
    assert not [m for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_BATTERY_RESET]
    armed1 = armed_in_tlog(out / "tlogs" / "uav1.tlog", 2)
    assert not armed1[0] and True in armed1


@pytest.mark.slow
@pytest.mark.study  # 1158-1168 s wall at load 2-9 on 2 cores (332 s CPU)
@pytest.mark.timeout(7200)
def test_acceptance_2_in_sitl_6_spares_keep_4_on_station_over_22000_steps():
    sc = scenario(**{"steps": 22000, "uav.endurance_min": 25, "uav.spares": 6, "uav.turnaround_min": 10})
    r = run_scenario(sc, RunHooks())
    ops = r.extra["operations"]
    on = r.metrics["on_station"]
    print(f"acceptance 2 sitl: {np.mean(on >= 4):.4f} of steps with >= 4 on station, {ops}")
    assert not r.partial, r.extra.get("failure")
    assert np.mean(on >= 4) >= 0.9
    assert ops["min_landing_battery_pct"] >= sc.uav.reserve_pct and ops["uavs_lost"] == 0


def test_a_mixed_fleet_hands_over_across_firmwares(tmp_path):
    """An ArduCopter UAV relieved by a PX4 spare, and relieved back in its turn (the mocks)."""
    out = tmp_path / "run"
    s = _one_handover(out, "ardupilot,px4")
    events = s["sitl"]["operation_events"]
    assert any("UAV 1 on station in place of UAV 0" in e for e in events)
    assert any("UAV 0 on station in place of UAV 1" in e for e in events)
    assert s["operations"]["min_landing_battery_pct"] >= 20.0


def test_a_firmware_list_names_the_spares_too(capsys):
    rc = cli.main(["run", BOIDS, "--engine", "sitl", "--steps", "5", "--set", "uav.spares=1",
                   "--set", "uav.endurance_min=5", "--set", "sitl.firmware=ardupilot,px4,px4,px4", "--quiet"])
    assert rc == 2 and "sitl.firmware: 4 names for 5 UAVs" in capsys.readouterr().err


def test_spares_without_an_endurance_replace_a_uav_lost_on_station_in_sitl():
    """``uav.spares`` alone: UAV 1's motors stop at step 30, its station falls silent and the spare
    arms, takes off and holds it (before: the station stayed empty to the end of the run)."""
    sc = scenario(**{"steps": 400, "uav.n_uavs": 2, "uav.spares": 1, "faults.uav_loss": [30],
                     "planner.kind": "static"})
    r = run_scenario(sc)
    ops, on = r.extra["operations"], r.metrics["on_station"]
    assert not r.partial and ops["uavs_lost"] == 1 and ops["handovers"] == 1, ops
    assert on[29] == 2 and on[31] == 1 and on[-1] == 2, on[::25]
