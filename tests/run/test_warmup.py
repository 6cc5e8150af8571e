"""Set-up's warm-up (bridge/warmup.py) leaves nothing for a user's first run to compile."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("groundsim", "planner", "bridge", "mock_autopilot")


def _jit_decorators():
    """(file, line, decorator call) of every numba jit decorator in survnet's packages."""
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.FunctionDef):
                    for dec in node.decorator_list:
                        func = dec.func if isinstance(dec, ast.Call) else dec
                        name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
                        if name in ("njit", "jit"):
                            yield path.relative_to(ROOT), node.lineno, dec


def test_every_kernel_is_cached():
    """A kernel without cache=True would be compiled again by every process, warm-up or not."""
    kernels = list(_jit_decorators())
    assert len(kernels) > 20
    uncached = [f"{path}:{line}" for path, line, dec in kernels
                if not (isinstance(dec, ast.Call) and any(k.arg == "cache" and getattr(k.value, "value", None) is True
                                                          for k in dec.keywords))]
    assert uncached == []


def _run(copy: Path, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}  # this process's own folder
    env.update(PYTHONPATH=str(copy), NUMBA_DEBUG_CACHE="1")
    return subprocess.run([sys.executable, *args], cwd=copy, env=env, capture_output=True, text=True, timeout=900)


@pytest.mark.slow
def test_after_the_warm_up_a_first_run_compiles_nothing(tmp_path):
    """In a copy of the sources with no numba cache, `python -m bridge.warmup` (what `make setup`
    runs), then the quick start's run and a swarm-ga run: neither saves a kernel to the cache,
    i.e. neither compiled one."""
    copy = tmp_path / "survnet"
    ignore = shutil.ignore_patterns("__pycache__")
    for name in (*PACKAGES, "scenarios"):
        shutil.copytree(ROOT / name, copy / name, ignore=ignore)
    shutil.copy(ROOT / "pyproject.toml", copy)  # a checkout: its kernels cache in copy/.numba_cache
    warm = _run(copy, "-m", "bridge.warmup")
    assert warm.returncode == 0, warm.stderr[-2000:]
    assert "data saved" in warm.stdout  # the copy's cache was empty: the warm-up compiled into it (numba
    # prints its cache log on stdout)
    runs = [("--engine", "sitl", "--set", "sitl.mock_base_port=0"), ("--set", "planner.kind=swarm-ga")]
    for i, extra in enumerate(runs):
        proc = _run(copy, "-m", "bridge.cli", "run", "scenarios/paper_boids.yaml", "--steps", "50", "--quiet",
                    "--out", str(tmp_path / f"run{i}"), *extra)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert f"index loaded from '{copy}/.numba_cache/survnet-" in proc.stdout  # the copy's cache was read
        saved = [line for line in proc.stdout.splitlines() if "[cache] data saved" in line]
        assert saved == [], extra
