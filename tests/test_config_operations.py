"""Issue 22's scenario keys (relief, wind, losses): checked in bridge/config.py (flown in process:
tests/inprocess/test_operations.py). Absent, a run is today's: unlimited endurance, still air, no losses."""

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from bridge.config import ConfigError, load_scenario, scenario_from_dict
from bridge.models.operations import FaultParams, WorldParams

ROOT = Path(__file__).resolve().parents[1]
BOIDS = ROOT / "scenarios" / "paper_boids.yaml"


def test_absent_keys_are_todays_run():
    s = load_scenario(BOIDS)
    assert s.uav.endurance_min is None and s.uav.spares == 0 and s.uav.base_m is None
    assert s.world.wind_m_s == 0.0 and s.faults.loss_steps == () and s.faults.loss_rate_per_uav_h == 0.0


def test_the_keys_load_and_mean_what_they_say():
    s = scenario_from_dict({"uav": {"endurance_min": 25, "reserve_pct": 30, "base_m": [500, 0], "spares": 6,
                                    "turnaround_min": 10},
                            "world": {"wind_m_s": 8, "wind_dir_deg": 270, "wind_turb_m_s": 2.5},
                            "faults": {"uav_loss": [9000, 300]}})
    assert (s.uav.endurance_min, s.uav.reserve_pct, s.uav.base_m, s.uav.spares) == (25, 30.0, (500, 0), 6)
    assert (s.world.wind_m_s, s.world.wind_dir_deg, s.world.wind_turb_m_s) == (8.0, 270.0, 2.5)
    assert s.faults.loss_steps == (300, 9000) and s.faults.loss_rate_per_uav_h == 0.0
    assert scenario_from_dict({"faults": {"uav_loss": 0.5}}).faults.loss_rate_per_uav_h == 0.5


@pytest.mark.parametrize("text, fragment", [
    ("uav:\n  endurance_min: 0.2\n", "uav.endurance_min: 0.2 is outside 1-1440 minutes"),
    ("uav:\n  endurance_min: soon\n", "uav.endurance_min: expected a number of minutes"),
    ("uav:\n  endurance_min: true\n", "uav.endurance_min: expected a number of minutes"),
    ("uav:\n  reserve_pct: 95\n", "uav.reserve_pct: 95.0 is above the maximum 90.0"),
    ("uav:\n  base_m: [1, 2, 3]\n", "uav.base_m: expected [x, y] in metres"),
    ("uav:\n  base_m: [2000, 5]\n", "uav.base_m: [2000, 5] is off the 1000 m field"),
    ("uav:\n  spares: -1\n", "uav.spares: -1 is below the minimum 0"),
    ("uav:\n  n_uavs: 200\n  spares: 60\n", "uav.spares: 200 UAVs + 60 spares is more than 250"),
    ("uav:\n  turnaround_min: -1\n", "uav.turnaround_min: -1.0 is below the minimum 0.0"),
    ("world:\n  wind_m_s: -3\n", "world.wind_m_s: -3.0 is below the minimum 0.0"),
    ("world:\n  wind_dir_deg: 400\n", "world.wind_dir_deg: 400.0 is above the maximum 360.0"),
    ("world:\n  gust: 3\n", "world.gust: unknown key"),
    ("world:\n  wind_turb_m_s: -1\n", "world.wind_turb_m_s: -1.0 is below the minimum 0.0"),
    ("world:\n  wind_turb_m_s: 12\n", "world.wind_turb_m_s: 12.0 is above the maximum 10.0"),
    ("world:\n  wind_turb_m_s: gusty\n", "world.wind_turb_m_s: "),
    ("faults:\n  uav_loss: [10, 1.5]\n", "faults.uav_loss: expected a list of steps (whole numbers >= 0)"),
    ("faults:\n  uav_loss: [99999]\n", "faults.uav_loss: step 99999 is not within the run's 22000 steps"),
    ("faults:\n  uav_loss: -1\n", "faults.uav_loss: -1 losses per UAV-hour is outside 0-60"),
    ("faults:\n  uav_loss: lots\n", "faults.uav_loss: expected a list of steps or a rate per UAV-hour"),
])
def test_bad_values_name_the_key(text, fragment):
    # (that a file's errors also name the file is tests/test_config.py's)
    with pytest.raises(ConfigError, match=re.escape(fragment)):
        scenario_from_dict(yaml.safe_load(text), "ops.yaml")


def test_cli_refuses_a_bad_value_with_exit_2_and_no_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "bridge.cli", "config", str(BOIDS), "--set", "uav.base_m=[1]"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("survnet: error: ") and "uav.base_m" in proc.stderr


def test_a_gust_alone_is_a_wind_and_a_bad_one_exits_2(tmp_path):
    from bridge.models.operations import has_wind

    assert has_wind(scenario_from_dict({"world": {"wind_turb_m_s": 1.5}}))
    assert not has_wind(scenario_from_dict({"world": {"wind_turb_m_s": 0}}))
    proc = subprocess.run([sys.executable, "-m", "bridge.cli", "config", str(BOIDS), "--set", "world.wind_turb_m_s=50"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("survnet: error: ") and "world.wind_turb_m_s" in proc.stderr


def test_limits_hold_from_python_too():
    with pytest.raises(ValueError, match="wind_m_s"):
        WorldParams(wind_m_s=-1.0)
    with pytest.raises(ValueError, match="uav_loss"):
        FaultParams(uav_loss=(True,))
