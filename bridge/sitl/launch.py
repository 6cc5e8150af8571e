"""What launching any SITL needs: its error, a port check, the tail of its output, starts with retries.

Shared by :mod:`bridge.sitl.ardupilot` (``--ardupilot``) and :mod:`bridge.sitl.px4` (``--px4``),
which say how their firmware is started, probed and stopped.
"""

from __future__ import annotations

import socket
from pathlib import Path
from typing import Callable


class LaunchError(RuntimeError):
    """A SITL instance could not be started (missing binary, died at boot, no HEARTBEAT)."""


def bindable(port: int, kind: int) -> bool:
    """``port`` of socket ``kind`` can be bound on 127.0.0.1 now."""
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def tail(path: Path, n: int = 8) -> str:
    """The last ``n`` non-empty lines of a SITL's output file, on one line."""
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError:
        return "(no output)"
    return " | ".join(line.strip() for line in lines[-n:] if line.strip()) or "(no output)"



def start_all(instances: list, spawn: Callable[[int], object], probe: Callable[[object], str | None],
              stop: Callable[[object], None], label: Callable[[int], str], retries: int, events: list[str]) -> None:
    """Spawn every instance at once (``instances[k] = spawn(k)``), then probe each in turn; one that
    died or stayed silent (``probe`` says why) is stopped and spawned again, up to ``retries`` starts,
    each failed start an event naming ``label(k)``.

    Raises:
        LaunchError: an instance failed ``retries`` starts.
    """
    for k in range(len(instances)):
        instances[k] = spawn(k)
    for k in range(len(instances)):
        for attempt in range(1, retries + 1):
            problem = probe(instances[k])
            if problem is None:
                break
            events.append(f"{label(k)} (attempt {attempt}): {problem}")
            stop(instances[k])
            if attempt == retries:
                raise LaunchError(f"{label(k)} failed {retries} starts; last: {problem}")
            instances[k] = spawn(k)
