"""The packages' layering (groundsim -> planner -> bridge; mock_autopilot alone), enforced by parsing imports."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OURS = {"groundsim", "planner", "bridge", "mock_autopilot"}


def _imports(package: str) -> dict[str, set[str]]:
    found = {}
    for path in (ROOT / package).rglob("*.py"):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module.split(".")[0])
        found[str(path.relative_to(ROOT))] = names
    return found


def test_groundsim_imports_numpy_and_numba_only():
    for path, names in _imports("groundsim").items():
        third_party = names - {"groundsim", "__future__", "dataclasses", "typing", "math", "reprlib"}
        if path.endswith("_numba_cache.py"):
            # it hashes the kernels' source at import to pick numba's cache folder (no run I/O)
            third_party -= {"hashlib", "os", "re", "sys"}
        assert third_party <= {"numpy", "numba", "networkx"}, (path, third_party)
        if "networkx" in names:
            # only the test reference implementation may use networkx, imported lazily
            assert path.endswith("metrics.py")


def test_planner_has_no_mavlink_and_no_engine():
    for path, names in _imports("planner").items():
        assert not names & {"pymavlink", "bridge", "mock_autopilot", "socket"}, (path, names)


def test_mock_autopilot_imports_none_of_our_packages():
    for path, names in _imports("mock_autopilot").items():
        assert not names & (OURS - {"mock_autopilot"}), (path, names)


@pytest.mark.parametrize("package", ["groundsim", "planner"])
def test_mavlink_only_in_bridge_and_mock(package):
    for path, names in _imports(package).items():
        assert "pymavlink" not in names, path


def _module_imports(package: str) -> dict[str, set[str]]:
    """module -> the modules of ours it imports (at the top or inside a function), dotted names."""
    found = {}
    for path in (ROOT / package).rglob("*.py"):
        rel = path.relative_to(ROOT).with_suffix("")
        mod = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module)
                names |= {f"{node.module}.{a.name}" for a in node.names}
        found[mod] = {n for n in names if n.split(".")[0] in OURS}
    return found


def _resolve(name: str, modules: set[str]) -> str | None:
    """The module a dotted import name lands in (``from bridge.sitl import codec`` -> bridge.sitl.mavlink.codec)."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def test_bridge_has_no_import_cycle():
    graph = _module_imports("bridge")
    modules = set(graph)
    edges = {m: {r for n in names if (r := _resolve(n, modules)) and r != m and not m.startswith(r + ".")}
             for m, names in graph.items()}
    # a package's __init__ importing its own children is not a cycle of the structure
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for r in edges.get(m, ()):
            if state.get(r) == 1:
                raise AssertionError("import cycle: " + " -> ".join(path[path.index(r):] + [r]) if r in path
                                     else f"import cycle through {m} -> {r}")
            if r not in state:
                visit(r, path + [r])
        state[m] = 2

    for m in sorted(modules):
        if m not in state:
            visit(m, [m])


