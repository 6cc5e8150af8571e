"""`survnet plan`: a planner alone in its own process, joining a `survnet run --external-planners` world."""

import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from bridge.config import scenario_from_dict
from bridge.run.loop import RunHooks
from bridge.sitl.engine import run_sitl
from bridge.sitl.external import ExternalPlannerError, config_digest
from bridge.sitl.mavlink.tlog import read_tlog
from tests.sitl.external_world import run_args, start_world_and_planners


@pytest.mark.e2e
def test_external_planner_flies_and_gives_the_same_run(tmp_path):
    world, planners = start_world_and_planners(tmp_path / "ext", "1")
    out, _ = world.communicate(timeout=300)
    plan_out, _ = planners[0].communicate(timeout=60)
    assert world.returncode == 0, out
    assert planners[0].returncode == 0, plan_out
    assert "mission ended at step" in plan_out
    # the external UAV flew: its tlog (written by the planner) holds velocity-only setpoints, and it moved
    frames = read_tlog(tmp_path / "ext" / "tlogs" / "uav1.tlog")
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    mav = mavlink.MAVLink(None)
    msgs = [mav.parse_buffer(f)[0] for _, f in frames]
    sp = [m for m in msgs if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert len(sp) >= 60 and all(m.type_mask == 3527 for m in sp)
    pos = [(m.x, m.y) for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    assert np.hypot(*np.subtract(pos[-1], pos[0])) > 5.0
    traj = np.load(tmp_path / "ext" / "trajectories.npz")
    key = [k for k in traj.files if "uav" in k][0]
    assert np.abs(traj[key][-1, 1] - traj[key][0, 1]).max() > 1.0
    # same seed, all hosted: the same run, byte for byte (noise/loss off, the default)
    hosted = subprocess.run(run_args(tmp_path / "hosted"), capture_output=True, text=True, timeout=300,
                            cwd=Path(__file__).resolve().parents[2])
    assert hosted.returncode == 0, hosted.stderr
    a = (tmp_path / "ext" / "metrics.csv").read_bytes()
    b = (tmp_path / "hosted" / "metrics.csv").read_bytes()
    assert a == b


def _scenario(steps=20, seed=3, **sitl):
    return scenario_from_dict({"seed": seed, "steps": steps, "ground": {"n_agents": 60}, "uav": {"mobility": "multicopter"},
                               "engine": "sitl", "output": {"plots": False},
                               "sitl": {"mock_base_port": 0, **sitl}})


def _world_in_thread(sc):
    """Run the world in a thread; returns (thread, urls of the external planners, result box)."""
    box, started, result = {}, threading.Event(), {}

    def announce(urls):
        box.update(urls)
        started.set()

    world = threading.Thread(target=lambda: result.update(r=run_sitl(sc, RunHooks(announce=announce))))
    world.start()
    assert started.wait(30)
    return world, box, result


def _freeze_planner(monkeypatch, uav: int, from_step: int, sleep_s: float) -> None:
    """Make UAV ``uav``'s planner hang for ``sleep_s`` at ``from_step``, then die (links left open)."""
    from bridge.sitl import node as node_mod

    real = node_mod.PlannerNode.decide_phase

    def frozen(self, step, *a, **k):
        if self.uav_id == uav and step >= from_step:
            time.sleep(sleep_s)
            raise _Freeze
        return real(self, step, *a, **k)

    monkeypatch.setattr(node_mod.PlannerNode, "decide_phase", frozen)


def _plan_until_frozen(sc, urls, from_step: int, sleep_s: float) -> None:
    """`survnet plan` for UAV 0 in this process (at ``urls``), hanging for ``sleep_s`` at
    ``from_step`` and then dying with its links left open (:func:`_freeze_planner`)."""
    from bridge.sitl.external import run_plan

    with pytest.MonkeyPatch.context() as mp:
        _freeze_planner(mp, 0, from_step, sleep_s)
        with pytest.raises(_Freeze):
            run_plan(sc, 0, urls["autopilot"], urls["radio"], urls["ground"], log=lambda m: None)


@pytest.mark.e2e
def test_world_gives_a_clear_error_when_external_planners_never_come():
    sc = _scenario(external_planners="2", external_timeout_s=0.5)
    got = {}
    with pytest.raises(ExternalPlannerError, match=r"UAV\(s\) \[2\] did not connect within 0.5 s"):
        run_sitl(sc, RunHooks(announce=got.update))
    assert set(got) == {2} and got[2]["autopilot"].startswith("tcp:127.0.0.1:")


@pytest.mark.e2e
def test_the_command_line_says_so_on_a_line_of_its_own_after_the_progress_bar(tmp_path, capsys):
    """The refusal was printed while the progress bar was still open, on the bar's own line: the
    bar's last redraw (a carriage return) then wrote over it on a terminal."""
    from bridge.cli import main

    rc = main(["run", "scenarios/paper_boids.yaml", "--engine", "sitl", "--steps", "5", "--external-planners", "1",
               "--external-timeout", "0.5", "--set", "sitl.mock_base_port=0", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert rc == 1
    last = err.rstrip("\n").split("\n")[-1]  # what stays on screen last: no redraw after it
    assert last.startswith("survnet: error: external planners for UAV(s) [1] did not connect within 0.5 s")
    assert "\r" not in last


@pytest.mark.e2e
def test_dead_external_planner_is_handled_like_a_killed_one():
    """An external planner that stops answering: the run goes on, its UAV stops (GUID_TIMEOUT)."""
    sc = _scenario(30, external_planners="0", external_step_timeout_s=1.0)
    world, urls, result = _world_in_thread(sc)
    # a planner that freezes at step 8 (links open, no answer) for longer than the step timeout
    _plan_until_frozen(sc, urls[0], 8, 2.5)
    world.join(120)
    r = result["r"]
    assert r.steps_done == 30 and not r.partial
    assert any("external planner 0" in e and "killed" in e for e in r.extra["events"])
    xy = r.uav_xy
    assert float(np.hypot(*(xy[28, 0] - xy[27, 0]))) < 0.05  # stopped by the velocity timeout


class _Freeze(Exception):
    pass


def test_external_planner_ids_and_digest():
    from bridge.config import ConfigError

    assert _scenario(external_planners="2, 0,2").sitl.external_planners == (0, 2)
    assert _scenario(external_planners=[2, 0]).sitl.external_planners == (0, 2)  # a YAML list
    assert _scenario(external_planners=1).sitl.external_planners == (1,)  # --set sitl.external_planners=1
    for bad in ("4", "x", [True]):
        with pytest.raises(ConfigError, match="sitl.external_planners"):
            _scenario(external_planners=bad)
    a, b = _scenario(), _scenario(seed=4)
    assert config_digest(a, 1) == config_digest(_scenario(external_planners="1", mock_base_port=5760), 1)
    assert config_digest(a, 1) != config_digest(b, 1) and config_digest(a, 1) != config_digest(a, 2)


@pytest.mark.e2e
def test_killed_external_planner_connects_again_and_resumes():
    from bridge.sitl.external import run_plan

    sc = _scenario(1000, external_planners="0", external_step_timeout_s=1.0)
    world, urls, result = _world_in_thread(sc)
    u = urls[0]
    _plan_until_frozen(sc, u, 8, 1.5)
    assert run_plan(sc, 0, u["autopilot"], u["radio"], u["ground"], log=lambda m: None) == 0  # a new one
    world.join(120)
    r = result["r"]
    assert r.steps_done == 1000 and not r.partial
    ev = r.extra["events"]
    back = [e for e in ev if "connected again" in e]
    assert any("killed" in e for e in ev) and back, ev
    t_back = int(back[0].split()[1].rstrip(":"))
    assert t_back < 990
    xy = r.uav_xy
    assert max(float(np.hypot(*(xy[t + 1, 0] - xy[t, 0]))) for t in range(t_back + 2, min(t_back + 60, 998))) > 0.3
