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
import os
import re
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from bridge.forms.autopilot import FIRMWARES, executable_problem, file_problem, firmware_names, launch_problem
from bridge.forms.key_file import key_file_problem
from bridge.forms.urls import gcs_url_problem, parse_url, split_urls
from bridge.models import operations as ops
from bridge.models.radio import RadioParams
from bridge.models.telemetry import GroundTelemetryParams
from groundsim.boids import GroundParams
from groundsim.checks import FieldError, check_fields, short_repr
from planner import PlannerParams
from planner.tracking import TrackerParams

ENGINES = ("inprocess", "sitl")
UAV_MOBILITY = ("kinematic", "multicopter")


class ConfigError(ValueError):
    """A scenario file or override is invalid; the message names the file and the key."""


def _check_link_urls(value: tuple) -> str | None:
    """Why a list of link URLs is refused (:func:`bridge.forms.urls.parse_url`'s one-line reason), or None."""
    try:
        for url in value:
            parse_url(url)
    except ValueError as exc:
        return str(exc)
    return None


def _url_list(value: Any, where: str) -> tuple[str, ...]:
    """A YAML list of URLs, or one string of comma-separated URLs (``--autopilot a,b``)."""
    if isinstance(value, str):
        return tuple(split_urls(value))
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        return tuple(v.strip() for v in value if v.strip())
    raise ConfigError(f"{where}: expected a list of link URLs, got {_short(value)}")


def _firmware_list(value: Any, where: str) -> tuple[str, ...]:
    """One firmware name for every UAV, or one per UAV: a YAML list or ``ardupilot,px4,...``."""
    if (names := firmware_names(value)) is None:
        raise ConfigError(f"{where}: expected ardupilot or px4, or a list of them (one per UAV), got {_short(value)}")
    return names


def _id_list(value: Any, where: str) -> tuple[int, ...]:
    """A YAML list of UAV ids, one id, or a comma-separated string (``--external-planners 0,2``)."""
    if isinstance(value, int) and not isinstance(value, bool):
        value = [value]
    elif isinstance(value, str):
        parts = [x.strip() for x in value.split(",") if x.strip()]
        if not all(x.isdigit() for x in parts):
            raise ConfigError(f"{where}: {_short(value)} is not a list of UAV ids, e.g. [0, 2]")
        value = [int(x) for x in parts]
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0
                                                      for v in value):
        raise ConfigError(f"{where}: expected a list of UAV ids (integers >= 0), got {_short(value)}")
    return tuple(sorted(set(value)))


_short = short_repr


@dataclass(frozen=True)
class UavSection:
    """``uav:`` keys: the relay swarm's geometry and how the vehicles move."""

    # in process: memory and time (the radio's U x U hearing, 100 MB at 10,000); sitl: SITL_MAX_UAVS
    n_uavs: int = field(default=4, metadata={"min": 0, "max": 10_000})
    radio_range_m: float = field(default=300.0, metadata={"min": 0.0, "max": 1.0e7})
    initial_square_m: float = field(default=300.0, metadata={"min": 0.0})
    mobility: str = field(default="kinematic", metadata={"choices": UAV_MOBILITY})
    altitude_m: float = field(default=10.0, metadata={"min": 0.0})
    # relief from a base (issue 22; bridge/models/operations.py): flown by the in-process engine
    endurance_min: float | None = field(default=None, metadata={"check": ops.check_endurance_min})
    reserve_pct: float = field(default=20.0, metadata={"min": 0.0, "max": 90.0})
    base_m: tuple[float, ...] | None = field(default=None, metadata={"parse": ops.as_tuple, "check": ops.check_base_m})
    spares: int = field(default=0, metadata={"min": 0, "max": 250})
    turnaround_min: float = field(default=10.0, metadata={"min": 0.0, "max": 1440.0})

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class ArduPilotSection:
    """``sitl.ardupilot:`` keys: survnet starts one ArduCopter SITL per UAV itself (``--ardupilot PATH``)."""

    # path to arducopter; "" = do not start any (bundled mocks or sitl.autopilots)
    binary: str = field(default="", metadata={"check": executable_problem})
    # --defaults file; "" = copter.parm beside the binary, else survnet's own
    defaults: str = field(default="", metadata={"check": file_problem})
    base_port: int = field(default=0, metadata={"min": 0, "max": 65525})  # 0 = free ports; else P + 10 i
    start_retries: int = field(default=3, metadata={"min": 1, "max": 10})
    start_timeout_s: float = field(default=30.0, metadata={"min": 1.0})  # wall s to the first HEARTBEAT
    __post_init__ = check_fields


