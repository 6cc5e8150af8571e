"""`survnet sweep`: every combination run, one row per run, one cell per combination."""

import csv
import json
from pathlib import Path

from bridge import cli

ROOT = Path(__file__).resolve().parents[1]
BOIDS = str(ROOT / "scenarios" / "paper_boids.yaml")


def test_sweep_runs_every_combination_and_aggregates(tmp_path):
    out = tmp_path / "sw"
    rc = cli.main(["sweep", BOIDS, "--planners", "static,paper-ga", "--seeds", "1-2", "--steps", "30",
                   "--grid", "ground.neighbourhood=vision,global", "--out", str(out), "--jobs", "1", "--quiet"])
    assert rc == 0
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert len(rows) == 8
    assert {(r["planner.kind"], r["ground.neighbourhood"], r["seed"]) for r in rows} == {
        (p, n, s) for p in ("static", "paper-ga") for n in ("vision", "global") for s in ("1", "2")}
    cells = json.loads((out / "sweep.json").read_text())
    assert len(cells) == 4 and all(c["n_seeds"] == 2 for c in cells)
    assert (out / "sweep.md").read_text().count("\n") == 6  # header, rule, 4 cells
    assert (out / "sweep.png").stat().st_size > 0
    # each run has its own folder with the usual outputs
    assert all((Path(r["out_dir"]) / "metrics.csv").exists() for r in rows)


def test_sweep_refuses_a_bad_key_before_running(tmp_path, capsys):
    out = tmp_path / "sw"
    rc = cli.main(["sweep", BOIDS, "--grid", "ground.vision=1,2", "--out", str(out), "--quiet"])
    assert rc == 2
    assert "ground.vision: unknown key" in capsys.readouterr().err
    assert not out.exists()


def test_sweep_can_fly_the_sitl_engine_on_free_ports(tmp_path):
    out = tmp_path / "sw"
    rc = cli.main(["sweep", BOIDS, "--planners", "static", "--seeds", "1-2", "--steps", "15",
                   "--grid", "engine=sitl", "--out", str(out), "--jobs", "2", "--quiet"])
    assert rc == 0
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert len(rows) == 2 and all(r["engine"] == "sitl" for r in rows)
    assert all((Path(r["out_dir"]) / "tlogs" / "uav0.tlog").stat().st_size > 0 for r in rows)
