"""The layering of ARCHITECTURE.md, enforced by parsing imports."""

import ast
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
        third_party = names - {"groundsim", "__future__", "dataclasses", "typing", "math"}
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
