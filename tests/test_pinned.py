"""Pinned runs: refactors of the run layer must not change a single byte of metrics.csv.

Each case is a short run of the paper's boids scenario through one engine composition; the digest
is the sha256 of its metrics.csv as produced before the run layer was merged into one step loop
(survnet 0.1.0, 2026-12-15). A deliberate change of the model must update these digests and say
why in its commit.
"""

import hashlib
from pathlib import Path

import pytest

from bridge.cli import main

SCENARIO = str(Path(__file__).resolve().parents[1] / "scenarios" / "paper_boids.yaml")

PINNED = {
    "kinematic-paper-ga": ("--planner paper-ga --steps 400 --seed 7",
                           "e7188c49eb15a5aef6bd522cb32162aa62221ea00abefedf79876d8dd9d17cce"),
    "kinematic-relay-global": ("--planner relay --steps 400 --seed 8 --set ground.neighbourhood=global",
                               "f1c9df9c85693432f9a0a49cb6027766637b4e6c11b93607357df2029b4b9273"),
    "multicopter-paper-ga": ("--planner paper-ga --steps 300 --seed 7 --set uav.mobility=multicopter",
                             "96442124be84d25056be8c5084fe876b9ff64004eb2d747faf69dbc8fc9afaaf"),
    "multicopter-relay-noisy": ("--planner relay --steps 300 --seed 9 --set uav.mobility=multicopter "
                                "--set sitl.ground_telemetry.position_noise_m=2 --set sitl.radio.loss=0.2",
                                "c6a6b7efa4ab9b9aef8865ec6dbff087516fdf78fa17356f30f78b7a7ab7faa3"),
    "sitl-paper-ga": ("--planner paper-ga --steps 150 --seed 7 --engine sitl --set uav.mobility=multicopter "
                      "--set sitl.mock_base_port=0",
                      "a45b57edf6ecc8e00b5a77299f449f4c792c09c915bbf8ac1ca2be2f32814c24"),
}


@pytest.mark.parametrize("name", list(PINNED))
def test_metrics_csv_is_byte_identical_to_the_pinned_run(name, tmp_path):
    args, digest = PINNED[name]
    out = tmp_path / name
    assert main(["run", SCENARIO, *args.split(), "--out", str(out), "--quiet", "--no-plots"]) == 0
    assert hashlib.sha256((out / "metrics.csv").read_bytes()).hexdigest() == digest
