"""The operation flown in process (issue 22): batteries, relief from a base, losses, wind.

Acceptance 1 and 2 of issue 22 (in process), what a lost UAV does to the others, what the wind does
to the multicopter and its energy, and what stays as it was when no operation is set.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from bridge import cli
from bridge.config import load_scenario
from bridge.inprocess.engine import InProcessEngine, run_inprocess
from bridge.run.streams import spawn_streams

ROOT = Path(__file__).resolve().parents[2]
BOIDS = str(ROOT / "scenarios" / "paper_boids.yaml")


def scenario(**kw):
    base = {"steps": 1300, "planner.kind": "static"}
    base.update(kw)
    return load_scenario(BOIDS, base)


@pytest.mark.parametrize("mobility", ["kinematic", "multicopter"])
def test_25_minutes_no_spares_every_uav_lands_at_the_base_with_its_reserve(mobility):
    sc = scenario(**{"uav.endurance_min": 25, "uav.mobility": mobility})
    r = run_inprocess(sc)
    ops = r.extra["operations"]
    on = r.metrics["on_station"]
    assert not r.partial and ops["uavs_lost"] == 0
    assert ops["landings"] == 4 and ops["min_landing_battery_pct"] >= sc.uav.reserve_pct
    assert on[0] == 4 and on[-1] == 0 and r.metrics["on_ground"][-1] == 4
    # 25 minutes at hover less the 20% reserve: no UAV is on station after 20 minutes
    assert np.all(on[1200:] == 0) and np.all(on[:1000] == 4)
    # and the network is counted without its relays: nobody covers the ground from the base
    assert np.all(r.metrics["coverage"][-50:] == 0)
    base = np.array([sc.field_size_m / 2] * 2)
    assert np.all(np.hypot(*(r.uav_xy[-1] - base).T) <= 5.0)       # they landed at the base
    assert r.metrics["in_transit"].max() == 4                        # ...having flown there


def test_6_spares_keep_4_on_station_and_none_lands_below_its_reserve():
    sc = scenario(**{"steps": 4500, "uav.endurance_min": 25, "uav.spares": 6, "uav.turnaround_min": 10})
    r = run_inprocess(sc)
    ops = r.extra["operations"]
    on = r.metrics["on_station"]
    assert np.mean(on >= 4) >= 0.9
    assert ops["handovers"] >= 8 and ops["landings"] >= 8          # two rounds of reliefs by 4500 s
    assert ops["min_landing_battery_pct"] >= sc.uav.reserve_pct
    assert np.all(r.metrics["on_station"] + r.metrics["in_transit"] + r.metrics["on_ground"] == 10)


@pytest.mark.slow
def test_acceptance_2_over_22000_steps_in_process():
    sc = scenario(**{"steps": 22000, "uav.endurance_min": 25, "uav.spares": 6, "uav.turnaround_min": 10})
    r = run_inprocess(sc)
    ops = r.extra["operations"]
    assert np.mean(r.metrics["on_station"] >= 4) >= 0.9
    assert ops["min_landing_battery_pct"] >= sc.uav.reserve_pct and ops["uavs_lost"] == 0


def test_relief_calls_get_through_a_lossy_radio():
    sc = scenario(**{"steps": 2500, "uav.endurance_min": 25, "uav.spares": 4, "sitl.radio.loss": 0.4})
    r = run_inprocess(sc)
    ops = r.extra["operations"]
    assert ops["handovers"] >= 4 and ops["min_landing_battery_pct"] >= sc.uav.reserve_pct
    assert np.mean(r.metrics["on_station"] >= 4) >= 0.9


def test_a_lost_uav_stops_relaying_and_the_others_go_on():
    sc = scenario(**{"steps": 120, "planner.kind": "relay", "faults.uav_loss": [40]})
    r = run_inprocess(sc)
    ops = r.extra["operations"]
    assert ops["uavs_lost"] == 1 and not r.partial
    on = r.metrics["on_station"]
    assert np.all(on[:40] == 4) and np.all(on[40:] == 3)
    lost = int(ops["losses"][0].split()[1])
    frames = r.uav_xy
    assert np.allclose(frames[41:, lost], frames[41, lost])          # it fell where it was
    others = [i for i in range(4) if i != lost]
    assert np.hypot(*(frames[-1, others] - frames[41, others]).T).max() > 1.0   # the others fly on


def test_losing_every_uav_ends_the_run_with_the_reason():
    sc = scenario(**{"steps": 60, "faults.uav_loss": [5, 6, 7, 8]})
    r = run_inprocess(sc)
    assert r.partial and r.steps_done == 8 and "every UAV lost" in r.extra["failure"]


def test_a_uav_lost_on_station_is_replaced_by_a_spare_once_it_falls_silent():
    """The lost UAV's HOLDs stop; a spare takes its station after SILENT_S (bridge/models/relief.py)."""
    sc = scenario(**{"steps": 700, "uav.endurance_min": 25, "uav.spares": 2, "faults.uav_loss": [300]})
    r = run_inprocess(sc)
    ops, on = r.extra["operations"], r.metrics["on_station"]
    assert ops["uavs_lost"] == 1 and ops["handovers"] == 1 and not r.partial
    assert on[299] == 4 and np.all(on[301:415] == 3)          # silent for SILENT_S before anyone goes
    assert np.all(on[600:] == 4)                              # ...then the station is held again