@dataclass(frozen=True)
class Px4Section:
    """``sitl.px4:`` keys: survnet starts one PX4 SITL (SIH quad) per UAV itself (``--px4 PATH``)."""

    # PX4's px4 (etc/ beside bin/, as PX4's build leaves them); "" = start none
    binary: str = field(default="", metadata={"check": lambda p: executable_problem(p, "PX4's px4 SITL binary")})
    start_retries: int = field(default=3, metadata={"min": 1, "max": 10})
    start_timeout_s: float = field(default=30.0, metadata={"min": 1.0})  # wall s to the first HEARTBEAT
    __post_init__ = check_fields


@dataclass(frozen=True)
class SigningSection:
    """``sitl.signing:`` keys: MAVLink 2 signing of every link the sitl engine and ``survnet plan`` open."""

    # key file from `survnet keys new FILE` (a passphrase, MAVProxy's `signing key`); "" = unsigned
    key_file: str = field(default="", metadata={"check": key_file_problem})
    __post_init__ = check_fields


@dataclass(frozen=True)
class SitlSection:
    """``sitl:`` keys: the flight-controller path (docs/SITL.md).

    The sitl engine uses all of them; the in-process engine with ``uav.mobility: multicopter`` uses
    the same ``ground_telemetry``, ``radio`` and ``tracking`` models (called directly), so both
    engines see the same vehicle and the same observations.
    """

    # link URLs (tcp:, udpin:, udpout:, tcpin:, DEVICE:BAUD), one per UAV; [] = the bundled mocks
    autopilots: tuple[str, ...] = field(default=(), metadata={"check": _check_link_urls, "parse": _url_list})
    mock_base_port: int = field(default=5760, metadata={"min": 0, "max": 65535})  # 0 = free ports
    # ardupilot, px4, or one per UAV ([ardupilot, px4, ...]): the bundled mocks' profile and the binary
    # launched (--ardupilot / --px4); autopilots given by URL are told apart by their HEARTBEAT
    firmware: tuple[str, ...] = field(default=("ardupilot",), metadata={"parse": _firmware_list})
    # the bundled mocks' boot: "ardupilot" as measured (ArduCopter: EKF origin ~20 s, GUIDED armable ~42 s,
    # RC mode switch read after boot; PX4: ARM refused ~36 s; ~1 s of wall time in lockstep), "fast" for tests
    mock_boot: str = field(default="ardupilot", metadata={"choices": ("ardupilot", "fast")})
    speedup: float = field(default=1.0, metadata={"min": 0.01})  # external autopilots' own speed-up
    setpoint_rate_hz: float = field(default=2.0, metadata={"min": 0.5})  # > 1/GUID_TIMEOUT (3 s)
    telemetry_rate_hz: float = field(default=2.0, metadata={"min": 0.1})  # requested autopilot streams
    # auto: LOCAL_POSITION_NED from the bundled mocks (one shared origin), GLOBAL_POSITION_INT
    # through the geodetic origin from external autopilots (each has its own EKF origin)
    position_source: str = field(default="auto", metadata={"choices": ("auto", "local", "global")})
    origin_lat_deg: float = field(default=-35.363261, metadata={"min": -90.0, "max": 90.0})
    origin_lon_deg: float = field(default=149.165230, metadata={"min": -180.0, "max": 180.0})
    origin_alt_m: float = 584.0  # AMSL of the field's south-west corner (the NED origin)
    heartbeat_timeout_s: float = field(default=10.0, metadata={"min": 0.1})
    command_timeout_s: float = field(default=5.0, metadata={"min": 0.1})
    arm_timeout_s: float = field(default=90.0, metadata={"min": 0.1})  # real SITL: 20-75 s of boot
    # autopilot s to wait for an EKF origin and a real position after boot (cold SITL: ~20 s)
    boot_timeout_s: float = field(default=180.0, metadata={"min": 0.1})
    takeoff_timeout_s: float = field(default=60.0, metadata={"min": 0.1})
    # mission watchdog: an autopilot silent this long (engine clock s) is a lost UAV
    telemetry_timeout_s: float = field(default=5.0, metadata={"min": 0.1})
    land_at_end: bool = True
    # what a lost UAV (silent autopilot, closed link) is told when its autopilot answers again
    # (bridge/sitl/lost.py): it is never left armed in GUIDED holding its last setpoint
    lost_uav_action: str = field(default="land", metadata={"choices": ("land", "rtl")})
    # planners running elsewhere (`survnet plan`), bundled mocks only: UAV ids, e.g. [0, 2]
    external_planners: tuple[int, ...] = field(default=(), metadata={"parse": _id_list})
    external_timeout_s: float = field(default=120.0, metadata={"min": 0.1})  # wall s to wait for them to connect
    external_step_timeout_s: float = field(default=10.0, metadata={"min": 0.1})  # wall s of silence = killed
    ground_port: int = field(default=0, metadata={"min": 0, "max": 65535})  # ground-telemetry server (0 = free)
    radio_port: int = field(default=0, metadata={"min": 0, "max": 65535})  # radio hub (0 = free)
    # a ground station's UDP port (udp:HOST:PORT, e.g. udp:127.0.0.1:14550): the vehicles' traffic and
    # the ground team as ADSB_VEHICLE (bridge/sitl/gcs_out.py); "" = off
    gcs_out: str = field(default="", metadata={"check": gcs_url_problem})
    gcs_ground_rate_hz: float = field(default=2.0, metadata={"min": 0.1})  # ground-team updates per wall s
    ground_telemetry: GroundTelemetryParams = field(default_factory=GroundTelemetryParams)
    radio: RadioParams = field(default_factory=RadioParams)
    tracking: TrackerParams = field(default_factory=TrackerParams)
    ardupilot: ArduPilotSection = field(default_factory=ArduPilotSection)
    px4: Px4Section = field(default_factory=Px4Section)
    signing: SigningSection = field(default_factory=SigningSection)

    def __post_init__(self) -> None:
        check_fields(self)

    launched = property(lambda self: bool(self.ardupilot.binary or self.px4.binary),
                        doc="survnet starts the SITLs itself (``--ardupilot`` / ``--px4``).")
    external = property(lambda self: bool(self.autopilots or self.launched),
                        doc="The autopilots are not the bundled lockstep mocks (given URLs, or SITLs started here).")
    firmwares = lambda self, n: list(self.firmware) * (n if len(self.firmware) == 1 else 1)  # noqa: E731 - each UAV's

    @property
    def resolved_position_source(self) -> str:
        """``position_source`` with ``auto`` resolved (see the key's comment)."""
        if self.position_source != "auto":
            return self.position_source
        return "global" if self.external else "local"


