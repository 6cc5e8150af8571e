"""An exception as one line, the one way a run, a sweep and a run folder's reader report one."""

from __future__ import annotations


def one_line(exc: BaseException, limit: int | None = None) -> str:
    """``Type: first line of the message`` (``Type`` alone when it has none), the message cut to
    ``limit`` characters if given (a corrupt file's parser may quote a whole line of it)."""
    text = str(exc).strip().splitlines()
    name = type(exc).__name__
    return f"{name}: {text[0][:limit]}" if text else name
