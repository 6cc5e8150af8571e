"""Runs against real PX4 SITL (SIH quad, ``px4``), started cold by the tests. Skips without a binary.

    SURVNET_PX4_BIN=/path/to/build/px4_sitl_default/bin/px4 [SURVNET_ARDUPILOT_BIN=/path/to/arducopter] \\
        .venv/bin/python -m pytest -m px4 tests/sitl/test_px4.py

The binary is one built from PX4's public source (v1.15.2; docs/SITL.md), its ``etc/`` beside its
``bin/`` as PX4's build leaves them; ``.ci/run`` also looks at ``/opt/px4/bin/px4``. The SITLs run
at ``PX4_SIM_SPEED_FACTOR=5`` (measured 4.86x), so a cold start (ARM refused for ~36 s of PX4's
clock) takes about 8 wall seconds.
"""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.cli import main
from bridge.config import scenario_from_dict
from bridge.run.geometry import autopilot_homes, initial_uav_positions
from bridge.run.loop import RunHooks
from bridge.sitl import px4
from bridge.sitl.engine import run_sitl
from bridge.sitl.faults import Faults
from bridge.sitl.mavlink.tlog import read_tlog
from bridge.sitl.vehicle.profile_px4 import split

pytestmark = [pytest.mark.px4, pytest.mark.e2e, pytest.mark.slow]
BIN = os.environ.get("SURVNET_PX4_BIN", "")
AP_BIN = os.environ.get("SURVNET_ARDUPILOT_BIN", "")
ROOT = Path(__file__).resolve().parents[2]
SPEEDUP = 2.0
needs_bin = pytest.mark.skipif(not (BIN and os.access(BIN, os.X_OK)),
                               reason="SURVNET_PX4_BIN not set to a PX4 SITL px4 binary "
                                      "(PX4 v1.15.2 built from PX4's source, etc/ beside bin/; docs/SITL.md)")
#: start-up notes that are facts of the SITL, not faults: PX4_HOME_ALT has no effect on this build,
#: and a loaded machine keeps a SITL below its speed factor
# notes, not faults: a home altitude taken as PX4 has it, a clock below its speed-up on a loaded
# machine, a cold SIH takeoff that stayed on the ground and was tried again (profile_px4.fly_up)
NOTES = ("home altitude", "real time but sitl.speedup", "runs at", "did not leave the ground")


def _scenario(n: int, steps: int, speedup: float = SPEEDUP, **sitl) -> dict:
    return {"seed": 3, "steps": steps, "engine": "sitl", "ground": {"n_agents": 40},
            "uav": {"n_uavs": n, "mobility": "multicopter"}, "planner": {"kind": "relay"},
            "output": {"plots": False}, "sitl": {"speedup": speedup, **sitl}}


def _faults(events: list[str]) -> list[str]:
    return [e for e in events if not any(n in e for n in NOTES)]