@dataclass(frozen=True)
class NetworkSection:
    """``network:`` keys of the survivability metric."""

    ground_link_range_m: float = field(default=30.0, metadata={"min": 0.0})

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class OutputSection:
    """``output:`` keys."""

    record_stride: int = field(default=1, metadata={"min": 1})
    plots: bool = True
    # steps between checkpoints of `survnet run` (RUN/checkpoint.pkl, for --resume); 0 = none.
    # 500 costs ~2% of an in-process 22000-step paper run (README, "The output folder").
    checkpoint_steps: int = field(default=500, metadata={"min": 0})

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class Scenario:
    """A whole run. ``seed`` alone fixes every random draw of the run."""

    name: str = "unnamed"
    seed: int = field(default=0, metadata={"min": 0})
    steps: int = field(default=22000, metadata={"min": 1, "max": 1_000_000_000})
    dt_s: float = field(default=1.0, metadata={"min": 1e-6})
    field_size_m: float = field(default=1000.0, metadata={"min": 1.0, "max": 1.0e7})
    engine: str = field(default="inprocess", metadata={"choices": ENGINES})
    ground: GroundParams = field(default_factory=GroundParams)
    uav: UavSection = field(default_factory=UavSection)
    planner: PlannerParams = field(default_factory=PlannerParams)
    network: NetworkSection = field(default_factory=NetworkSection)
    output: OutputSection = field(default_factory=OutputSection)
    sitl: SitlSection = field(default_factory=SitlSection)
    world: ops.WorldParams = field(default_factory=ops.WorldParams)
    faults: ops.FaultParams = field(default_factory=ops.FaultParams)

    def __post_init__(self) -> None:
        check_fields(self)
        # The ground model's field and step come from the top level, so they can never disagree.
        ground = dataclasses.replace(self.ground, field_size_m=self.field_size_m, dt_s=self.dt_s)
        object.__setattr__(self, "ground", ground)
        _check_sitl_links(self)
        ops.check_across_sections(self)
        _check_memory(self)
        # swarm-ga scores layouts with the mission's ground link range (known to the planners, like R)
        swarm = dataclasses.replace(self.planner.swarm, ground_link_range_m=self.network.ground_link_range_m)
        object.__setattr__(self, "planner", dataclasses.replace(self.planner, swarm=swarm))
        if self.planner.kind == "oracle" and self.engine == "sitl":  # (multicopter in process: docs/MODEL.md)
            raise ValueError("planner.kind: oracle is a centralized upper bound that reads the ground truth; only "
                             "the in-process engine runs it (no MAVLink path could)")


