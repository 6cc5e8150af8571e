"""SIGTERM during a sitl run: UAVs landed, logs and metrics flushed, run marked partial (exit 130)."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bridge.sitl.mavlink.tlog import read_tlog

pytestmark = pytest.mark.e2e
ROOT = Path(__file__).resolve().parents[2]


def test_sigterm_lands_flushes_and_marks_partial(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "bridge.cli", "run", str(ROOT / "scenarios/paper_boids.yaml"), "--engine", "sitl",
         "--steps", "20000", "--set", "sitl.mock_base_port=0", "--no-plots", "--quiet", "--out", str(out)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    tlog = out / "tlogs" / "uav0.tlog"
    while time.monotonic() < deadline and not (tlog.exists() and tlog.stat().st_size > 20000):
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["partial"] is True and 0 < summary["steps_done"] < 20000
    assert (out / "metrics.csv").read_text().count("\n") == summary["steps_done"] + 1
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    mav = mavlink.MAVLink(None)
    msgs = [mav.parse_buffer(f)[0] for _, f in read_tlog(tlog)]
    lands = [m for m in msgs if m.get_type() == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_DO_SET_MODE
             and int(m.param2) == 9]
    assert lands, "LAND was commanded"
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
    assert not (hb[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED), "landed and disarmed"
