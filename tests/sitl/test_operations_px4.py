"""A relief handover flown end to end against real PX4 SITL (SIH quad, v1.15.2), started cold by
survnet (``--px4``). Skips without a binary:

    SURVNET_PX4_BIN=/opt/px4/bin/px4 .venv/bin/python -m pytest -m px4 tests/sitl/test_operations_px4.py

A 4-minute pack (``uav.endurance_min: 4``: PX4 SITL's battery simulator set over MAVLink at
start-up, SIM_BAT_DRAIN 240 s, SIM_BAT_MIN_PCT 0, BAT1_V_LOAD_DROP 0), 1 UAV on station and 1
spare at the base. The first UAV reads its pack from BATTERY_STATUS battery_remaining, calls,
flies home in OFFBOARD, AUTO.LANDs and PX4 disarms it; PX4's simulator refills the pack on the
disarm (there is no MAV_CMD_BATTERY_RESET on PX4); the spare arms, takes off, goes OFFBOARD,
flies out and its planner takes over.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.cli import main
from bridge.sitl.mavlink.tlog import read_tlog
from tests.sitl.test_operations import tlog_messages
from tests.sitl.test_px4 import BIN, _faults, _px4_modes, _running_px4, needs_bin

pytestmark = [pytest.mark.px4, pytest.mark.e2e, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[2]


def _px4_sysid(path: Path) -> int:
    """The system id of the PX4 in a tlog (its HEARTBEATs')."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return next(m.get_srcSystem() for _, frame in read_tlog(path) for m in parser.parse_buffer(frame) or []
                if m.get_type() == "HEARTBEAT" and m.autopilot == mavlink.MAV_AUTOPILOT_PX4)


@needs_bin
def test_real_px4_flies_a_relief_handover_end_to_end(tmp_path):
    out = tmp_path / "run"
    rc = main(["run", str(ROOT / "scenarios/paper_boids.yaml"), "--px4", BIN, "--steps", "300",
               "--out", str(out), "--quiet", "--no-plots", "--set", "sitl.speedup=2",
               "--set", "uav.mobility=multicopter", "--set", "uav.n_uavs=1", "--set", "uav.spares=1",
               "--set", "uav.endurance_min=4", "--set", "uav.turnaround_min=1", "--set", "planner.kind=relay",
               "--set", "ground.n_agents=40"])
    s = json.loads((out / "summary.json").read_text())
    assert rc == 0 and not s["partial"] and not _faults(s["sitl"]["events"]), s["sitl"]
    ops = s["operations"]
    assert ops["handovers"] >= 1 and ops["landings"] >= 1 and ops["uavs_lost"] == 0
    assert ops["min_landing_battery_pct"] >= 20.0 and ops["energy_wh"] > 0.0
    assert any("UAV 1 on station in place of UAV 0" in e for e in s["sitl"]["operation_events"])
    t0 = out / "tlogs" / "uav0.tlog"
    msgs = tlog_messages(t0, _px4_sysid(t0))  # instance N is sysid N + 1: N = 0 may be taken (another PX4)
    assert {m.param_id: m.param_value for m in msgs if m.get_type() == "PARAM_VALUE"
            and m.param_id in ("SIM_BAT_DRAIN", "SIM_BAT_MIN_PCT")} == {"SIM_BAT_DRAIN": 240.0, "SIM_BAT_MIN_PCT": 0.0}
    # UAV 0: OFFBOARD, then AUTO.LAND and disarmed by PX4; its pack full again after that
    modes = _px4_modes(t0)
    land = modes.index((4, 6, True))
    assert (6, 0, True) in modes[:land] and any(not armed for *_, armed in modes[land:])
    batt = [m.battery_remaining for m in msgs if m.get_type() == "BATTERY_STATUS"]
    low = int(np.argmin(batt))
    assert batt[low] <= 30 and max(batt[low:]) >= 95
    # UAV 1: disarmed at the base, then armed, taken off and OFFBOARD out to the station
    modes1 = _px4_modes(out / "tlogs" / "uav1.tlog")
    assert not modes1[0][2] and (6, 0, True) in modes1
    xy = np.load(out / "trajectories.npz")["uav_xy"]
    base = np.array([500.0, 500.0])
    arrived = int(next(e for e in s["sitl"]["operation_events"] if "UAV 1 on station in place of UAV 0" in e).split()[1][:-1])
    assert np.hypot(*(xy[0, 1] - base)) <= 5.0 and np.hypot(*(xy[arrived, 1] - base)) > 100.0
    assert not [m for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_BATTERY_RESET]
    time.sleep(0.5)
    assert not _running_px4(out / "px4")
