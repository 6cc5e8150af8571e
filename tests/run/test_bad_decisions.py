"""A decision no vehicle may fly (NaN, an infinity, 1e6 m/s) is a planner error, as a raise is.

Before, NaN and infinities went out as 0 (the UAV hovered; the run looked like ``static`` and
exited 0) and 1e6 m/s went to the autopilot as it was.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge import cli
from bridge.sitl.mavlink.tlog import read_tlog
from planner.types import Decision, coverage_broadcast

BOIDS = str(Path(__file__).resolve().parents[2] / "scenarios" / "paper_boids.yaml")
BAD = {"nan": (math.nan, 0.0), "inf": (0.0, -math.inf), "fast": (1e6, 0.0)}
MAX_SPEED_M_S = 100.0  # planner.types.MAX_SPEED_M_S (imported where it is tested: the tests run on older code)
SAID = {"nan": "returned a non-finite velocity (nan, 0.0)", "inf": "returned a non-finite velocity (0.0, -inf)",
        "fast": "returned a velocity of 1e+06 m/s (1e+06, 0), beyond the 100 m/s any planner may ask for"}


class BadPlanner:
    """Flies 2 m/s north, then at step 5 returns ``planner.options.bad`` (a key of BAD) for UAV 1."""

    def __init__(self, params, rng):
        self.bad = BAD[params.options["bad"]]

    def broadcast(self, view):
        return coverage_broadcast(view)

    def decide(self, obs):
        if obs.local.step >= 5 and obs.local.uav_id == 1:
            return Decision(velocity_xy_m_s=np.array(self.bad))
        return Decision(velocity_xy_m_s=np.array([2.0, 0.0]))


def _run(out, bad, *extra) -> int:
    return cli.main(["run", BOIDS, "--steps", "30", "--quiet", "--no-plots", "--out", str(out),
                     "--planner", "tests.run.test_bad_decisions:BadPlanner", "--set", f"planner.options.bad={bad}", *extra])


def _check_failed(out, err, bad, engine):
    named = f"UAV 1's planner tests.run.test_bad_decisions:BadPlanner.decide {SAID[bad]}"
    assert f"survnet: error: run failed at step 6: PlannerError: {named}" in err, err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    block = summary["sitl"] if engine == "sitl" else summary
    assert named in block["failure"] and block["failure"].startswith("at step 6:")
    assert summary["partial"] is True and summary["steps_done"] == 5


@pytest.mark.parametrize("bad", sorted(BAD))
@pytest.mark.parametrize("mobility", ["kinematic", "multicopter"])
def test_a_bad_decision_in_process_ends_the_run_as_a_planner_error(tmp_path, capsys, bad, mobility):
    rc = _run(tmp_path / "r", bad, "--set", f"uav.mobility={mobility}")
    assert rc == 1
    _check_failed(tmp_path / "r", capsys.readouterr().err, bad, "inprocess")


def _setpoints(tlog):
    mav = mavlink.MAVLink(None)
    msgs = [mav.parse_buffer(f)[0] for _, f in read_tlog(tlog)]
    return [m for m in msgs if m is not None and m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]


@pytest.mark.e2e
@pytest.mark.parametrize("bad", sorted(BAD))
def test_a_bad_decision_over_mavlink_never_reaches_the_autopilot_and_the_uavs_land(tmp_path, capsys, bad):
    out = tmp_path / "r"
    rc = _run(out, bad, "--engine", "sitl", "--set", "sitl.mock_base_port=0", "--set", "sitl.mock_boot=fast")
    assert rc == 1
    _check_failed(out, capsys.readouterr().err, bad, "sitl")
    for i in range(4):
        sp = _setpoints(out / "tlogs" / f"uav{i}.tlog")
        assert sp, i  # it flew, with setpoints every one of them finite and within the bound
        assert all(math.isfinite(m.vx) and math.isfinite(m.vy) and math.hypot(m.vx, m.vy) <= MAX_SPEED_M_S
                   for m in sp), i
    events = json.loads((out / "summary.json").read_text())["sitl"]["events"]
    assert not [e for e in events if e.startswith("landing")], events  # every UAV landed


def test_the_check_names_each_kind_of_bad_decision():
    from bridge.run.core import PlannerError, call_planner, decision_problem
    from planner import types

    assert types.MAX_SPEED_M_S == MAX_SPEED_M_S
    class P:
        def __init__(self, out):
            self.out = out

        def decide(self, obs):
            return self.out

    ok = Decision(velocity_xy_m_s=np.array([MAX_SPEED_M_S, 0.0]))
    assert call_planner(0, P(ok), "decide", None) is ok  # the bound itself is allowed
    assert decision_problem(Decision(velocity_xy_m_s=[3.0, 4.0])) is None  # a list is two numbers too
    for out, said in [(None, "None, not a planner.types.Decision"),
                      (Decision(velocity_xy_m_s=np.zeros(3)), "not two numbers"),
                      (Decision(velocity_xy_m_s=np.array([70.8, 70.8])), "a velocity of 100.1 m/s"),
                      (Decision(velocity_xy_m_s=np.array([math.nan, math.nan])), "non-finite velocity (nan, nan)")]:
        with pytest.raises(PlannerError, match=r"UAV 3's planner tests\.run\.test_bad_decisions:.*P\.decide returned "):
            call_planner(3, P(out), "decide", None)
        assert said in decision_problem(out)


@pytest.mark.e2e
def test_a_bad_decision_of_an_external_planner_lands_its_vehicle_and_fails_the_run(tmp_path):
    from bridge.config import scenario_from_dict
    from bridge.sitl.external import run_plan
    from tests.sitl.test_external import _world_in_thread

    sc = scenario_from_dict({"seed": 3, "steps": 30, "ground": {"n_agents": 60}, "uav": {"mobility": "multicopter"},
                             "engine": "sitl", "output": {"plots": False},
                             "planner": {"kind": "tests.run.test_bad_decisions:BadPlanner", "options": {"bad": "nan"}},
                             "sitl": {"mock_base_port": 0, "mock_boot": "fast", "external_planners": "1"}})
    world, urls, result = _world_in_thread(sc)
    said = []
    u = urls[1]
    rc = run_plan(sc, 1, u["autopilot"], u["radio"], u["ground"], tlog_path=tmp_path / "uav1.tlog", log=said.append)
    world.join(120)
    assert rc == 1
    assert any("failed at step 6: PlannerError: UAV 1's planner tests.run.test_bad_decisions:BadPlanner.decide "
               "returned a non-finite velocity (nan, 0.0); LAND sent" in s for s in said), said
    r = result["r"]
    assert r.partial and r.steps_done == 5, r.extra
    assert r.extra["failure"].startswith("at step 6: PlannerError: UAV 1's external planner (survnet plan) failed")
    sp = _setpoints(tmp_path / "uav1.tlog")
    assert sp and all(math.isfinite(m.vx) and math.isfinite(m.vy) for m in sp)
    mav = mavlink.MAVLink(None)
    sent = [mav.parse_buffer(f)[0] for _, f in read_tlog(tmp_path / "uav1.tlog")]
    assert any(m is not None and m.get_type() == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_DO_SET_MODE
               and int(m.param2) == 9 for m in sent)  # LAND
