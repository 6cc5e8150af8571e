"""SIGTERM as Ctrl-C: a ``kill`` stops a run or a sweep the way Ctrl-C does (safe landing, what was
computed kept and marked partial), the one way every command-line entry point installs it."""

from __future__ import annotations

import signal
from contextlib import contextmanager
from typing import Iterator


def _raise_interrupt(signum, frame):  # noqa: ARG001 - signal handler signature
    raise KeyboardInterrupt


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Inside: SIGTERM raises KeyboardInterrupt in the main thread. After: the previous handler again."""
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
