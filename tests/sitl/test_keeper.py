"""The setpoint keeper (bridge/sitl/keeper.py): in real time, a step loop busy for longer than PX4's
offboard-loss timeout must not lose OFFBOARD, as it did on real PX4 SIH at the mission's first step."""

from __future__ import annotations

import pytest

from bridge.config import scenario_from_dict
from bridge.run.loop import RunHooks
from bridge.sitl import keeper
from bridge.sitl.engine import run_sitl
from bridge.sitl.faults import Faults
from mock_autopilot import MockFleet
from mock_autopilot.px4.link import Px4Ports

pytestmark = pytest.mark.e2e
SPEEDUP = 4.0  # PX4's offboard loss: 0.5 x factor = 2 s of its clock, 0.5 wall s at any factor


def _fly(tmp_path, stall_s: float):
    fleet = MockFleet(2, base_port=0, lockstep=False, speedup=SPEEDUP, boot="fast", firmware="px4",
                      px4_ports=Px4Ports.free())
    fleet.start()
    try:
        urls = ",".join(e["url"] for e in fleet.endpoints())
        sc = scenario_from_dict({"seed": 4, "steps": 12, "engine": "sitl", "ground": {"n_agents": 30},
                                 "uav": {"n_uavs": 2}, "planner": {"kind": "relay"}, "output": {"plots": False},
                                 "sitl": {"speedup": SPEEDUP, "autopilots": urls}})
        return run_sitl(sc, RunHooks(out_dir=tmp_path / "run"), faults=Faults(stall={4: stall_s}))
    finally:
        fleet.close()


def test_a_step_loop_busy_for_three_offboard_loss_timeouts_keeps_every_px4_in_offboard(tmp_path):
    r = _fly(tmp_path, stall_s=1.5)
    assert not r.partial and r.steps_done == 12, r.extra
    assert r.extra["uavs_released"] == [] and r.extra["uavs_alive_at_end"] == 2, r.extra["events"]
    assert "step 4: the step loop stalls for 1.5 wall s" in r.extra["events"]


def test_without_the_keeper_the_same_stall_loses_offboard(tmp_path, monkeypatch):
    """The fault is real: with the keeper never sending, PX4 (the mock) leaves OFFBOARD."""
    monkeypatch.setattr(keeper, "LATE_PERIODS", 1e9)
    r = _fly(tmp_path, stall_s=1.5)
    assert r.extra["uavs_released"] == [0, 1], r.extra["events"]
    assert any("left OFFBOARD" in e for e in r.extra["events"]), r.extra["events"]
