"""`survnet run` in process: outputs a person can open, seeded, recomputable, interruptible."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from bridge import cli
from bridge.config import load_scenario
from bridge.inprocess.engine import run_inprocess
from bridge.run.geometry import initial_uav_positions
from groundsim.metrics import step_metrics

ROOT = Path(__file__).resolve().parents[2]
BOIDS = str(ROOT / "scenarios" / "paper_boids.yaml")
RW = str(ROOT / "scenarios" / "paper_random_walk.yaml")


def _run(out, *extra):
    return cli.main(["run", BOIDS, "--steps", "120", "--out", str(out), "--quiet", *extra])


def test_run_writes_every_output(tmp_path):
    assert _run(tmp_path / "a") == 0
    out = tmp_path / "a"
    for name in ("metrics.csv", "summary.json", "trajectories.npz", "components.png",
                 "components_histogram.png", "top3_sizes.png", "largest_histogram.png", "field_snapshot.png"):
        assert (out / name).stat().st_size > 0, name
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    assert len(rows) == 120
    assert list(rows[0])[:6] == ["step", "components", "largest", "second", "third", "coverage"]
    assert "speed_gene_uav3" in rows[0]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["partial"] is False and summary["steps_done"] == 120 and summary["seed"] == 1
    assert summary["scenario"]["planner"]["ga"]["population"] == 50
    assert set(summary["statistics"]) >= {"frac_one_component", "frac_largest_gt_90pct",
                                          "frac_all_in_one_component", "frac_components_lt_20",
                                          "frac_largest_gt_70pct", "median_components"}
    assert summary["survnet_version"]


def test_same_seed_same_bytes_other_seed_differs(tmp_path):
    for name, seed in (("a", "4"), ("b", "4"), ("c", "5")):
        assert _run(tmp_path / name, "--seed", seed, "--no-plots") == 0
    a, b, c = ((tmp_path / n / "metrics.csv").read_bytes() for n in "abc")
    assert a == b
    assert a != c


def test_metrics_are_recomputable_from_trajectories(tmp_path):
    assert _run(tmp_path / "a", "--record-stride", "3", "--no-plots") == 0
    traj = np.load(tmp_path / "a" / "trajectories.npz")
    rows = list(csv.DictReader(open(tmp_path / "a" / "metrics.csv")))
    assert traj["ground_xy"].shape == (40, 100, 2) and traj["ground_xy"].dtype == np.float32
    assert traj["uav_xy"].shape == (40, 4, 2)
    for k, step in enumerate(traj["step"]):
        m = step_metrics(traj["ground_xy"][k].astype(float), traj["uav_xy"][k].astype(float),
                         float(traj["ground_link_range_m"]), float(traj["radio_range_m"]))
        row = rows[step - 1]
        assert (m.components, m.largest, m.second, m.third, m.coverage) == tuple(
            int(row[c]) for c in ("components", "largest", "second", "third", "coverage"))


def test_static_planner_holds_the_initial_square():
    s = load_scenario(BOIDS, {"steps": 50, "planner.kind": "static", "output.plots": False})
    r = run_inprocess(s)
    square = initial_uav_positions(4, 300.0, 1000.0)
    np.testing.assert_array_equal(r.uav_xy[-1], square.astype(np.float32))
    np.testing.assert_allclose(square, [[350, 350], [350, 650], [650, 650], [650, 350]])


def _interrupted_at_step_30(interrupt):
    """A progress bar that calls ``interrupt()`` once 30 steps are done (a Ctrl-C between steps)."""
    calls = {"n": 0}

    class Interrupting:
        def __init__(self, total, quiet, desc):
            pass

        def __call__(self, n):
            calls["n"] += n
            if calls["n"] == 30:
                interrupt()

        def close(self):
            pass

    return Interrupting


def _ctrl_c():
    raise KeyboardInterrupt


def _ctrl_c_inside_a_kernel():
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as exc:
        raise SystemError("CPUDispatcher(<function within>) returned a result with an exception set") from exc


@pytest.mark.parametrize("interrupt", [_ctrl_c, _ctrl_c_inside_a_kernel])
def test_interrupt_keeps_what_was_computed_and_marks_partial(tmp_path, monkeypatch, interrupt):
    """Also when Ctrl-C or SIGTERM lands while a numba kernel is being called: it comes back as a
    SystemError caused by the KeyboardInterrupt (seen in the sitl SIGTERM test), still exit 130."""
    monkeypatch.setattr(cli, "_Progress", _interrupted_at_step_30(interrupt))
    rc = cli.main(["run", BOIDS, "--steps", "100", "--out", str(tmp_path / "p"), "--no-plots"])
    assert rc == 130
    summary = json.loads((tmp_path / "p" / "summary.json").read_text())
    assert summary["partial"] is True and summary["steps_done"] == 30 and "failure" not in summary
    assert len((tmp_path / "p" / "metrics.csv").read_text().splitlines()) == 31


@pytest.mark.parametrize("scenario", [BOIDS, RW])
def test_both_ground_readings_run(scenario):
    for reading in ("vision", "global"):
        s = load_scenario(scenario, {"steps": 60, "ground.neighbourhood": reading})
        r = run_inprocess(s)
        assert r.steps_done == 60 and np.all(r.components >= 1)


def test_summary_diagnostics_show_the_static_square(tmp_path):
    assert _run(tmp_path / "s", "--planner", "static", "--no-plots") == 0
    diag = json.loads((tmp_path / "s" / "summary.json").read_text())["diagnostics"]
    # 4 sides of 300 m and 2 diagonals of 300 * sqrt(2): mean 341.42 m; sides link at exactly R.
    assert diag["mean_uav_pair_distance_m"] == pytest.approx((4 * 300 + 2 * 300 * 2**0.5) / 6)
    assert diag["frac_uav_network_connected"] == 1.0
