"""What `survnet view` gets of an operation (issue 22 item 6): the base, each UAV's battery and relief phase.

The page's data is checked against the run's own metrics.csv (the fleet counts, the components) and
summary.json (the lowest battery at a landing); a run without an operation keeps its arrays, and a
run interrupted and resumed records the same fleet as one that was not.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import pytest

from bridge import cli
from bridge.view.page import write_page
from bridge.view.payload import BATTERY_UNKNOWN, load_run, prepare, to_payload
from tests.run.test_resume import Interrupting

ROOT = Path(__file__).resolve().parents[2]
BOIDS = str(ROOT / "scenarios" / "paper_boids.yaml")
#: a short operation: 5-minute packs, 2 spares for 4 stations, a 1-minute turnaround, one UAV lost at step 700
OPERATION = ("--planner", "relay", "--set", "uav.endurance_min=5", "--set", "uav.spares=2",
             "--set", "uav.turnaround_min=1", "--set", "faults.uav_loss=[700]")
ON_STATION, HANDING_OVER, TRANSIT_HOME, TURNAROUND, READY, TRANSIT_OUT, LOST = 0, 1, 2, 3, 4, 5, -1


def _run(out: Path, steps: int, *extra: str) -> Path:
    assert cli.main(["run", BOIDS, "--steps", str(steps), "--quiet", "--no-plots", "--out", str(out), *extra]) == 0
    return out


@pytest.fixture(scope="module")
def op_run(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("op") / "run", 900, *OPERATION)


def _decode(payload: dict, key: str, dtype) -> np.ndarray:
    return np.frombuffer(base64.b64decode(payload[key]), dtype=dtype).reshape(payload["n_frames"], payload["n_uavs"])


def test_an_operations_page_has_the_base_and_each_uavs_battery_and_phase_matching_its_metrics(op_run):
    traj, metrics = load_run(op_run)
    payload = to_payload(prepare(traj, metrics, max_frames=10_000))  # every frame
    phase, battery = _decode(payload, "phase", np.int8), _decode(payload, "battery", np.uint8)
    assert payload["base_m"] == [500.0, 500.0]  # uav.base_m absent: the field's centre
    assert payload["n_uavs"] == 6 and phase.shape == (900, 6)
    at = np.asarray(payload["steps"]) - 1  # each frame's row of metrics.csv
    # the fleet as metrics.csv counts it (bridge/run/metrics.py), frame by frame
    np.testing.assert_array_equal(np.isin(phase, (ON_STATION, HANDING_OVER)).sum(1), metrics["on_station"][at])
    np.testing.assert_array_equal(np.isin(phase, (TRANSIT_HOME, TRANSIT_OUT)).sum(1), metrics["in_transit"][at])
    np.testing.assert_array_equal(np.isin(phase, (TURNAROUND, READY)).sum(1), metrics["on_ground"][at])
    # everything happened: hand-overs, flights home, turnarounds, spares flying out, the loss at step 700
    assert {ON_STATION, HANDING_OVER, TRANSIT_HOME, TURNAROUND, READY, TRANSIT_OUT, LOST} <= set(np.unique(phase))
    assert (phase[:700] != LOST).all() and (phase[-1] == LOST).sum() == 1

    ops = json.loads((op_run / "summary.json").read_text())["operations"]
    live = phase != LOST
    assert (battery[~live] == BATTERY_UNKNOWN).all() and (battery[live] <= 100).all()
    assert (battery[0] == 100).all()                      # full packs at the start
    # a UAV flying home lands with what it has left then, or less: never below the lowest landing
    assert battery[phase == TRANSIT_HOME].min() >= np.floor(ops["min_landing_battery_pct"])
    assert ops["min_landing_battery_pct"] >= 20.0          # the reserve (uav.reserve_pct) kept
    # a pack swapped in the turnaround is full when the spare is ready
    swapped = (phase[:-1] == TURNAROUND) & (phase[1:] == READY)
    assert swapped.any() and (battery[1:][swapped] == 100).all()


def test_the_pages_components_count_only_the_uavs_on_station_as_metrics_csv_does(op_run):
    """The spares at the base relay nothing: the page's ranks give metrics.csv's components."""
    traj, metrics = load_run(op_run)
    vd = prepare(traj, metrics, max_frames=10_000)
    comp = np.array([len(np.unique(r)) for r in vd.rank])
    np.testing.assert_array_equal(comp, metrics["components"][vd.steps - 1])


def test_a_run_without_an_operation_has_no_fleet_arrays_and_its_page_none(tmp_path):
    out = _run(tmp_path / "plain", 30, "--planner", "static")
    with np.load(out / "trajectories.npz") as z:
        assert sorted(z.files) == sorted(["ground_xy", "uav_xy", "step", "record_stride", "radio_range_m",
                                          "ground_link_range_m", "field_size_m"])
    traj, metrics = load_run(out)
    payload = to_payload(prepare(traj, metrics))
    assert not {"phase", "battery", "base_m"} & set(payload)
    assert write_page(out).stat().st_size > 10_000


def test_a_folder_with_half_the_fleet_arrays_is_refused_naming_them(op_run, tmp_path, capsys):
    with np.load(op_run / "trajectories.npz") as z:
        arrays = {k: z[k] for k in z.files if k != "uav_battery_pct"}
    bad = tmp_path / "bad"
    bad.mkdir()
    np.savez_compressed(bad / "trajectories.npz", **arrays)
    (bad / "metrics.csv").write_bytes((op_run / "metrics.csv").read_bytes())
    assert cli.main(["view", str(bad), "--no-open"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("survnet: error: ") and "uav_battery_pct" in err


class _Interrupting(Interrupting):
    """Ctrl-C once 430 steps are done (the checkpoint of step 400 is the last one)."""

    AT = 430


def test_an_operation_interrupted_and_resumed_records_the_same_fleet(tmp_path, monkeypatch):
    """Phases and batteries go through the checkpoint (its frames file) and come back exact."""
    args = ("--set", "output.checkpoint_steps=100", "--set", "output.record_stride=3", *OPERATION)
    ref = _run(tmp_path / "ref", 900, *args)
    out = tmp_path / "cut"
    with monkeypatch.context() as m:
        m.setattr(cli, "_Progress", _Interrupting)
        assert cli.main(["run", BOIDS, "--steps", "900", "--quiet", "--no-plots", "--out", str(out), *args]) == 130
    assert cli.main(["run", BOIDS, "--steps", "900", "--quiet", "--no-plots", "--out", str(out), "--resume",
                     *args]) == 0
    assert json.loads((out / "summary.json").read_text())["checkpoint"]["resumed"]["from_step"] == 400
    with np.load(ref / "trajectories.npz") as a, np.load(out / "trajectories.npz") as b:
        assert a.files == b.files and "uav_phase" in a.files
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        assert len(np.unique(a["uav_phase"])) >= 6  # the frames kept cover the operation's phases
    assert (out / "metrics.csv").read_bytes() == (ref / "metrics.csv").read_bytes()


@pytest.mark.e2e
def test_sitl_records_each_uavs_battery_from_its_autopilot_and_its_phase(tmp_path):
    """Over MAVLink on the mocks: one UAV and one spare, a handover; the battery is BATTERY_STATUS's."""
    out = _run(tmp_path / "sitl", 420, "--engine", "sitl", "--set", "uav.mobility=multicopter",
               "--set", "uav.n_uavs=1", "--set", "uav.spares=1", "--set", "uav.endurance_min=6",
               "--set", "uav.turnaround_min=1", "--set", "planner.kind=relay", "--set", "sitl.mock_base_port=0")
    traj, metrics = load_run(out)
    phase, battery = traj["uav_phase"], traj["uav_battery_pct"]
    at = traj["step"] - 1
    np.testing.assert_array_equal(np.isin(phase, (ON_STATION, HANDING_OVER)).sum(1), metrics["on_station"][at])
    np.testing.assert_array_equal(np.isin(phase, (TRANSIT_HOME, TRANSIT_OUT)).sum(1), metrics["in_transit"][at])
    assert {ON_STATION, HANDING_OVER, TRANSIT_HOME, TURNAROUND, READY, TRANSIT_OUT} <= set(np.unique(phase[:, 0]))
    ops = json.loads((out / "summary.json").read_text())["operations"]
    uav0 = battery[:, 0]
    # UAV 0 flies its pack down, lands with what summary.json says, and gets a fresh one on the ground
    on_ground = phase[:, 0] == TURNAROUND
    assert np.all(np.diff(uav0[:np.flatnonzero(on_ground)[0]]) <= 0)
    assert uav0[on_ground].min() == pytest.approx(ops["min_landing_battery_pct"], abs=0.5)
    assert uav0[phase[:, 0] == READY].min() == 100.0
    assert battery[0, 1] == 100.0 and battery[-1, 1] < 60.0  # the spare's pack, full at the base, flown down


