"""world.wind_turb_m_s flown end to end by ``survnet run``: real ArduCopter SITL (SIM_WIND_TURB in its
operation.parm) and the bundled mock shake a copter holding its station alike, vertically.

    SURVNET_ARDUPILOT_BIN=/opt/ardupilot/arducopter .venv/bin/python -m pytest tests/sitl/test_gusts_ardupilot.py

Horizontally the mock scatters ~0.4 of SITL's (docs/MODEL.md, *Wind and gusts*), and the cm/s of
GLOBAL_POSITION_INT, what the bridge reads from ArduCopter, cannot tell 1-3 cm/s apart: not held here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bridge.cli import main
from tests.sitl.test_ardupilot import BIN, _defaults, needs_bin
from tests.sitl.test_operations import tlog_messages

pytestmark = [pytest.mark.ardupilot, pytest.mark.e2e, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]


def _hover_vz(tlog: Path, alt_m: float = 10.0) -> np.ndarray:
    """The vertical speeds (m/s) a tlog's autopilot reported while it held ``alt_m`` (from 5 s after
    it got there to 2 s before it left for the final landing)."""
    rows = []
    for m in tlog_messages(tlog, 1):
        if m.get_type() == "LOCAL_POSITION_NED":            # the mock's stream
            rows.append((m.time_boot_ms / 1000, m.vz, -m.z))
        elif m.get_type() == "GLOBAL_POSITION_INT":         # ArduCopter's
            rows.append((m.time_boot_ms / 1000, m.vz / 100, m.relative_alt / 1000))
    a = np.array(rows)
    held = np.flatnonzero(np.abs(a[:, 2] - alt_m) < 0.5)
    window = (a[:, 0] >= a[held[0], 0] + 5.0) & (a[:, 0] <= a[held[-1], 0] - 2.0)
    return a[window, 1]


@needs_bin
def test_real_arducopter_and_the_mock_scatter_alike_in_sitls_gusts(tmp_path):
    """T = 4 m/s, one UAV on the static planner (zero velocity setpoints in GUIDED) for 60 steps:
    ArduCopter SITL's vertical speed scatters 0.11-0.13 m/s (docs/MODEL.md), the mock's 0.10-0.12."""
    common = ["--steps", "60", "--quiet", "--no-plots", "--set", "uav.mobility=multicopter", "--set", "uav.n_uavs=1",
              "--set", "planner.kind=static", "--set", "world.wind_turb_m_s=4"]
    real, mock = tmp_path / "real", tmp_path / "mock"
    assert main(["run", str(ROOT / "scenarios/paper_boids.yaml"), "--ardupilot", BIN, "--out", str(real),
                 "--set", "sitl.speedup=10", "--set", f"sitl.ardupilot.defaults={_defaults()}", *common]) == 0
    assert "SIM_WIND_TURB 4\n" in (real / "ardupilot" / "operation.parm").read_text()
    assert main(["run", str(ROOT / "scenarios/paper_boids.yaml"), "--engine", "sitl", "--out", str(mock),
                 "--set", "sitl.mock_base_port=0", *common]) == 0
    sitl_vz, mock_vz = _hover_vz(real / "tlogs" / "uav0.tlog"), _hover_vz(mock / "tlogs" / "uav0.tlog")
    assert len(sitl_vz) >= 60 and len(mock_vz) >= 60        # ~50 s held at 2-4 Hz
    s, k = float(np.std(sitl_vz)), float(np.std(mock_vz))
    assert 0.06 < s < 0.2 and 0.06 < k < 0.2
    assert k == pytest.approx(s, rel=0.4)