#: A run's recorded arrays may use at most this share of the machine's memory.
MEMORY_SHARE = 0.5


def run_memory_bytes(sc: "Scenario") -> int:
    """Bytes the run's recorder allocates up front: trajectories (float32) and per-step columns."""
    frames = sc.steps // sc.output.record_stride
    return frames * (sc.ground.n_agents + sc.uav.n_uavs) * 2 * 4 + sc.steps * (5 + sc.uav.n_uavs) * 8


def _check_memory(sc: "Scenario") -> None:
    need = run_memory_bytes(sc)
    try:
        have = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return
    if need > MEMORY_SHARE * have:
        raise ValueError(f"steps={sc.steps}, ground.n_agents={sc.ground.n_agents}, uav.n_uavs={sc.uav.n_uavs} "
                         f"need about {need / 1e9:.3g} GB for the recorded trajectories, more than half of this "
                         f"machine's {have / 1e9:.3g} GB; lower them or raise output.record_stride")


#: The most UAVs the sitl engine flies: each UAV's autopilot, planner and radio frames carry the
#: UAV's own MAVLink system id, ``uav id + 1``, an 8-bit field whose 251 and 255 are the radio hub's
#: and the planners' (bridge/sitl/mavlink/codec.py); 1-250 are the UAVs' (250 also the ground link's
#: source). The cap before issue 23, kept; no 250-UAV sitl run has been flown.
SITL_MAX_UAVS = 250