def test_spares_without_an_endurance_replace_a_uav_lost_on_station():
    """``uav.spares`` alone (an unlimited pack): nobody calls for energy, but a lost UAV's station
    falls silent and a spare takes it. Before, the relief machine was off without an endurance and
    the station stayed empty to the end."""
    sc = scenario(**{"steps": 700, "uav.spares": 1, "faults.uav_loss": [300]})
    r = run_inprocess(sc)
    ops, on = r.extra["operations"], r.metrics["on_station"]
    assert ops["uavs_lost"] == 1 and ops["handovers"] == 1 and ops["landings"] == 0 and not r.partial
    assert on[299] == 4 and np.all(on[301:415] == 3) and np.all(on[600:] == 4)


def test_a_loss_rate_loses_uavs_and_the_same_seed_loses_the_same():
    sc = scenario(**{"steps": 600, "faults.uav_loss": 20.0})
    a, b = run_inprocess(sc), run_inprocess(sc)
    assert a.extra["operations"]["losses"] == b.extra["operations"]["losses"]
    assert 1 <= a.extra["operations"]["uavs_lost"] <= 4


def _engine(**kw) -> InProcessEngine:
    sc = scenario(**{"uav.mobility": "multicopter", **kw})
    return InProcessEngine(sc, spawn_streams(sc.seed, 4))


def test_wind_carries_the_multicopter_off_its_setpoint_and_costs_energy():
    from groundsim import boids

    def fly(wind):
        # at 60 m, SIM_WIND_T_ALT: the full 8 m/s (at the paper's 10 m the profile leaves 41% of it)
        kw = {"world.wind_m_s": wind, "world.wind_dir_deg": 0.0, "uav.endurance_min": 25, "uav.altitude_m": 60.0}
        eng = _engine(**kw)
        ground = boids.initial_state(eng.sc.ground, np.random.default_rng(0))
        start = eng.truth_xy().copy()
        for t in range(30):
            eng.step(t, ground)
        return eng.truth_xy() - start, eng.operation.energy_wh

    still, e_still = fly(0.0)
    windy, e_windy = fly(8.0)
    assert np.abs(still).max() < 0.05                      # static: holds its corner in still air
    assert np.all(windy[:, 0] < -0.5)                       # blown south (from the north), then held
    assert np.abs(windy[:, 1]).max() < 0.1
    assert e_windy > 1.02 * e_still                        # SITL: 29.03 A against 28.11 hovering


def test_no_operation_keys_no_fleet_columns(tmp_path):
    out = tmp_path / "plain"
    assert cli.main(["run", BOIDS, "--planner", "static", "--steps", "20", "--out", str(out), "--quiet",
                     "--no-plots"]) == 0
    header = next(csv.reader((out / "metrics.csv").open()))
    assert "on_station" not in header and "operations" not in json.loads((out / "summary.json").read_text())
    out = tmp_path / "op"
    assert cli.main(["run", BOIDS, "--planner", "static", "--steps", "20", "--out", str(out), "--quiet",
                     "--no-plots", "--set", "uav.spares=2"]) == 0
    header = next(csv.reader((out / "metrics.csv").open()))
    assert header[6:9] == ["on_station", "in_transit", "on_ground"] and header[-1] == "speed_gene_uav5"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["operations"]["handovers"] == 0 and summary["operations"]["fleet"] == 6


def test_an_operation_killed_at_random_points_resumes_byte_identical(tmp_path):
    """The relief machines, batteries, relief radio and loss stream are in the snapshot too."""
    from tests.run.test_resume import _kill_and_resume

    _kill_and_resume(tmp_path, 21, "--planner", "relay", "--set", "uav.endurance_min=10", "--set", "uav.spares=2",
                     "--set", "uav.turnaround_min=2", "--set", "faults.uav_loss=[900]", "--set", "sitl.radio.loss=0.2")