def _px4_modes(path: Path) -> list[tuple[int, int, bool]]:
    """(main, sub, armed) of every HEARTBEAT from a PX4 in a tlog."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return [(*split(m.custom_mode), bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED))
            for _, frame in read_tlog(path) for m in parser.parse_buffer(frame) or []
            if m.get_type() == "HEARTBEAT" and m.autopilot == mavlink.MAV_AUTOPILOT_PX4]


def _offboard_then_land(modes: list) -> bool:
    """OFFBOARD (main 6) held armed from its first sight until AUTO.LAND (4.6) at the end."""
    armed = [(a, b) for a, b, armed in modes if armed]
    k = armed.index((6, 0))
    return set(armed[k:]) <= {(6, 0), (4, 6)} and armed[-1] == (4, 6)


def _running_px4(root: Path) -> list[int]:
    """PIDs of px4 processes whose working folder is under ``root``."""
    pids = []
    for cwd in Path("/proc").glob("[0-9]*/cwd"):
        try:
            if str(cwd.resolve()).startswith(str(root)):
                pids.append(int(cwd.parent.name))
        except OSError:
            continue
    return pids


@needs_bin
def test_four_cold_px4_sitls_started_by_survnet_take_off_fly_offboard_and_land(tmp_path):
    out = tmp_path / "run"
    rc = main(["run", str(ROOT / "scenarios/paper_boids.yaml"), "--px4", BIN, "--steps", "40", "--out", str(out),
               "--quiet", "--no-plots", "--set", f"sitl.speedup={SPEEDUP:g}", "--set", "planner.kind=relay"])
    s = json.loads((out / "summary.json").read_text())
    assert rc == 0 and not s["partial"], s["sitl"]
    assert s["sitl"]["uavs_alive_at_end"] == 4 and not _faults(s["sitl"]["events"]), s["sitl"]
    uav_xy = np.load(out / "trajectories.npz")["uav_xy"]
    assert np.all(np.abs(uav_xy[0] - initial_uav_positions(4, 300.0, 1000.0)) < 25.0)  # at its start corner
    for i in range(4):
        assert _offboard_then_land(_px4_modes(out / "tlogs" / f"uav{i}.tlog"))
        assert (out / "px4" / f"uav{i}" / "px4.log").stat().st_size > 0
    time.sleep(0.5)
    assert not _running_px4(out / "px4")


@needs_bin
def test_px4_sitls_started_by_hand_then_autopilot_urls(tmp_path):
    """What a user does with --print-homes: each px4 cold in its own folder, then --autopilot.

    At PX4's own speed: survnet cannot restart a SITL it did not start, and four SIH quads at 2x
    beside the other test worker on two cores once starved one's simulated sensors (its px4.log:
    "MAG #0 failed: TIMEOUT", then a failsafe and flight termination during takeoff)."""
    speedup = 1.0
    homes = autopilot_homes(scenario_from_dict({"uav": {"n_uavs": 4}}))
    procs, urls, taken = [], [], set()
    try:
        for i in range(4):
            n = px4.free_instance(taken)
            wd = tmp_path / f"sitl{i}"
            wd.mkdir()
            env = px4.environment(tuple(float(x) for x in homes[i].split(",")[:3]), speedup)
            procs.append(subprocess.Popen(px4.command_line(BIN, n), cwd=wd, env={**os.environ, **env},
                                          stdout=open(wd / "px4.log", "wb"), stderr=subprocess.STDOUT,
                                          start_new_session=True))
            urls.append(px4.offboard_url(n))
        sc = scenario_from_dict(_scenario(4, 30, speedup, autopilots=",".join(urls)))
        r = run_sitl(sc, RunHooks(out_dir=tmp_path / "run"))
        assert r.steps_done == 30 and not r.partial, r.extra
        assert r.extra["uavs_alive_at_end"] == 4 and not _faults(r.extra["events"]), r.extra
    finally:
        for p in procs:
            px4.stop(p)


@needs_bin
def test_a_setpoint_gap_makes_px4_leave_offboard_and_only_that_uav_is_released(tmp_path):
    """PX4's offboard-loss timeout is 0.5 x PX4_SIM_SPEED_FACTOR = 2.5 s at 5x: a 6 s gap on UAV 1."""
    sc = scenario_from_dict(_scenario(3, 40, firmware="px4", px4={"binary": BIN}))
    r = run_sitl(sc, RunHooks(out_dir=tmp_path / "run"), faults=Faults(setpoint_gap={10: [1]}, gap_s=6.0))
    assert not r.partial and r.steps_done == 40, r.extra
    assert r.extra["uavs_released"] == [1], r.extra["events"]
    assert any("UAV 1 left OFFBOARD" in e for e in r.extra["events"]), r.extra["events"]
    for i in (0, 2):
        assert _offboard_then_land(_px4_modes(tmp_path / "run" / "tlogs" / f"uav{i}.tlog"))


@needs_bin
def test_a_px4_killed_mid_run_is_lost_and_the_others_fly_on(tmp_path):
    sc = scenario_from_dict(_scenario(3, 40, firmware="px4", px4={"binary": BIN}))
    r = run_sitl(sc, RunHooks(out_dir=tmp_path / "run"), faults=Faults(kill_autopilot={10: [2]}))
    assert not r.partial and r.steps_done == 40, r.extra
    assert r.extra["uavs_alive_at_end"] == 2 and r.extra["lost_uavs"].get("2") in ("silent", "unreachable"), r.extra
    ev = r.extra["events"]
    assert any(e.startswith("step ") and "UAV 2 lost: no telemetry" in e for e in ev), ev
    assert any(e.startswith("px4 2 (instance") and "exited with code -9" in e for e in ev), ev
    for i in (0, 1):
        assert _offboard_then_land(_px4_modes(tmp_path / "run" / "tlogs" / f"uav{i}.tlog"))


@needs_bin
@pytest.mark.skipif(not (AP_BIN and os.access(AP_BIN, os.X_OK)), reason="SURVNET_ARDUPILOT_BIN not set too")
def test_a_mixed_fleet_of_two_arducopters_and_two_px4s_launched_by_survnet(tmp_path):
    out = tmp_path / "run"
    shared = ROOT.parent / "shared" / "ardupilot" / "copter.parm"
    extra = ["--set", f"sitl.ardupilot.defaults={shared}"] if shared.is_file() else []
    rc = main(["run", str(ROOT / "scenarios/paper_boids.yaml"), "--ardupilot", AP_BIN, "--px4", BIN,
               "--steps", "40", "--out", str(out), "--quiet", "--no-plots", "--set", f"sitl.speedup={SPEEDUP:g}",
               "--set", "planner.kind=relay", "--set", "sitl.firmware=ardupilot,ardupilot,px4,px4", *extra])
    s = json.loads((out / "summary.json").read_text())
    assert rc == 0 and not s["partial"], s["sitl"]
    assert s["sitl"]["uavs_alive_at_end"] == 4 and not _faults(s["sitl"]["events"]), s["sitl"]
    assert sorted(p.parent.name for p in (out / "ardupilot").glob("uav*/arducopter.log")) == ["uav0", "uav1"]
    assert sorted(p.parent.name for p in (out / "px4").glob("uav*/px4.log")) == ["uav2", "uav3"]
    for i in (2, 3):
        assert _offboard_then_land(_px4_modes(out / "tlogs" / f"uav{i}.tlog"))
