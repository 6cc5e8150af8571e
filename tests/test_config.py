"""Scenario files: every key validated, errors name the file and the key, nothing is written."""

import subprocess
import sys
from pathlib import Path

import pytest

from bridge.config import ConfigError, load_scenario, scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", ["paper_boids.yaml", "paper_random_walk.yaml"])
def test_bundled_scenarios_load_with_paper_values(name):
    s = load_scenario(ROOT / "scenarios" / name)
    assert s.steps == 22000 and s.field_size_m == 1000.0
    assert s.ground.n_agents == 100 and s.uav.n_uavs == 4 and s.uav.radio_range_m == 300.0
    assert s.planner.ga.population == 50
    assert s.ground.separation_weight == 1.0


def test_yaml_holds_every_key_with_the_default_value():
    # The YAML spells out every parameter; apart from name and seed it equals the defaults.
    import dataclasses

    s = load_scenario(ROOT / "scenarios" / "paper_boids.yaml")
    default = scenario_from_dict({"name": s.name, "seed": s.seed})
    assert dataclasses.asdict(s) == dataclasses.asdict(default)


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("ground:\n  n_agent: 5\n", "ground.n_agent: unknown key"),
        ("ground:\n  n_agents: many\n", "ground.n_agents: expected an integer"),
        ("uav:\n  radio_range_m: -1\n", "uav.radio_range_m: -1.0 is below the minimum"),
        ("planner:\n  kind: magic\n", "planner.kind: 'magic' is not allowed; choose one of"),
        ("planner:\n  ga:\n    fitness: twice\n", "planner.ga.fitness"),
        ("planner:\n  ga:\n    bounds: [[0, 1]]\n", "planner.ga.bounds: expected 6 rows of 2 numbers"),
        ("steps: 1.5\n", "steps: expected an integer"),
        ("output:\n  plots: yes please\n", "output.plots: expected true or false"),
        ("seeds: 3\n", "seeds: unknown key"),
        ("[1, 2]\n", "top level must be a mapping"),
        ("ground: [\n", "not valid YAML"),
    ],
)
def test_errors_name_file_and_key(tmp_path, text, fragment):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    assert str(path) in str(exc.value)
    assert fragment in str(exc.value)


def test_cli_bad_key_exits_2_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nground:\n  cohesion: 0.3\n")
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "bridge.cli", "run", str(bad), "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2
    assert "bad.yaml" in proc.stderr and "ground.cohesion" in proc.stderr
    assert not out.exists()