@pytest.mark.parametrize("kind", ["relay", "oracle"])
def test_kinematic_uavs_in_wind_fly_as_in_still_air(kind):
    """The kinematic UAV flies its command exactly (only its energy feels the wind): the operation's
    path, with every UAV on station, gives the plain path's numbers."""
    still = run_inprocess(scenario(**{"steps": 150, "planner.kind": kind}))
    windy = run_inprocess(scenario(**{"steps": 150, "planner.kind": kind, "world.wind_m_s": 8.0}))
    assert set(windy.metrics) == set(still.metrics)                  # wind alone: no fleet columns
    for k in still.metrics:
        np.testing.assert_array_equal(windy.metrics[k], still.metrics[k])
    np.testing.assert_array_equal(windy.uav_xy, still.uav_xy)
    assert "operations" not in windy.extra


def test_an_operation_draws_the_fleet_beside_the_connectivity_and_the_paper_run_does_not(tmp_path):
    from bridge import cli
    paper, op = tmp_path / "paper", tmp_path / "op"
    assert cli.main(["run", "scenarios/paper_boids.yaml", "--steps", "30", "--quiet", "--out", str(paper)]) == 0
    assert cli.main(["run", "scenarios/paper_boids.yaml", "--steps", "30", "--quiet", "--out", str(op),
                     "--set", "uav.mobility=multicopter", "--set", "uav.spares=2"]) == 0
    assert not (paper / "fleet.png").exists() and (paper / "components.png").is_file()
    png = (op / "fleet.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    assert "fleet.png" in __import__("json").loads((op / "summary.json").read_text())["figures"]


def test_gusts_are_fixed_by_the_seed_and_none_at_zero(tmp_path):
    """world.wind_turb_m_s on multicopters: the same seed flies the same gusts (metrics.csv, summary.json's
    operations and the trajectories to the byte), unlike still air; 0 is still air, to the byte."""
    def run(name, *sets):
        out = tmp_path / name
        args = ["run", BOIDS, "--planner", "relay", "--steps", "60", "--out", str(out), "--quiet", "--no-plots",
                "--set", "uav.mobility=multicopter", "--set", "uav.endurance_min=25"]
        assert cli.main(args + [a for s in sets for a in ("--set", s)]) == 0
        traj = np.load(out / "trajectories.npz")
        return ((out / "metrics.csv").read_bytes(), json.loads((out / "summary.json").read_text())["operations"],
                {k: traj[k] for k in traj.files})

    gusty, again = run("a", "world.wind_turb_m_s=4"), run("b", "world.wind_turb_m_s=4")
    assert gusty[0] == again[0] and gusty[1] == again[1]
    assert all(np.array_equal(gusty[2][k], again[2][k]) for k in gusty[2])
    still, zero = run("d"), run("e", "world.wind_turb_m_s=0")
    assert still[0] == zero[0] and still[1] == zero[1]
    assert all(np.array_equal(still[2][k], zero[2][k]) for k in still[2])
    assert not np.array_equal(still[2]["uav_xy"], gusty[2]["uav_xy"])


@pytest.mark.slow
def test_gusts_killed_at_random_points_resume_byte_identical(tmp_path):
    """The gusts' per-UAV streams and their IIR state are in the snapshot too."""
    from tests.run.test_resume import _kill_and_resume

    _kill_and_resume(tmp_path, 23, "--planner", "relay", "--set", "uav.mobility=multicopter",
                     "--set", "world.wind_turb_m_s=3", "--set", "uav.endurance_min=25")


def test_the_oracle_flies_the_multicopter_in_the_wind_as_the_upper_bound():
    """Issue 22's wind rows name the oracle; it was refused for `uav.mobility: multicopter`. It now
    plans on the truth and the mock's physics flies it: above static in the same wind and operation."""
    kw = {"steps": 600, "uav.mobility": "multicopter", "world.wind_m_s": 8.0, "uav.endurance_min": 25,
          "uav.spares": 2}
    oracle = run_inprocess(scenario(**kw, **{"planner.kind": "oracle"}))
    static = run_inprocess(scenario(**kw))
    assert not oracle.partial and oracle.metrics["on_station"][-1] == 4
    assert oracle.largest[100:].mean() > static.largest[100:].mean() + 10
