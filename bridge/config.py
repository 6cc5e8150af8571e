"""Scenario configuration: YAML -> frozen, validated dataclasses.

Every parameter of a run is a key here, with the paper's value (or a documented choice, see
docs/MODEL.md) as default. Validation is strict: an unknown key, a wrong type or an out-of-range
value raises :class:`ConfigError` naming the file, the key and what is allowed.

The schema is the dataclasses themselves: field types, defaults and ``metadata`` (``min``, ``max``,
``choices``, ``shape``, and ``check``: a function returning the reason a value is refused). The
ground, planner and GA sections reuse the numeric core's own parameter classes, so a default lives
in exactly one place.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from groundsim.boids import GroundParams
from planner import PlannerParams
from planner.tracking import TrackerParams
from bridge.sitl.ground_telemetry import GroundTelemetryParams
from bridge.sitl.radio import RadioParams

ENGINES = ("inprocess", "sitl")
UAV_MOBILITY = ("kinematic", "multicopter")


class ConfigError(ValueError):
    """A scenario file or override is invalid; the message names the file and the key."""


@dataclass(frozen=True)
class UavSection:
    """``uav:`` keys: the relay swarm's geometry and how the vehicles move."""

    n_uavs: int = field(default=4, metadata={"min": 0, "max": 250})
    radio_range_m: float = field(default=300.0, metadata={"min": 0.0})
    initial_square_m: float = field(default=300.0, metadata={"min": 0.0})
    mobility: str = field(default="kinematic", metadata={"choices": UAV_MOBILITY})
    altitude_m: float = field(default=10.0, metadata={"min": 0.0})


@dataclass(frozen=True)
class SitlSection:
    """``sitl:`` keys: the flight-controller path (docs/SITL.md).

    The sitl engine uses all of them; the in-process engine with ``uav.mobility: multicopter`` uses
    the same ``ground_telemetry``, ``radio`` and ``tracking`` models (called directly), so both
    engines see the same vehicle and the same observations.
    """

    autopilots: str = ""  # comma-separated URLs (tcp:HOST:PORT), one per UAV; "" = the bundled mocks
    mock_base_port: int = field(default=5760, metadata={"min": 0, "max": 65535})  # 0 = free ports
    lockstep: bool = True  # bundled mocks only: deterministic, faster than real time
    speedup: float = field(default=1.0, metadata={"min": 0.01})  # external autopilots' own speed-up
    setpoint_rate_hz: float = field(default=2.0, metadata={"min": 0.5})  # > 1/GUID_TIMEOUT (3 s)
    telemetry_rate_hz: float = field(default=2.0, metadata={"min": 0.1})  # requested autopilot streams
    position_source: str = field(default="local", metadata={"choices": ("local", "global")})
    origin_lat_deg: float = field(default=-35.363261, metadata={"min": -90.0, "max": 90.0})
    origin_lon_deg: float = field(default=149.165230, metadata={"min": -180.0, "max": 180.0})
    origin_alt_m: float = 584.0  # AMSL of the field's south-west corner (the NED origin)
    heartbeat_timeout_s: float = field(default=10.0, metadata={"min": 0.1})
    command_timeout_s: float = field(default=5.0, metadata={"min": 0.1})
    arm_timeout_s: float = field(default=90.0, metadata={"min": 0.1})  # real SITL: 20-75 s of boot
    takeoff_timeout_s: float = field(default=60.0, metadata={"min": 0.1})
    land_at_end: bool = True
    # planners running elsewhere (`survnet plan`), bundled mocks only: UAV ids, e.g. "0,2"
    external_planners: str = ""
    external_timeout_s: float = field(default=120.0, metadata={"min": 0.1})  # wall s to wait for them to connect
    external_step_timeout_s: float = field(default=10.0, metadata={"min": 0.1})  # wall s of silence = killed
    ground_port: int = field(default=0, metadata={"min": 0, "max": 65535})  # ground-telemetry server (0 = free)
    radio_port: int = field(default=0, metadata={"min": 0, "max": 65535})  # radio hub (0 = free)
    ground_telemetry: GroundTelemetryParams = field(default_factory=GroundTelemetryParams)
    radio: RadioParams = field(default_factory=RadioParams)
    tracking: TrackerParams = field(default_factory=TrackerParams)


@dataclass(frozen=True)
class NetworkSection:
    """``network:`` keys of the survivability metric."""

    ground_link_range_m: float = field(default=30.0, metadata={"min": 0.0})


@dataclass(frozen=True)
class OutputSection:
    """``output:`` keys."""

    record_stride: int = field(default=1, metadata={"min": 1})
    plots: bool = True


