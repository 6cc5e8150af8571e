"""One planner per UAV: the paper's real-time GA, the static baseline, and survnet's relay planner.

A planner is built from its own parameters and random stream only (:func:`make_planner`) and sees
the world only through :class:`planner.types.Observation`.
"""

from __future__ import annotations

import importlib
import os
import re
import sys
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from groundsim.checks import check_fields
from planner.oracle import OracleParams
from planner.realtime_ga import GAParams, RealTimeGA
from planner.relay import RelayParams, RelayPlanner
from planner.static import StaticPlanner
from planner.swarm_ga import SwarmGAPlanner, SwarmParams
from planner.types import Decision, LocalView, Observation, Planner, UavBroadcast

#: ``paper-ga``: the paper's real-time GA, literal; ``static``: hold the initial square (baseline);
#: ``relay``: survnet's connected-coverage planner (planner/relay.py). Any other kind is a user's
#: planner class given as ``"package.module:ClassName"`` (see :func:`load_planner_class`).
#: ``swarm-ga``: survnet's decentralized GA over a shared picture (planner/swarm_ga.py);
#: ``oracle``: the CENTRALIZED ceiling that sees the truth (planner/oracle.py), in-process engine only.
PLANNER_KINDS = ("paper-ga", "static", "relay", "swarm-ga", "oracle")
CENTRAL_KINDS = ("oracle",)
_CLASS_REF = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")


def load_planner_class(ref: str) -> type:
    """Import a user planner ``"package.module:ClassName"``.

    The class is built as ``ClassName(params: PlannerParams, rng: np.random.Generator)`` and must
    have the :class:`~planner.types.Planner` methods ``broadcast(view)`` and ``decide(obs)``; like
    the bundled planners it gets nothing but its settings, its own random stream and observations.

    Raises:
        ValueError: malformed reference, module not importable, or no such planner class.
    """
    if not _CLASS_REF.match(ref):
        raise ValueError(f"{ref!r} is not allowed; choose one of: {', '.join(PLANNER_KINDS)}, "
                         "or a planner class as package.module:ClassName")
    module_name, _, attr = ref.partition(":")
    # Like uvicorn's app references: a user's module in the working directory is importable.
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"{ref!r}: cannot import {module_name}: {exc}") from None
    cls = getattr(module, attr, None)
    if not isinstance(cls, type) or not all(callable(getattr(cls, m, None)) for m in ("broadcast", "decide")):
        raise ValueError(f"{ref!r}: {attr} is not a planner class with broadcast() and decide()")
    return cls


def check_planner_kind(kind: str) -> str | None:
    """Config check of ``planner.kind``: None if valid, else the reason (used by bridge.config).

    A user planner reference is only checked for its form here: reading a scenario must not run
    the code it names. It is imported when a run needs it (:func:`make_planner`, or the CLI just
    before a run starts, so a mistyped reference still fails before anything flies).
    """
    if kind in PLANNER_KINDS or _CLASS_REF.match(kind):
        return None
    return (f"{kind!r} is not allowed; choose one of: {', '.join(PLANNER_KINDS)}, "
            "or a planner class as package.module:ClassName")


def import_problem(kind: str) -> str | None:
    """Import a user planner reference now; None if it loads (or is a bundled kind), else the reason."""
    if kind in PLANNER_KINDS:
        return None
    try:
        load_planner_class(kind)
    except ValueError as exc:
        return str(exc)
    return None


@dataclass(frozen=True)
class PlannerParams:
    """Which planner each UAV runs, and the settings of each kind."""

    kind: str = field(default="paper-ga", metadata={"check": check_planner_kind})
    ga: GAParams = field(default_factory=GAParams)
    relay: RelayParams = field(default_factory=RelayParams)
    # settings of a user planner (``kind: package.module:ClassName``), which gets them as
    # ``params.options``: numbers, strings, booleans or lists of them, by name
    options: dict[str, Any] = field(default_factory=dict)
    swarm: SwarmParams = field(default_factory=SwarmParams)
    oracle: OracleParams = field(default_factory=OracleParams)

    def __post_init__(self) -> None:
        check_fields(self)


def make_planner(params: PlannerParams, rng: np.random.Generator) -> Planner:
    """Build one UAV's planner from its settings and its own random stream (nothing else)."""
    if params.kind == "paper-ga":
        return RealTimeGA(params.ga, rng)
    if params.kind == "static":
        return StaticPlanner()
    if params.kind == "relay":
        return RelayPlanner(params.relay)
    if params.kind == "swarm-ga":
        return SwarmGAPlanner(params.swarm, rng)
    if params.kind in CENTRAL_KINDS:
        raise ValueError(f"planner {params.kind!r} is centralized (it sees the ground truth): it has no per-UAV "
                         "planner; only the in-process engine runs it (planner.oracle.OraclePlanner)")
    return load_planner_class(params.kind)(params, rng)


__all__ = [
    "PLANNER_KINDS", "PlannerParams", "GAParams", "RealTimeGA", "RelayParams", "RelayPlanner",
    "StaticPlanner", "SwarmGAPlanner", "SwarmParams", "OracleParams", "CENTRAL_KINDS", "Decision", "LocalView",
    "Observation", "Planner", "UavBroadcast", "make_planner",
    "load_planner_class",
]
