"""Item 6: a run against ArduPilot SITL (arducopter on tcp 5760+10i). Skips without a binary.

    SURVNET_ARDUPILOT_BIN=/path/to/arducopter [SURVNET_ARDUPILOT_DEFAULTS=/path/copter.parm] \
        .venv/bin/python -m pytest -m ardupilot tests/sitl/test_ardupilot.py
"""

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from bridge.config import scenario_from_dict
from bridge.inprocess import initial_uav_positions
from bridge.sitl.direct import autopilot_homes
from bridge.sitl.engine import run_sitl
from bridge.sitl.link import free_port

pytestmark = [pytest.mark.ardupilot, pytest.mark.e2e, pytest.mark.slow]
BIN = os.environ.get("SURVNET_ARDUPILOT_BIN")


@pytest.mark.skipif(not BIN, reason="SURVNET_ARDUPILOT_BIN not set (path to an arducopter SITL binary)")
def test_two_copters_take_off_fly_the_mission_and_land(tmp_path):
    n, speedup = 2, 5
    start = initial_uav_positions(n, 300.0, 1000.0)
    homes = autopilot_homes(scenario_from_dict({"uav": {"n_uavs": n}}))
    base = free_port() // 10 * 10 if os.environ.get("SURVNET_ARDUPILOT_FREE_PORTS") else 5760
    procs = []
    try:
        for i in range(n):
            cmd = [BIN, "-S", "--model", "+", "--speedup", str(speedup), "-I", str(i), "--sysid", str(i + 1),
                   "--home", homes[i]]
            if os.environ.get("SURVNET_ARDUPILOT_DEFAULTS"):
                cmd += ["--defaults", os.environ["SURVNET_ARDUPILOT_DEFAULTS"]]
            procs.append(subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        urls = ",".join(f"tcp:127.0.0.1:{base + 10 * i}" for i in range(n))
        sc = scenario_from_dict({
            "seed": 1, "steps": 30, "ground": {"n_agents": 50}, "engine": "sitl",
            "uav": {"n_uavs": n, "mobility": "multicopter"}, "output": {"plots": False},
            "sitl": {"autopilots": urls, "speedup": float(speedup), "position_source": "global",
                     "arm_timeout_s": 120.0, "takeoff_timeout_s": 90.0, "heartbeat_timeout_s": 60.0},
        })
        r = run_sitl(sc, out_dir=tmp_path)
        assert r.steps_done == 30 and not r.partial, r.extra
        # GLOBAL_POSITION_INT mapped through the geodetic origin puts each copter at its start corner
        assert np.all(np.abs(r.uav_xy[0] - start) < 20.0)
        assert (Path(tmp_path) / "tlogs" / "uav0.tlog").stat().st_size > 0
        assert not any("landing:" in e for e in r.extra["events"]), r.extra["events"]
    finally:
        for p in procs:
            p.terminate()
            p.wait(timeout=10)
