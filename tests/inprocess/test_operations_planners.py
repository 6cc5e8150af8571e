"""Planners on a changing fleet (issue 22 item 5): static, relay, swarm-ga and the oracle fly while
UAVs go home, spares arrive, batteries are swapped and one UAV dies."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bridge.config import load_scenario
from bridge.inprocess.engine import run_inprocess

ROOT = Path(__file__).resolve().parents[2]
BOIDS = str(ROOT / "scenarios" / "paper_boids.yaml")
STEPS = 900


CASES = [("static", "kinematic"), ("relay", "kinematic"), ("swarm-ga", "kinematic"), ("oracle", "kinematic"),
         ("paper-ga", "kinematic"), ("relay", "multicopter"), ("swarm-ga", "multicopter")]


@pytest.mark.parametrize("kind,mobility", CASES)
def test_planner_flies_through_reliefs_and_a_loss(kind, mobility):
    # 8 minutes of endurance: every UAV calls by ~270 s; 1 minute turnaround: back out by ~450 s
    sc = load_scenario(BOIDS, {"steps": STEPS, "planner.kind": kind, "uav.endurance_min": 8, "uav.spares": 2,
                               "uav.turnaround_min": 1, "faults.uav_loss": [200], "uav.mobility": mobility})
    r = run_inprocess(sc)
    ops = r.extra["operations"]
    on = r.metrics["on_station"]
    assert not r.partial and r.steps_done == STEPS, r.extra.get("failure")
    assert ops["uavs_lost"] == 1 and ops["handovers"] >= 3
    assert ops["min_landing_battery_pct"] >= sc.uav.reserve_pct
    fleet = on + r.metrics["in_transit"] + r.metrics["on_ground"]
    assert np.all(fleet[:200] == 6) and np.all(fleet[201:] == 5)     # the lost one is in no count
    # at most one more than the stations, for the step a relief and the relieved overlap
    assert on.max() <= 5 and np.mean(on <= 4) > 0.95 and np.mean(on >= 1) > 0.95
    # the metrics stay what they are: a partition of the 100 agents, coverage within them
    n = sc.ground.n_agents
    assert np.all(r.metrics["largest"] <= n) and np.all(r.metrics["coverage"] <= n)
    assert np.all(r.metrics["largest"] >= r.metrics["second"])
    # the spares (UAVs 4, 5) are flown by a planner once on station: their speed genes are its
    # decisions (0 while not on station); static's genes are 0 throughout
    genes = r.uav_speed_gene
    assert genes.shape == (STEPS, 6)
    planned = genes[:, 4:] != 0.0
    assert (planned.any() if kind != "static" else not planned.any())
    assert not planned[:200].any()             # not before the first calls (~270 s): not planned on the ground
