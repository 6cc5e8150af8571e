"""A relief handover flown end to end against real ArduCopter SITL (issue 22, acceptance 3), started
cold by survnet (``--ardupilot``). Skips without a binary:

    SURVNET_ARDUPILOT_BIN=/opt/ardupilot/arducopter \\
        .venv/bin/python -m pytest -m ardupilot tests/sitl/test_operations_ardupilot.py

A 3-minute pack (``uav.endurance_min: 3``: BATT_CAPACITY 1406 mAh set at launch in an extra
``--defaults`` file; SITL's simulated pack stays its unlimited SIM_BATT_CAP_AH 0, so only the
battery monitor's count runs out, as it does in process and on the mock), 1 UAV on station and
1 spare at the base: the first UAV calls at once (its take-off already spent what a 3-minute
pack can spare), flies home, LANDs and disarms; the spare arms, takes off in GUIDED, flies out
and its planner takes over; after a 1-minute turnaround the first UAV's battery monitor is reset.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.cli import main
from tests.sitl.test_ardupilot import BIN, _defaults, _modes_in_tlog, _running_sitls, _unexpected, needs_bin
from tests.sitl.test_operations import armed_in_tlog, tlog_messages

pytestmark = [pytest.mark.ardupilot, pytest.mark.e2e, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[2]
GUIDED, LAND = 4, 9


@needs_bin
def test_real_arducopter_flies_a_relief_handover_end_to_end(tmp_path):
    out = tmp_path / "run"
    rc = main(["run", str(ROOT / "scenarios/paper_boids.yaml"), "--ardupilot", BIN, "--steps", "260",
               "--out", str(out), "--quiet", "--no-plots", "--set", "sitl.speedup=10",
               "--set", f"sitl.ardupilot.defaults={_defaults()}", "--set", "uav.mobility=multicopter",
               "--set", "uav.n_uavs=1", "--set", "uav.spares=1", "--set", "uav.endurance_min=3",
               "--set", "uav.turnaround_min=1", "--set", "planner.kind=relay", "--set", "ground.n_agents=40"])
    s = json.loads((out / "summary.json").read_text())
    assert rc == 0 and not s["partial"] and not _unexpected(s["sitl"]["events"]), s["sitl"]
    ops = s["operations"]
    assert ops["handovers"] >= 1 and ops["landings"] >= 1 and ops["uavs_lost"] == 0
    assert ops["min_landing_battery_pct"] >= 20.0 and ops["capacity_mah"] == pytest.approx(1405.7, abs=0.1)
    assert any("UAV 1 on station in place of UAV 0" in e for e in s["sitl"]["operation_events"])
    assert "BATT_CAPACITY 1406" in (out / "ardupilot" / "operation.parm").read_text()
    t0, t1 = out / "tlogs" / "uav0.tlog", out / "tlogs" / "uav1.tlog"
    # UAV 0: GUIDED, then LAND (its own choice of a handover) and disarmed at the base; its battery
    # monitor reset by MAV_CMD_BATTERY_RESET after the turnaround (ACCEPTED by ArduCopter)
    modes0 = _modes_in_tlog(t0, 1)
    assert GUIDED in modes0 and LAND in modes0[modes0.index(GUIDED):]
    msgs = tlog_messages(t0, 1)
    k = next(k for k, m in enumerate(msgs) if m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_BATTERY_RESET)
    assert msgs[k].result == mavlink.MAV_RESULT_ACCEPTED
    before = [m.current_consumed for m in msgs[:k] if m.get_type() == "BATTERY_STATUS"]
    after = [m.current_consumed for m in msgs[k:] if m.get_type() == "BATTERY_STATUS"]
    assert before[-1] > 1000 and after[0] < 20          # 3-minute pack nearly spent, then a fresh one
    # UAV 1: disarmed on the ground at the base, then armed, GUIDED, out to the station
    armed1 = armed_in_tlog(t1, 2)
    assert not armed1[0] and True in armed1 and GUIDED in _modes_in_tlog(t1, 2)
    xy = np.load(out / "trajectories.npz")["uav_xy"]
    base = np.array([500.0, 500.0])
    assert np.hypot(*(xy[0, 1] - base)) <= 5.0 and np.hypot(*(xy[200, 0] - base)) <= 5.0
    arrived = int(next(e for e in s["sitl"]["operation_events"] if "UAV 1 on station in place of UAV 0" in e).split()[1][:-1])
    assert np.hypot(*(xy[arrived, 1] - base)) > 150.0   # the spare out at UAV 0's station
    time.sleep(0.5)
    assert not _running_sitls(out)


@needs_bin
def test_the_operation_parameters_reach_arducopter_through_its_defaults(tmp_path):
    """BATT_CAPACITY and the wind (SIM_WIND_SPD, SIM_WIND_DIR, SIM_WIND_TURB) in the file given after --defaults are
    what a launched ArduCopter SITL then has (read back with PARAM_REQUEST_READ); with the defaults
    survnet picks (its own file unless a copter.parm lies beside the binary) a battery monitor
    too: without one (BATT_MONITOR 0) ArduCopter sends no BATTERY_STATUS for the relief to read."""
    import signal
    import socket
    import subprocess

    from bridge.config import load_scenario
    from bridge.sitl.ardupilot import _free_block, _free_udp_port, command_line, resolve_defaults
    from bridge.sitl.autopilots import with_operation

    sc = load_scenario(str(ROOT / "scenarios/paper_boids.yaml"),
                       {"uav.endurance_min": 3, "world.wind_m_s": 5, "world.wind_dir_deg": 90,
                        "world.wind_turb_m_s": 1.5})
    defaults = with_operation(sc, resolve_defaults(BIN), tmp_path)
    base = _free_block()
    cmd = command_line(BIN, 0, 1, "-35.36,149.16,584,0", 5, defaults, base, _free_udp_port())
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    got: dict[str, float] = {}
    try:
        for _ in range(100):
            try:
                sock = socket.create_connection(("127.0.0.1", base), timeout=1)
                break
            except OSError:
                time.sleep(0.1)
        parser, packer = mavlink.MAVLink(None), mavlink.MAVLink(None, 255, 190)
        parser.robust_parsing = True
        sock.settimeout(0.5)
        deadline = time.monotonic() + 30
        wanted = ("BATT_CAPACITY", "SIM_WIND_SPD", "SIM_WIND_DIR", "SIM_WIND_TURB", "BATT_MONITOR")
        while len(got) < len(wanted) and time.monotonic() < deadline:
            for name in wanted:
                sock.sendall(mavlink.MAVLink_param_request_read_message(1, 1, name.encode(), -1).pack(packer))
            try:
                data = sock.recv(65536)
            except socket.timeout:
                continue
            # ArduCopter also announces parameters it sets itself while booting (COMPASS_DEV_ID, ...) with
            # unsolicited PARAM_VALUEs; only the answers to our reads are the test's.
            got.update({m.param_id: m.param_value for m in parser.parse_buffer(data) or []
                        if m.get_type() == "PARAM_VALUE" and m.param_id in wanted})
        sock.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(10)
    assert got == {"BATT_CAPACITY": 1406.0, "SIM_WIND_SPD": 5.0, "SIM_WIND_DIR": 90.0, "SIM_WIND_TURB": 1.5,
                   "BATT_MONITOR": 4.0}