def _check_sitl_links(sc: "Scenario") -> None:
    """Cross-field checks of the autopilot and planner links, so a bad value fails before anything starts."""
    s = sc.sitl
    if sc.engine == "sitl" and sc.uav.n_uavs > SITL_MAX_UAVS:
        raise ValueError(f"uav.n_uavs: {sc.uav.n_uavs} UAVs are more than the sitl engine's {SITL_MAX_UAVS}: each "
                         "flies under its own 8-bit MAVLink system id, its id + 1 (251 and 255 are the radio hub's and "
                         "the planners'); the in-process engine flies up to 10,000")
    fleet = sc.uav.n_uavs + sc.uav.spares  # a spare at the base is a vehicle of its own
    if (urls := s.autopilots) and len(urls) != fleet:
        raise ValueError(f"sitl.autopilots: {len(urls)} URL(s) for {fleet} UAVs (one per UAV"
                         + (", spares included)" if sc.uav.spares else ")"))
    if urls and s.launched:
        raise ValueError("sitl.autopilots excludes sitl.ardupilot.binary and sitl.px4.binary "
                         "(--autopilot and --ardupilot/--px4 exclude each other)")
    if problem := launch_problem(s.firmwares(fleet), fleet, {n: getattr(s, n).binary for n in FIRMWARES}):
        raise ValueError(problem)
    if s.external_planners:
        bad = [i for i in s.external_planners if i >= sc.uav.n_uavs]
        if bad:
            raise ValueError(f"sitl.external_planners: UAV ids {bad} outside 0..{sc.uav.n_uavs - 1}")
        if s.external:
            raise ValueError("sitl.external_planners needs the bundled mocks (lockstep); "
                             "sitl.autopilots, sitl.ardupilot.binary or sitl.px4.binary is set")


