"""Swarms past MAVLink's 8-bit system ids: the in-process engine flies them, sitl says why it cannot."""

import subprocess
import sys
from pathlib import Path

import numpy as np

from bridge.config import SITL_MAX_UAVS, load_scenario
from bridge.inprocess.engine import run_inprocess

ROOT = Path(__file__).resolve().parents[2]
BOIDS = str(ROOT / "scenarios" / "paper_boids.yaml")


def test_a_256_uav_swarm_flies_in_process_every_uav_planned_and_moving():
    r = run_inprocess(load_scenario(BOIDS, {"steps": 12, "uav.n_uavs": 256, "seed": 3}))
    assert r.uav_xy.shape[1] == 256 and not r.partial
    moved = np.hypot(*(r.uav_xy[-1] - r.uav_xy[0]).T)
    assert np.count_nonzero(moved > 0.0) > 200  # each UAV runs its own GA: nearly all of them move


def test_the_sitl_engine_refuses_more_uavs_than_it_has_system_ids_with_exit_2():
    proc = subprocess.run([sys.executable, "-m", "bridge.cli", "run", BOIDS, "--engine", "sitl", "--steps", "3",
                           "--set", f"uav.n_uavs={SITL_MAX_UAVS + 1}", "--out", "/nonexistent/never-written"],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("survnet: error:") and "Traceback" not in proc.stderr
    assert f"{SITL_MAX_UAVS + 1} UAVs are more than the sitl engine's {SITL_MAX_UAVS}" in proc.stderr
    assert "system id" in proc.stderr
