"""Scenario files: every key validated, errors name the file and the key, nothing is written."""

import subprocess
import sys
from pathlib import Path

import pytest

from bridge.config import ConfigError, load_scenario, parse_value, scenario_from_dict

BOIDS = str(Path(__file__).resolve().parents[1] / "scenarios" / "paper_boids.yaml")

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


def test_limits_hold_whatever_the_source():
    from groundsim.boids import GroundParams
    from groundsim.checks import FieldError
    from planner import GAParams

    with pytest.raises(FieldError, match="n_agents: 0 is below the minimum 1"):
        GroundParams(n_agents=0)
    with pytest.raises(FieldError, match="fitness: 'nope' is not allowed"):
        GAParams(fitness="nope")
    with pytest.raises(ConfigError, match=r"ground.n_agents: 1000000000 is above the maximum"):
        scenario_from_dict({"ground": {"n_agents": 1_000_000_000}})


def test_set_errors_name_the_flag_not_the_file(tmp_path):
    with pytest.raises(ConfigError) as exc:
        load_scenario(BOIDS, {"ground.n_agents": 0})
    assert str(exc.value).startswith("--set ground.n_agents=0: ground.n_agents: 0 is below")
    with pytest.raises(ConfigError) as exc:
        load_scenario(BOIDS, {"engine": "warp"}, {"engine": "--engine warp"})
    assert str(exc.value).startswith("--engine warp: engine: 'warp' is not allowed")
    assert load_scenario(BOIDS, {"dt_s": parse_value("1e-3")}).dt_s == 0.001  # a number, not a string
    # a check across sections names the flag whose key it reports, not the file
    with pytest.raises(ConfigError) as exc:
        load_scenario(BOIDS, {"planner.kind": "oracle", "engine": "sitl"},
                      {"planner.kind": "--planner oracle", "engine": "--engine sitl"})
    assert str(exc.value).startswith("--planner oracle: planner.kind: oracle is a centralized upper bound")


def test_empty_duplicate_non_utf8_and_huge_scenarios_are_clear_errors(tmp_path):
    cases = {"empty.yaml": b"", "dup.yaml": b"name: a\nground:\n  n_agents: 5\nground:\n  model: boids\n",
             "latin1.yaml": "name: caf\xe9\n".encode("latin-1"),
             "huge.yaml": b"steps: 1000000000\nground:\n  n_agents: 1000000\n"}
    expect = {"empty.yaml": "the scenario is empty", "dup.yaml": "duplicate key 'ground'",
              "latin1.yaml": "not UTF-8", "huge.yaml": "GB for the recorded trajectories"}
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(ConfigError, match=expect[name]):
            load_scenario(tmp_path / name)


def test_an_alias_bomb_is_refused_without_expanding_it(tmp_path):
    bomb = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n" for p, c in zip("abcdefgh", "bcdefghi"))
    (tmp_path / "bomb.yaml").write_text(bomb.replace("i: &i", "name: &i"))
    with pytest.raises(ConfigError) as exc:
        load_scenario(tmp_path / "bomb.yaml")
    assert len(str(exc.value)) < 400


def test_config_prints_a_scenario_that_loads_back_the_same(tmp_path, capsys):
    from bridge.cli import main

    assert main(["config", BOIDS, "--set", "planner.options={gain: 2}", "--seed", "9",
                 "--set", "sitl.external_planners=[0, 2]"]) == 0
    out = capsys.readouterr().out
    (tmp_path / "resolved.yaml").write_text(out)
    again = load_scenario(tmp_path / "resolved.yaml")
    assert again == load_scenario(BOIDS, {"planner.options": {"gain": 2}, "seed": 9,
                                          "sitl.external_planners": [0, 2]})
    assert again.planner.options == {"gain": 2} and again.sitl.external_planners == (0, 2)


def test_version_flag(capsys):
    from bridge.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.startswith("survnet ")


def test_setting_one_nested_key_keeps_the_sections_own_defaults_for_the_others():
    """The oracle's search is bigger than the class default; setting one of its keys must not
    silently shrink the rest back to the class defaults."""
    default = load_scenario(ROOT / "scenarios" / "paper_boids.yaml").planner.oracle.search
    sc = load_scenario(ROOT / "scenarios" / "paper_boids.yaml", {"planner.oracle.search.generations": 10})
    got = sc.planner.oracle.search
    assert got.generations == 10
    assert got.population == default.population == 60 and got.w_lost == default.w_lost


def _config_classes(cls, seen=None):
    """Every parameter class reachable from ``cls`` through its dataclass fields."""
    import dataclasses
    import typing

    seen = [] if seen is None else seen
    if cls not in seen:
        seen.append(cls)
        for tp in typing.get_type_hints(cls).values():
            if dataclasses.is_dataclass(tp):
                _config_classes(tp, seen)
    return seen


