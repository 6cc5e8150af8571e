"""Both engines answer the whole Engine protocol (resuming included), and nothing probes for it."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from bridge.inprocess.engine import InProcessEngine
from bridge.run.loop import Engine
from bridge.sitl.engine import SitlEngine

ROOT = Path(__file__).resolve().parents[2]
MEMBERS = sorted(n for n in vars(Engine) if not n.startswith("_")) + ["resume_mode"]


@pytest.mark.parametrize("engine", [InProcessEngine, SitlEngine])
def test_each_engine_has_every_method_the_protocol_names(engine):
    missing = [n for n in MEMBERS if n != "resume_mode" and not callable(getattr(engine, n, None))]
    assert not missing, f"{engine.__name__} lacks {missing}"


def test_the_protocol_includes_resuming_and_the_console():
    assert {"resume_mode", "snapshot", "restore", "planners", "resume_how", "summary_block",
            "console_lines"} <= set(MEMBERS) | set(Engine.__annotations__)


def test_nothing_in_bridge_probes_an_engine_with_getattr():
    hits = [f"{p.relative_to(ROOT)}:{i}" for p in (ROOT / "bridge").rglob("*.py")
            for i, line in enumerate(p.read_text().splitlines(), 1)
            if re.search(r"getattr\(\s*engine\b", line)]
    assert not hits, hits


def test_the_cli_does_not_branch_on_the_engine():
    text = (ROOT / "bridge" / "cli.py").read_text()
    assert not re.search(r"\.engine\s*==", text), "bridge/cli.py compares scenario.engine"