def test_bridge_layers():
    graph = _module_imports("bridge")
    third = _imports("bridge")
    for path, names in third.items():
        mod = path[:-3].replace("/", ".").removesuffix(".__init__")
        ours = {n for n in graph.get(mod, ()) if n.startswith("bridge.")}
        if mod == "bridge.models" or mod.startswith("bridge.models."):
            # pure models: numpy and the standard library; nothing of the rest of the bridge; of the
            # mock only its geodesy (ArduPilot's Location maths), its energy physics (SITL's
            # quad) and its wind physics (SITL's SIM_WIND_*), one copy for both sides
            assert not names & {"pymavlink", "socket", "select"}, (path, names)
            mock = {n for n in graph.get(mod, ()) if n.startswith("mock_autopilot")}
            assert mock <= {"mock_autopilot.geodesy", "mock_autopilot.geodesy.LATLON_TO_M",
                            "mock_autopilot.geodesy.GeoOrigin", "mock_autopilot.geodesy.distance_ne_m",
                            "mock_autopilot.geodesy.offset_e7", "mock_autopilot.energy",
                            "mock_autopilot.energy.ARMED_IDLE_A", "mock_autopilot.energy.MAX_VOLTAGE_V",
                            "mock_autopilot.energy.current_a", "mock_autopilot.energy.motor_thrust_n",
                            "mock_autopilot.wind", "mock_autopilot.wind.airspeed_scale",
                            "mock_autopilot.wind.integral_step", "mock_autopilot.wind.wind_at_height_ned",
                            "mock_autopilot.wind.wind_push_m_s2", "mock_autopilot.wind.draw_gusts",
                            "mock_autopilot.wind.gust_push_m_s2", "mock_autopilot.wind.physics_steps"}, (path, mock)
            assert all(n.startswith("bridge.models") for n in ours), (path, ours)
        if mod == "bridge.run" or mod.startswith("bridge.run."):
            # the run layer both engines build on: nothing of either engine, of the sweeps or the CLI
            assert not names & {"pymavlink", "socket", "select"}, (path, names)
            assert not any(n.startswith(("bridge.sitl", "bridge.inprocess", "bridge.sweep", "bridge.engines",
                                         "bridge.view", "bridge.cli")) for n in ours), (path, ours)
        if mod.startswith("bridge.sitl.mavlink"):
            # MAVLink plumbing: below the sitl engine, knows nothing of runs
            assert not any(n.startswith(("bridge.run", "bridge.inprocess", "bridge.engines", "bridge.cli"))
                           or (n.startswith("bridge.sitl.") and not n.startswith("bridge.sitl.mavlink"))
                           for n in ours), (path, ours)
        if mod.startswith(("bridge.sitl", "bridge.inprocess")):
            # an engine never reaches into the other, the sweeps, the engine choice or the CLI
            other = "bridge.inprocess" if mod.startswith("bridge.sitl") else "bridge.sitl"
            assert not any(n.startswith((other, "bridge.sweep", "bridge.engines", "bridge.cli")) for n in ours), (path, ours)
        if mod.startswith(("bridge.run", "bridge.models", "bridge.forms", "bridge.inprocess", "bridge.sitl")):
            # the engine choice sits above both engines and the run layer: none of them imports it
            assert not any(n.startswith("bridge.engines") for n in ours), (path, ours)
        if mod.startswith("bridge.forms"):
            # plain-text forms (link URLs, key files): the standard library only
            assert all(n.startswith("bridge.forms") for n in ours), (path, ours)
            assert not names & (OURS | {"pymavlink", "numpy", "socket", "select"}) - {"bridge"}, (path, names)
        if mod.startswith("bridge.sweep"):
            # a sweep runs scenarios through the engine choice, never an engine directly
            assert not any(n.startswith(("bridge.sitl", "bridge.inprocess", "bridge.cli")) for n in ours), (path, ours)
        if mod.startswith("bridge.view"):
            assert not any(n.startswith(("bridge.sitl", "bridge.inprocess", "bridge.sweep", "bridge.engines"))
                           for n in ours), (path, ours)
        if mod == "bridge.config":
            # config checks values with the pure models and the plain-text forms only: nothing of
            # the sitl package (no MAVLink, no sockets), no engine
            allowed = ("bridge.models", "bridge.forms")
            assert all(n.startswith(allowed) for n in ours), (path, ours)


def test_an_inprocess_run_and_the_config_load_nothing_of_the_sitl_package():
    """Running without MAVLink must not pay for the sitl stack: checked in a fresh interpreter."""
    code = ("import sys, bridge.config, bridge.inprocess.engine, bridge.engines; "
            "print(sorted(m for m in sys.modules if m.startswith('bridge.sitl')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


@pytest.mark.parametrize("package", ["bridge", "mock_autopilot"])
def test_files_stay_readable_in_one_sitting(package):
    long = {str(p.relative_to(ROOT)): n for p in (ROOT / package).rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 600}
    assert not long, long


def test_the_readme_layout_table_matches_the_bridge_folder():
    listed = {line.split("`")[1] for line in (ROOT / "README.md").read_text().splitlines()
              if line.startswith("| `bridge/") and line.split("`")[1] != "bridge/"}
    present = {f"bridge/{p.name}" + ("/" if p.is_dir() else "") for p in (ROOT / "bridge").iterdir()
               if p.name not in ("__init__.py", "__pycache__")}
    assert listed == present, {"not in README": sorted(present - listed), "not in bridge/": sorted(listed - present)}