def test_every_limit_is_checked_at_construction_in_every_section():
    """A limit declared in a field's metadata must be refused from Python too, whatever the section
    (the swarm-ga and oracle sections once declared limits that nothing checked)."""
    import dataclasses
    import typing

    from bridge.config import Scenario

    unchecked = []
    for cls in _config_classes(Scenario):
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if "min" in f.metadata and hints[f.name] in (int, float):
                try:
                    dataclasses.replace(cls(), **{f.name: f.metadata["min"] - 1})
                except ValueError:
                    continue
                unchecked.append(f"{cls.__name__}.{f.name}")
    assert unchecked == []


# -- limits of a scenario file (issue 25 item 6) --------------------------------------------------------

def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _many_keys(path: Path) -> Path:  # the 1.5 million keys, 27 MB
    with open(path, "w") as fh:
        fh.writelines(f"key{i:012d}: {i}\n" for i in range(1_500_000))
    return path


_BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n" for p, c in zip("abcdefgh", "bcdefghi"))

#: the issue's hostile files, each past a limit (name -> (what writes it, what the error says))
HOSTILE = {
    "27 MB of keys": (_many_keys, "larger than 4 MiB, the limit of a scenario file"),
    "comments past 4 MiB": (lambda p: _write(p, Path(BOIDS).read_text() + ("# " + "x" * 77 + "\n") * 52_500),
                            "larger than 4 MiB"),
    "20,000 nodes in 150 KB": (lambda p: _write(p, "name: x\nplanner:\n  options:\n" + "".join(
        f"    k{i}: {i}\n" for i in range(10_000))), "more than 10000 YAML nodes"),
    "deep block nesting": (lambda p: _write(p, "name: x\nplanner:\n  options:\n" + "".join(
        "  " * (i + 2) + "x:\n" for i in range(200))), "nested deeper than 64 levels"),
    # libyaml's own limit (1000 flow levels) may speak first: either way refused before any object is built
    "deep flow nesting": (lambda p: _write(p, "name: x\nplanner:\n  options:\n    x: " + "[" * 100_000
                                           + "]" * 100_000 + "\n"), ("nested deeper than 64 levels", "not valid YAML")),
    "alias bomb": (lambda p: _write(p, _BOMB), "more than 10000 YAML nodes"),
    "recursive alias": (lambda p: _write(p, "name: x\nplanner:\n  options: &o\n    x: [*o]\n"),
                        "alias *o inside its own anchor"),
}


@pytest.mark.parametrize("what", list(HOSTILE))
def test_hostile_scenarios_are_refused_by_the_limits_at_a_small_cost(tmp_path, what):
    import tracemalloc

    make, fragment = HOSTILE[what]
    path = make(tmp_path / "hostile.yaml")
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError) as exc:
            load_scenario(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    fragments = (fragment,) if isinstance(fragment, str) else fragment
    assert str(exc.value).startswith(f"{path}: ") and any(f in str(exc.value) for f in fragments), str(exc.value)
    assert peak < 40 << 20, peak  # bytes: the file read (at most 4 MiB + 1) and the parse events


def test_a_scenario_up_to_the_limits_loads(tmp_path):
    from bridge.config import MAX_SCENARIO_BYTES

    text = Path(BOIDS).read_text()
    filler = "# " + "x" * 77 + "\n"
    text += filler * ((MAX_SCENARIO_BYTES - len(text.encode())) // len(filler))
    text += "#" * (MAX_SCENARIO_BYTES - len(text.encode()) - 1) + "\n"
    path = _write(tmp_path / "big_but_fine.yaml", text)
    assert path.stat().st_size == MAX_SCENARIO_BYTES
    assert load_scenario(path) == load_scenario(BOIDS)
    # nesting and aliases within the limits are YAML as usual
    ok = _write(tmp_path / "alias.yaml", "name: x\nplanner:\n  options: &o {gain: 2}\nuav:\n  n_uavs: 4\n")
    assert load_scenario(ok).planner.options == {"gain": 2}


def test_a_device_is_read_no_further_than_the_limit():
    with pytest.raises(ConfigError, match="/dev/zero: larger than 4 MiB"):
        load_scenario("/dev/zero")


@pytest.mark.parametrize("command", ["run", "config", "sweep", "plan"])
def test_every_command_refuses_an_oversized_scenario(tmp_path, command):
    from bridge.config import MAX_SCENARIO_BYTES

    path = _write(tmp_path / "big.yaml", "name: x\n" + "#" * MAX_SCENARIO_BYTES + "\n")
    extra = {"run": ["--out", str(tmp_path / "out")], "config": [], "sweep": ["--out", str(tmp_path / "out")],
             "plan": ["--uav", "0", "--autopilot", "tcp:127.0.0.1:1", "--radio", "tcp:127.0.0.1:1",
                      "--ground", "tcp:127.0.0.1:1"]}[command]
    proc = subprocess.run([sys.executable, "-m", "bridge.cli", command, str(path), *extra], capture_output=True,
                          text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith(f"survnet: error: {path}: larger than 4 MiB") and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()
