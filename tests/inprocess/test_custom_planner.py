"""Bring your own planner: `planner.kind: package.module:ClassName`, in both engines."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from bridge import cli
from bridge.config import load_scenario
from bridge.inprocess.engine import run_inprocess

ROOT = Path(__file__).resolve().parents[2]
BOIDS = str(ROOT / "scenarios" / "paper_boids.yaml")
CENTROID = "examples.centroid_planner:CentroidPlanner"


@pytest.fixture(autouse=True)
def _in_repo_root(monkeypatch):
    monkeypatch.chdir(ROOT)  # user planners are imported from the working directory, like uvicorn apps


def test_user_planner_flies_in_process_and_moves_the_uavs():
    r = run_inprocess(load_scenario(BOIDS, {"steps": 80, "planner.kind": CENTROID}))
    moved = np.hypot(*(r.uav_xy[-1] - r.uav_xy[0]).T)
    assert np.all(moved > 20.0)  # each UAV headed for the agents it hears
    assert np.all(np.isin(r.uav_speed_gene, [0.0, 2.0]))


def test_user_planner_flies_over_mavlink(tmp_path):
    rc = cli.main(["run", BOIDS, "--engine", "sitl", "--planner", CENTROID, "--steps", "40", "--quiet",
                   "--no-plots", "--set", "sitl.mock_base_port=0", "--out", str(tmp_path / "s")])
    assert rc == 0
    summary = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert summary["planner"] == CENTROID and summary["steps_done"] == 40
    traj = np.load(tmp_path / "s" / "trajectories.npz")
    assert np.hypot(*(traj["uav_xy"][-1] - traj["uav_xy"][0]).T).min() > 5.0


@pytest.mark.parametrize("kind, fragment", [
    ("examples.nope:Planner", "cannot import examples.nope"),
    ("examples.centroid_planner:Missing", "Missing is not a planner class"),
    ("not a ref", "choose one of: paper-ga, static, relay, swarm-ga, oracle, or a planner class"),
])
def test_bad_user_planner_is_refused_before_the_run_naming_the_key(kind, fragment, tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["run", BOIDS, "--planner", kind, "--steps", "5", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    # a bad form is refused while reading the config, an import error just before the run: both name
    # the flag that gave the value, not the scenario file (which names a planner that exists)
    assert "survnet: error:" in err and fragment in err
    assert f"--planner {kind}: planner.kind:" in err and "paper_boids.yaml" not in err
    assert not out.exists()  # nothing written


def test_a_bad_planner_from_the_scenario_file_or_from_set_is_named_where_it_came_from(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nplanner:\n  kind: examples.nope:Planner\n")
    assert cli.main(["run", str(bad), "--steps", "5", "--out", str(tmp_path / "a"), "--quiet"]) == 2
    assert f"survnet: error: {bad}: planner.kind: 'examples.nope:Planner': cannot import" in capsys.readouterr().err
    assert cli.main(["run", BOIDS, "--set", "planner.kind=examples.nope:Planner", "--steps", "5",
                     "--out", str(tmp_path / "b"), "--quiet"]) == 2
    assert "survnet: error: --set planner.kind=examples.nope:Planner: planner.kind:" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_reading_a_scenario_runs_none_of_the_code_it_names(tmp_path, monkeypatch):
    (tmp_path / "noisy_planner.py").write_text(
        "open('imported.txt', 'w').write('top-level code ran')\n"
        "class P:\n    def broadcast(self, v): pass\n    def decide(self, o): pass\n")
    monkeypatch.chdir(tmp_path)
    sc = load_scenario(BOIDS, {"planner.kind": "noisy_planner:P"})
    assert sc.planner.kind == "noisy_planner:P" and not (tmp_path / "imported.txt").exists()
    assert cli.main(["run", BOIDS, "--planner", "noisy_planner:P", "--print-homes"]) == 0
    assert not (tmp_path / "imported.txt").exists()


def test_working_directory_is_where_user_planners_come_from(tmp_path, monkeypatch):
    (tmp_path / "my_planner.py").write_text(
        "import numpy as np\n"
        "from planner.types import Decision, coverage_broadcast\n"
        "class East:\n"
        "    def __init__(self, params, rng): pass\n"
        "    def broadcast(self, view): return coverage_broadcast(view)\n"
        "    def decide(self, obs): return Decision(np.array([0.0, 1.0]))\n")
    monkeypatch.chdir(tmp_path)
    r = run_inprocess(load_scenario(BOIDS, {"steps": 10, "planner.kind": "my_planner:East"}))
    np.testing.assert_allclose(r.uav_xy[-1] - r.uav_xy[0], [[0.0, 9.0]] * 4, atol=1e-4)
    assert os.getcwd() == str(tmp_path)