@pytest.mark.e2e
def test_a_sitl_operation_interrupted_and_resumed_by_replay_records_the_same_fleet(tmp_path, monkeypatch):
    """Lockstep sitl resumes by replay from step 0: the fleet frames it writes are the uninterrupted run's."""
    args = ("--engine", "sitl", "--set", "uav.mobility=multicopter", "--set", "uav.n_uavs=1", "--set", "uav.spares=1",
            "--set", "uav.endurance_min=6", "--set", "uav.turnaround_min=1", "--set", "planner.kind=relay",
            "--set", "sitl.mock_base_port=0", "--set", "output.checkpoint_steps=100")
    ref = _run(tmp_path / "ref", 420, *args)
    out = tmp_path / "cut"
    with monkeypatch.context() as m:
        m.setattr(cli, "_Progress", Interrupting)  # Ctrl-C at step 230: the last checkpoint is step 200's
        assert cli.main(["run", BOIDS, "--steps", "420", "--quiet", "--no-plots", "--out", str(out), *args]) == 130
    assert cli.main(["run", BOIDS, "--steps", "420", "--quiet", "--no-plots", "--out", str(out), "--resume",
                     *args]) == 0
    resumed = json.loads((out / "summary.json").read_text())["checkpoint"]["resumed"]
    assert resumed["mode"] == "replay" and resumed["from_step"] == 200 and resumed["replay_matches_checkpoint"]
    with np.load(ref / "trajectories.npz") as a, np.load(out / "trajectories.npz") as b:
        assert a.files == b.files and "uav_battery_pct" in a.files
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