@dataclass(frozen=True)
class Scenario:
    """A whole run. ``seed`` alone fixes every random draw of the run."""

    name: str = "unnamed"
    seed: int = field(default=0, metadata={"min": 0})
    steps: int = field(default=22000, metadata={"min": 1})
    dt_s: float = field(default=1.0, metadata={"min": 1e-6})
    field_size_m: float = field(default=1000.0, metadata={"min": 1.0})
    engine: str = field(default="inprocess", metadata={"choices": ENGINES})
    ground: GroundParams = field(default_factory=GroundParams)
    uav: UavSection = field(default_factory=UavSection)
    planner: PlannerParams = field(default_factory=PlannerParams)
    network: NetworkSection = field(default_factory=NetworkSection)
    output: OutputSection = field(default_factory=OutputSection)
    sitl: SitlSection = field(default_factory=SitlSection)

    def __post_init__(self) -> None:
        # The ground model's field and step come from the top level, so they can never disagree.
        ground = dataclasses.replace(self.ground, field_size_m=self.field_size_m, dt_s=self.dt_s)
        object.__setattr__(self, "ground", ground)
        # swarm-ga scores layouts with the mission's ground link range (known to the planners, like R)
        swarm = dataclasses.replace(self.planner.swarm, ground_link_range_m=self.network.ground_link_range_m)
        object.__setattr__(self, "planner", dataclasses.replace(self.planner, swarm=swarm))
        if self.planner.kind == "oracle" and (self.engine == "sitl" or self.uav.mobility != "kinematic"):
            raise ValueError("planner.kind: oracle is a centralized upper bound that reads the ground truth; only "
                             "the in-process engine with uav.mobility: kinematic runs it (no MAVLink path could)")


def _check_scalar(value: Any, tp: Any, where: str, meta: dict) -> Any:
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
    elif tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
    elif tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
    if "check" in meta:
        problem = meta["check"](value)
        if problem:
            raise ConfigError(f"{where}: {problem}")
    if "choices" in meta and value not in meta["choices"]:
        allowed = ", ".join(map(str, meta["choices"]))
        raise ConfigError(f"{where}: {value!r} is not allowed; choose one of: {allowed}")
    if "min" in meta and value < meta["min"]:
        raise ConfigError(f"{where}: {value!r} is below the minimum {meta['min']}")
    if "max" in meta and value > meta["max"]:
        raise ConfigError(f"{where}: {value!r} is above the maximum {meta['max']}")
    return value


def _build(cls: type, data: Any, where: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(f"{where or 'top level'}: expected a mapping of keys, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.metadata.get("config", True)}
    unknown = [k for k in data if k not in fields]
    if unknown:
        key = f"{where}.{unknown[0]}" if where else str(unknown[0])
        raise ConfigError(f"{key}: unknown key; allowed here: {', '.join(fields)}")
    kwargs = {}
    for name, value in data.items():
        tp = hints[name]
        key = f"{where}.{name}" if where else name
        meta = dict(fields[name].metadata)
        if dataclasses.is_dataclass(tp):
            kwargs[name] = _build(tp, value if value is not None else {}, key)
        elif "shape" in meta:
            kwargs[name] = _check_matrix(value, meta["shape"], key)
        elif typing.get_origin(tp) is tuple:
            kwargs[name] = _check_vector(value, key, meta)
        else:
            kwargs[name] = _check_scalar(value, tp, key, meta)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:  # cross-field checks in __post_init__
        raise ConfigError(f"{where or 'top level'}: {exc}") from None


def _check_matrix(value: Any, shape: tuple[int, int], where: str) -> tuple:
    rows, cols = shape
    ok = isinstance(value, (list, tuple)) and len(value) == rows and all(
        isinstance(r, (list, tuple)) and len(r) == cols
        and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in r)
        for r in value
    )
    if not ok:
        raise ConfigError(f"{where}: expected {rows} rows of {cols} numbers, got {value!r}")
    return tuple(tuple(float(x) for x in r) for r in value)


def _check_vector(value: Any, where: str, meta: dict) -> tuple:
    if not isinstance(value, (list, tuple)) or not value:
        raise ConfigError(f"{where}: expected a non-empty list of numbers, got {value!r}")
    return tuple(_check_scalar(v, float, where, meta) for v in value)


def scenario_from_dict(data: dict, source: str = "<dict>") -> Scenario:
    """Validate a plain mapping into a :class:`Scenario`; errors are prefixed with ``source``."""
    try:
        return _build(Scenario, data, "")
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def load_scenario(path: str | Path, overrides: dict | None = None) -> Scenario:
    """Read a scenario YAML file and apply ``overrides`` (dotted keys, e.g. ``{"planner.kind": "static"}``).

    Raises:
        ConfigError: unreadable file, bad YAML, unknown key, wrong type or value out of range.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read scenario: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping of keys")
    for dotted, value in (overrides or {}).items():
        node = data
        parts = dotted.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{path}: {dotted}: {part} is not a section")
        node[parts[-1]] = value
    return scenario_from_dict(data, str(path))


def scenario_to_dict(scenario: Scenario) -> dict:
    """The fully resolved scenario as plain data (for summary.json)."""
    def plain(x):
        if isinstance(x, tuple):
            return [plain(v) for v in x]
        if isinstance(x, dict):
            return {k: plain(v) for k, v in x.items()}
        return x
    return plain(dataclasses.asdict(scenario))
