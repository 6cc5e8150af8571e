"""Field checks of parameter dataclasses, run at construction whatever the source (YAML, CLI, Python).

A parameter class declares its limits in ``dataclasses.field(metadata=...)``: ``min``, ``max``,
``choices``, and ``check`` (a function returning the reason a value is refused, or None). Its
``__post_init__`` calls :func:`check_fields`, so ``GroundParams(n_agents=0)`` is refused from
Python exactly as ``ground.n_agents: 0`` is from a scenario file. The config layer adds only what
is about the source (YAML types, file and key names in the message).
"""

from __future__ import annotations

import dataclasses
import math
import reprlib


class FieldError(ValueError):
    """A field's value breaks its declared limits. ``key`` is the field's name."""

    def __init__(self, key: str, problem: str) -> None:
        self.key = key
        self.problem = problem
        super().__init__(f"{key}: {problem}")


def _limited_repr() -> reprlib.Repr:
    r = reprlib.Repr()
    r.maxlevel, r.maxlist, r.maxdict, r.maxtuple, r.maxstring, r.maxother = 3, 6, 6, 6, 50, 50
    return r


_REPR = _limited_repr()


def short_repr(value, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters, never built whole: a YAML alias bomb is small in
    memory but huge as text, and an error message must not expand it."""
    text = _REPR.repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


_short = short_repr


def check_fields(obj) -> None:
    """Raise :class:`FieldError` for the first field of ``obj`` whose value breaks its metadata."""
    for f in dataclasses.fields(obj):
        meta, v = f.metadata, getattr(obj, f.name)
        if isinstance(v, float) and not math.isfinite(v) and ("min" in meta or "max" in meta):
            raise FieldError(f.name, f"expected a finite number, got {_short(v)}")
        if "check" in meta:
            problem = meta["check"](v)
            if problem:
                raise FieldError(f.name, problem)
        if "choices" in meta and v not in meta["choices"]:
            raise FieldError(f.name, f"{_short(v)} is not allowed; choose one of: {', '.join(map(str, meta['choices']))}")
        number = isinstance(v, (int, float)) and not isinstance(v, bool)
        if "min" in meta and number and v < meta["min"]:
            raise FieldError(f.name, f"{_short(v)} is below the minimum {meta['min']}")
        if "max" in meta and number and v > meta["max"]:
            raise FieldError(f.name, f"{_short(v)} is above the maximum {meta['max']}")
