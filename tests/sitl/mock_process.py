"""``survnet mock`` in a child process on free ports, as a user starts it beside a run (tests only)."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

SURVNET = str(Path(sys.executable).parent / "survnet")


@dataclass
class MockProcess:
    """The child and its instances' SERIAL0 URLs (the run's links) and SERIAL1 URLs (a second GCS)."""

    proc: subprocess.Popen
    serial0: list[str]
    serial1: list[str]


@contextmanager
def mock_process(instances: int = 1, speedup: float = 10.0, boot: str = "fast", *extra: str):
    """Start ``survnet mock -n instances --base-port 0 --speedup S --boot B``; killed (and let go
    first, if stopped) on leaving the block."""
    proc = subprocess.Popen([SURVNET, "mock", "--instances", str(instances), "--base-port", "0", "--speedup",
                             f"{speedup:g}", "--boot", boot, *extra], stdout=subprocess.PIPE, text=True)
    try:
        lines = [proc.stdout.readline() for _ in range(instances)]
        urls = [(re.search(r"(tcp:\S+) \(SERIAL0\)", s), re.search(r"(tcp:\S+) \(SERIAL1\)", s)) for s in lines]
        assert all(a and b for a, b in urls), lines
        yield MockProcess(proc, [a.group(1) for a, _ in urls], [b.group(1) for _, b in urls])
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGCONT)
            proc.kill()
        proc.wait()