def _check_scalar(value: Any, tp: Any, where: str, meta: dict) -> Any:
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {_short(value)}")
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {_short(value)}")
    elif tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {_short(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{where}: expected a finite number, got {_short(value)}")
    elif tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {_short(value)}")
    return value


def _build(cls: type, data: Any, where: str, base: Any = None) -> Any:
    """``cls`` from a YAML mapping; keys not given keep ``base``'s values (the enclosing section's own
    default for this field, e.g. the oracle's bigger search), else the class defaults."""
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
        if "parse" in meta:
            kwargs[name] = meta["parse"](value, key)
        elif dataclasses.is_dataclass(tp):
            kwargs[name] = _build(tp, value if value is not None else {}, key, _field_default(fields[name]))
        elif typing.get_origin(tp) is dict:
            kwargs[name] = _check_mapping(value, key)
        elif "shape" in meta:
            kwargs[name] = _check_matrix(value, meta["shape"], key)
        elif typing.get_origin(tp) is tuple:
            kwargs[name] = _check_vector(value, key, meta)
        else:
            kwargs[name] = _check_scalar(value, tp, key, meta)
    try:
        return dataclasses.replace(base, **kwargs) if base is not None else cls(**kwargs)
    except FieldError as exc:  # a field's limits (checked by the class itself, whatever the source)
        raise ConfigError(f"{where}.{exc.key}: {exc.problem}" if where else str(exc)) from None
    except (TypeError, ValueError) as exc:  # cross-field checks in __post_init__
        raise ConfigError(f"{where or 'top level'}: {exc}") from None


def _field_default(f: dataclasses.Field) -> Any:
    """A dataclass field's default value (None if it has none)."""
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None if f.default is dataclasses.MISSING else f.default


def _check_matrix(value: Any, shape: tuple[int, int], where: str) -> tuple:
    rows, cols = shape
    ok = isinstance(value, (list, tuple)) and len(value) == rows and all(
        isinstance(r, (list, tuple)) and len(r) == cols
        and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in r)
        for r in value
    )
    if not ok:
        raise ConfigError(f"{where}: expected {rows} rows of {cols} numbers, got {_short(value)}")
    return tuple(tuple(float(x) for x in r) for r in value)


def _check_mapping(value: Any, where: str) -> dict:
    """A free mapping (``planner.options``): string keys, YAML scalars or lists of them as values."""
    if value is None:
        return {}
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        raise ConfigError(f"{where}: expected a mapping of names to values, got {_short(value)}")
    for k, v in value.items():
        items = v if isinstance(v, list) else [v]
        if not all(isinstance(x, (str, int, float, bool)) or x is None for x in items):
            raise ConfigError(f"{where}.{k}: expected a number, string, boolean or a list of them, got {_short(v)}")
        if any(isinstance(x, float) and not math.isfinite(x) for x in items):
            raise ConfigError(f"{where}.{k}: expected a finite number, got {_short(v)}")
    return dict(value)


def _check_vector(value: Any, where: str, meta: dict) -> tuple:
    if not isinstance(value, (list, tuple)) or not value:
        raise ConfigError(f"{where}: expected a non-empty list of numbers, got {_short(value)}")
    return tuple(_check_scalar(v, float, where, meta) for v in value)


def scenario_from_dict(data: dict, source: str = "<dict>") -> Scenario:
    """Validate a plain mapping into a :class:`Scenario`; errors are prefixed with ``source``."""
    try:
        return _build(Scenario, data, "")
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def load_scenario(path: str | Path, overrides: dict | None = None, flags: dict | None = None) -> Scenario:
    """Read a scenario YAML file and apply ``overrides`` (dotted keys, e.g. ``{"planner.kind": "static"}``).

    Args:
        flags: how each override was given on the command line (``{"engine": "--engine sitl"}``),
            for error messages; the default is ``--set KEY=VALUE``.

    Raises:
        ConfigError: unreadable file, bad YAML, unknown key, wrong type or value out of range; an
            error in an override names its flag instead of the file.
    """
    path = Path(path)
    data = _parse_yaml(_read_text(path), str(path))
    overrides = overrides or {}
    for dotted, value in overrides.items():
        node = data
        parts = dotted.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{_flag(dotted, overrides, flags)}: {part} is not a section")
        node[parts[-1]] = value
    try:
        return scenario_from_dict(data, str(path))
    except ConfigError as exc:
        problem = str(exc)[len(str(path)) + 2:]
        # a cross-field check says "top level: KEY: ...": the key it names is the one to blame
        problem = problem.removeprefix("top level: ")
        key = problem.split(":")[0].strip()
        for dotted in overrides:
            if key == dotted or key.startswith(dotted + ".") or dotted.startswith(key + "."):
                raise ConfigError(f"{_flag(dotted, overrides, flags)}: {problem}") from None
        raise


def _flag(dotted: str, overrides: dict, flags: dict | None) -> str:
    return (flags or {}).get(dotted) or f"--set {dotted}={_short(overrides[dotted], 40)}"


#: Limits of a scenario file (README, "Scenario file limits"). A real scenario is a few KB and about 120
#: nodes; the limits bound what a hostile or mistaken file (a data dump, a log, an alias bomb) costs
#: before it is refused: at most 4 MiB read and 10,000 parse events, about 0.2 s and 8 MiB.
MAX_SCENARIO_BYTES = 4 << 20
MAX_SCENARIO_NODES = 10_000  # YAML nodes: each key, value and list item; an alias counts as what it repeats
MAX_SCENARIO_DEPTH = 64  # nested mappings and lists (the bundled scenarios: 5 levels)

# libyaml's parser (in PyYAML's wheels) scans 4 MiB in ~0.05 s, the pure-Python one in ~5 s.
_Base = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _StrictLoader(_Base):
    """SafeLoader that refuses duplicate keys (YAML's last-wins would silently drop a section)."""


def _no_duplicates(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise ConfigError(f"line {key_node.start_mark.line + 1}: duplicate key {_short(key, 40)}")
        seen.add(key)
    return loader.construct_mapping(node, deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _no_duplicates)
# YAML 1.1 reads 1e-3 as a string (its floats need a dot); a scenario means the number.
_StrictLoader.add_implicit_resolver("tag:yaml.org,2002:float",
                                    re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
                                    list("-+0123456789."))


def parse_value(raw: str):
    """One ``--set`` value, read as the scenario file would read it (``1e-3`` is a number)."""
    try:
        return yaml.load(raw, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except (yaml.YAMLError, ConfigError):
        return raw


def _read_text(path: Path) -> str:
    """The scenario file's text, reading at most :data:`MAX_SCENARIO_BYTES` + 1 bytes (so a huge
    file or a device such as /dev/zero is refused without being read)."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_SCENARIO_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read scenario: {exc.strerror}") from None
    if len(raw) > MAX_SCENARIO_BYTES:
        raise ConfigError(f"{path}: larger than {MAX_SCENARIO_BYTES >> 20} MiB, the limit of a scenario file "
                          "(a scenario is a few KB of YAML)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start}): a scenario is a YAML file") from None


def _check_shape(text: str) -> None:
    """Walk the YAML event stream (no objects built) and stop at the first limit exceeded: more
    than :data:`MAX_SCENARIO_NODES` nodes (an alias counted as the nodes it repeats, so an alias
    bomb is refused unexpanded), nesting deeper than :data:`MAX_SCENARIO_DEPTH`, or an alias of
    a collection inside itself. Raises ConfigError (yaml.YAMLError for bad YAML)."""
    nodes, sizes, open_ = 0, {}, []  # open_: (anchor, nodes before it) of each unclosed collection
    for ev in yaml.parse(text, Loader=_StrictLoader):  # noqa: S506 - events only, nothing constructed
        if isinstance(ev, yaml.AliasEvent):
            if any(anchor == ev.anchor for anchor, _ in open_):
                raise ConfigError(f"line {ev.start_mark.line + 1}: alias *{ev.anchor[:40]} inside its own "
                                  "anchor (a recursive structure)")
            nodes += sizes.get(ev.anchor, 1)
        elif isinstance(ev, yaml.ScalarEvent):
            nodes += 1
            if ev.anchor:
                sizes[ev.anchor] = 1
        elif isinstance(ev, yaml.CollectionStartEvent):
            open_.append((ev.anchor, nodes))
            nodes += 1
            if len(open_) > MAX_SCENARIO_DEPTH:
                raise ConfigError(f"line {ev.start_mark.line + 1}: nested deeper than {MAX_SCENARIO_DEPTH} levels, "
                                  "the limit of a scenario file")
        elif isinstance(ev, yaml.CollectionEndEvent):
            anchor, before = open_.pop()
            if anchor:
                sizes[anchor] = nodes - before
        if nodes > MAX_SCENARIO_NODES:
            raise ConfigError(f"line {ev.start_mark.line + 1}: more than {MAX_SCENARIO_NODES} YAML nodes (keys, "
                              "values, list items; aliases expanded), the limit of a scenario file")


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """Where and what, in one line: ``line 4, column 9: found character '\\t' that cannot start any token``."""
    mark, problem = getattr(exc, "problem_mark", None), getattr(exc, "problem", None)
    if mark is None or not problem:
        return short_repr(str(exc), 300)
    context = getattr(exc, "context", None)
    return f"line {mark.line + 1}, column {mark.column + 1}: {problem}" + (f" ({context})" if context else "")


def _parse_yaml(text: str, source: str) -> dict:
    """The scenario's top-level mapping; an empty file is an error (it would silently run defaults)."""
    try:
        _check_shape(text)  # before anything is built: the limits bound the load's cost
        data = yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML: {_yaml_problem(exc)}") from None
    if data is None:
        raise ConfigError(f"{source}: the scenario is empty; give at least its name (see scenarios/)")
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: top level must be a mapping of keys")
    return data


def scenario_to_dict(scenario: Scenario, loadable: bool = False) -> dict:
    """The fully resolved scenario as plain data (for summary.json).

    With ``loadable``, only the keys a scenario file may hold (``survnet config`` prints it, and
    loading that output gives the same scenario).
    """
    def plain(obj):
        if dataclasses.is_dataclass(obj):
            return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                    if not loadable or f.metadata.get("config", True)}
        if isinstance(obj, tuple):
            return [plain(v) for v in obj]
        if isinstance(obj, dict):
            return {k: plain(v) for k, v in obj.items()}
        return obj
    return plain(scenario)
