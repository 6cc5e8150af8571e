"""Faults the sitl engine survives, end to end over loopback against the bundled mock."""

import numpy as np
import pytest

from bridge.config import scenario_from_dict
from bridge.sitl.engine import SitlEngine, run_sitl
from bridge.sitl.faults import Faults

pytestmark = pytest.mark.e2e


def _scenario(steps):
    return scenario_from_dict({"seed": 5, "steps": steps, "ground": {"n_agents": 60}, "uav": {"mobility": "multicopter"},
                               "engine": "sitl", "sitl": {"mock_base_port": 0}, "output": {"plots": False}})


def _speed(xy, i, t):
    return float(np.hypot(*(xy[t + 1, i] - xy[t, i])))


def test_planner_killed_then_restarted_uav_stops_then_resumes():
    r = run_sitl(_scenario(60), faults=Faults(kill_planner={10: [1]}, restart_planner={30: [1]}))
    assert r.steps_done == 60 and not r.partial
    xy = r.uav_xy  # row t = after step t+1
    # the velocity timeout (GUID_TIMEOUT 3 s) stops it: still by ~8 s after the kill
    assert _speed(xy, 1, 22) < 0.05 and _speed(xy, 1, 28) < 0.05
    assert max(_speed(xy, 1, t) for t in range(35, 58)) > 0.3  # flies again after the restart
    assert any("restarted" in e for e in r.extra["events"])


def test_autopilot_link_dropped_and_reconnected():
    r = run_sitl(_scenario(40), faults=Faults(drop_link={15: [2]}))
    assert r.steps_done == 40 and not r.partial
    assert max(_speed(r.uav_xy, 2, t) for t in range(20, 38)) > 0.3


def test_uav_lost_for_good_run_goes_on_with_three():
    r = run_sitl(_scenario(40), faults=Faults(lose_uav={10: [3]}))
    assert r.steps_done == 40 and not r.partial
    assert r.extra["uavs_alive_at_end"] == 3
    assert r.extra["uav_steps_alive"] == [40, 40, 40, 10]
    assert r.extra["uav_steps_lost"] == 30  # flown without UAV 3's relay
    lines = SitlEngine.console_lines(r.extra)  # what `survnet run` prints under its result line
    assert "30 UAV-step(s) flown without relays (lost UAVs); 3 of 4 UAVs alive at the end" in "\n".join(lines)


def test_every_uav_lost_ends_the_run_at_once():
    r = run_sitl(_scenario(40), faults=Faults(lose_uav={10: [0, 1], 12: [2, 3]}))
    assert r.partial and r.steps_done == 12, r.extra
    assert r.extra["failure"] == "at step 13: every UAV lost (lost by a fault)"


def test_mock_ports_taken_by_another_run_are_a_clear_refusal_with_nothing_written(tmp_path, capsys):
    import socket
    from pathlib import Path

    from bridge.cli import main

    with socket.socket() as busy:  # another run's mock on the default SERIAL0 port of UAV 0
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        out = tmp_path / "run"
        scen = str(Path(__file__).resolve().parents[2] / "scenarios" / "paper_boids.yaml")
        rc = main(["run", scen, "--engine", "sitl", "--steps", "5", "--out", str(out), "--quiet",
                   "--set", f"sitl.mock_base_port={port}", "--set", "uav.n_uavs=1"])
    err = capsys.readouterr().err
    assert rc == 1 and "survnet: error: the bundled mocks cannot start" in err and "mock_base_port=0" in err
    assert "Traceback" not in err and not (out / "summary.json").exists()
