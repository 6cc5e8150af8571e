"""Parameter table (ArduCopter names, defaults and MAVLink types) and a small store.

Only the parameters that govern the mock's behaviour exist, plus the mock's own SIM_*
knobs. Values are float64 in the store; the MAVLink type says how ArduCopter declares them
(AP_Int8/16/32 or AP_Float), which PARAM_VALUE reports and PARAM_SET rounds to.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import tempfile
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

INT8 = mavlink2.MAV_PARAM_TYPE_INT8
INT16 = mavlink2.MAV_PARAM_TYPE_INT16
INT32 = mavlink2.MAV_PARAM_TYPE_INT32
REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32

_INT_RANGE = {INT8: (-128, 127), INT16: (-32768, 32767), INT32: (-2**31, 2**31 - 1)}


class ParamError(KeyError):
    """An unknown parameter name or index."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: ArduCopter name (<= 16 chars), default, MAVLink type, unit note."""

    name: str
    default: float
    ptype: int
    doc: str = ""


# Order matters: it is the PARAM_VALUE index order, stable across runs like ArduPilot's.
SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("FORMAT_VERSION", 120, INT16),
    ParamSpec("SYSID_THISMAV", 1, INT16, "MAVLink system id"),
    ParamSpec("SYSID_MYGCS", 255, INT16, "GCS sysid whose HEARTBEAT feeds the GCS failsafe"),
    ParamSpec("SCHED_LOOP_RATE", 400, INT16, "Hz; caps SET_MESSAGE_INTERVAL"),
    ParamSpec("ANGLE_MAX", 3000, INT16, "cdeg; tilt limit, sets the speed ceiling"),
    ParamSpec("ARMING_CHECK", 1, INT32, "0: only the mandatory pre-arm checks"),
    ParamSpec("DISARM_DELAY", 10, INT8, "s; auto-disarm when landed and armed"),
    ParamSpec("GUID_TIMEOUT", 3.0, REAL32, "s; GUIDED velocity/accel setpoint timeout"),
    ParamSpec("WPNAV_SPEED", 1000, REAL32, "cm/s; GUIDED position target speed"),
    ParamSpec("WPNAV_RADIUS", 200, REAL32, "cm"),
    ParamSpec("WPNAV_SPEED_UP", 250, REAL32, "cm/s"),
    ParamSpec("WPNAV_SPEED_DN", 150, REAL32, "cm/s"),
    ParamSpec("WPNAV_ACCEL", 250, REAL32, "cm/s^2; horizontal acceleration"),
    ParamSpec("WPNAV_ACCEL_Z", 100, REAL32, "cm/s^2"),
    ParamSpec("PILOT_SPEED_UP", 250, INT16, "cm/s; takeoff climb rate"),
    ParamSpec("PILOT_SPEED_DN", 0, INT16, "cm/s"),
    ParamSpec("LAND_SPEED", 50, INT16, "cm/s; final descent"),
    ParamSpec("LAND_SPEED_HIGH", 0, INT16, "cm/s; 0 = WPNAV_SPEED_DN"),
    ParamSpec("LAND_ALT_LOW", 1000, INT16, "cm; switch to LAND_SPEED below this"),
    ParamSpec("RTL_ALT", 1500, INT32, "cm"),
    ParamSpec("RTL_ALT_FINAL", 0, INT16, "cm; 0 = land"),
    ParamSpec("RTL_CLIMB_MIN", 0, INT16, "cm"),
    ParamSpec("RTL_SPEED", 0, INT16, "cm/s; 0 = WPNAV_SPEED"),
    ParamSpec("RTL_LOIT_TIME", 5000, INT32, "ms"),
    ParamSpec("WP_YAW_BEHAVIOR", 2, INT8, "0 = hold heading, else face travel"),
    ParamSpec("ATC_SLEW_YAW", 6000, REAL32, "cdeg/s"),
    ParamSpec("FS_GCS_ENABLE", 0, INT8, "1 RTL, 3 SmartRTL/RTL, 4 SmartRTL/Land, 5 Land, 7 Brake/Land"),
    ParamSpec("FS_GCS_TIMEOUT", 5.0, REAL32, "s"),
    ParamSpec("FS_OPTIONS", 0, INT32),
    ParamSpec("FENCE_ENABLE", 0, INT8),
    ParamSpec("FENCE_TYPE", 7, INT8, "bit0 max alt, bit1 circle, bit2 polygon"),
    ParamSpec("FENCE_ACTION", 1, INT8, "0 report, 1 RTL/Land, 2 Land, 3 SmartRTL/RTL/Land, 4 Brake/Land"),
    ParamSpec("FENCE_ALT_MAX", 100.0, REAL32, "m"),
    ParamSpec("FENCE_RADIUS", 300.0, REAL32, "m"),
    ParamSpec("FENCE_MARGIN", 2.0, REAL32, "m"),
    ParamSpec("BATT_CAPACITY", 3300, INT32, "mAh"),
    # AP_BattMonitor's failsafe (Copter defaults) and SITL's pack and wind (mock_autopilot/battery.py, wind.py)
    ParamSpec("BATT_MONITOR", 4, INT8, "4: analog voltage and current (copter.parm)"),
    ParamSpec("BATT_LOW_VOLT", 10.5, REAL32, "V; low failsafe below this for BATT_LOW_TIMER s"),
    ParamSpec("BATT_LOW_MAH", 0, REAL32, "mAh left; low failsafe below this, 0 = off"),
    ParamSpec("BATT_CRT_VOLT", 0, REAL32, "V; critical failsafe, 0 = off"),
    ParamSpec("BATT_CRT_MAH", 0, REAL32, "mAh left; critical failsafe, 0 = off"),
    ParamSpec("BATT_LOW_TIMER", 10, INT8, "s a low voltage must last"),
    ParamSpec("BATT_FS_LOW_ACT", 0, INT8, "0 none, 1 Land, 2 RTL, 3 SmartRTL/RTL, 4 SmartRTL/Land, 5 Terminate"),
    ParamSpec("BATT_FS_CRT_ACT", 0, INT8, "as BATT_FS_LOW_ACT"),
    ParamSpec("SIM_BATT_VOLTAGE", 12.6, REAL32, "V; SITL's full (or, without capacity, constant) pack voltage"),
    ParamSpec("SIM_BATT_CAP_AH", 0, REAL32, "Ah; > 0: SIM_Battery's voltage curve (0: constant voltage)"),
    ParamSpec("SIM_SPEEDUP", 1, REAL32, "simulated/wall time ratio the SITL runs at (its --speedup)"),
    ParamSpec("SIM_WIND_SPD", 0, REAL32, "m/s"),
    ParamSpec("SIM_WIND_DIR", 180, REAL32, "deg the wind comes from"),
    ParamSpec("SIM_WIND_TURB", 0, REAL32, "m/s std of turbulence"),
    ParamSpec("SIM_WIND_T", 0, INT8, "0 square law below SIM_WIND_T_ALT, 1 none, 2 linear"),
    ParamSpec("SIM_WIND_T_ALT", 60, REAL32, "m; full wind from this height"),
    ParamSpec("SIM_WIND_T_COEF", 0.01, REAL32, "1/s; linear profile's slope"),
    ParamSpec("SR0_POSITION", 0, INT16, "Hz; unused by the mock, for GCS compatibility"),
    # Flight-mode switch: ArduCopter's FLTMODE_CH and FLTMODE1..6 with the values SITL runs
    # with (Tools/autotest/default_params/copter.parm; firmware defaults are all STABILIZE).
    ParamSpec("FLTMODE_CH", 5, INT8, "RC channel of the 6-position flight-mode switch, 0 = none"),
    ParamSpec("FLTMODE1", 7, INT8, "mode at PWM <= 1230 (copter.parm: CIRCLE)"),
    ParamSpec("FLTMODE2", 9, INT8, "mode at 1231..1360 (LAND)"),
    ParamSpec("FLTMODE3", 6, INT8, "mode at 1361..1490 (RTL)"),
    ParamSpec("FLTMODE4", 3, INT8, "mode at 1491..1620 (AUTO)"),
    ParamSpec("FLTMODE5", 5, INT8, "mode at 1621..1749 (LOITER)"),
    ParamSpec("FLTMODE6", 0, INT8, "mode at >= 1750 (STABILIZE; SITL's RC5 is 1800)"),
    ParamSpec("INITIAL_MODE", 0, INT8, "mode set when boot completes"),
    ParamSpec("RC_OVERRIDE_TIME", 3.0, REAL32, "s an RC_CHANNELS_OVERRIDE lasts; 0 off, <0 forever"),
    # The mock's own knobs (not ArduCopter's):
    # Boot timeline, s of vehicle time (defaults depend on the boot profile, see boot.py).
    ParamSpec("SIM_BOOT_TIME", 1.0, REAL32, "s until \"ArduPilot Ready\" (HEARTBEAT BOOT before)"),
    ParamSpec("SIM_EKF_TIME", 2.0, REAL32, "s until the EKF uses GPS: LOCAL_POSITION_NED, GUIDED arming"),
    ParamSpec("SIM_GPS_TIME", 0.0, REAL32, "s until a GPS fix (position in GLOBAL_POSITION_INT); 0 = EKF"),
    ParamSpec("SIM_ORIGIN_TIME", 0.0, REAL32, "s until EKF origin and home are set; 0 = EKF"),
    ParamSpec("SIM_ARM_TIME", 0.0, REAL32, "s until sensor pre-arm checks pass; 0 = EKF"),
    # SITL's simulated RC receiver (AP_RCProtocol_UDP defaults), PWM us per channel.
    ParamSpec("SIM_RCIN1", 1500, INT16, "us"),
    ParamSpec("SIM_RCIN2", 1500, INT16, "us"),
    ParamSpec("SIM_RCIN3", 1000, INT16, "us (throttle low)"),
    ParamSpec("SIM_RCIN4", 1500, INT16, "us"),
    ParamSpec("SIM_RCIN5", 1800, INT16, "us (flight-mode switch: position 6)"),
    ParamSpec("SIM_RCIN6", 1000, INT16, "us"),
    ParamSpec("SIM_RCIN7", 1000, INT16, "us"),
    ParamSpec("SIM_RCIN8", 1800, INT16, "us"),
    ParamSpec("SIM_TKOFF_DELAY", 3.0, REAL32, "s on the ground after NAV_TAKEOFF"),
    ParamSpec("SIM_PHYS_RATE", 50, INT16, "Hz physics substeps"),
    ParamSpec("SIM_VEL_DELAY", 0.18, REAL32, "s command dead time"),
    ParamSpec("SIM_VEL_TAU", 0.183, REAL32, "s attitude lag"),
    ParamSpec("SIM_JERK", 16.1, REAL32, "m/s^3"),
    ParamSpec("SIM_GUST_STD", 0.0, REAL32, "m/s^2 disturbance (wind turbulence)"),
    ParamSpec("SIM_GPS_NOISE", 0.0, REAL32, "m std of reported position"),
    ParamSpec("SIM_VEL_NOISE", 0.0, REAL32, "m/s std of reported velocity"),
    ParamSpec("SIM_SEED", 0, INT32, "seed of the noise streams"),
)

class ParamTable:
    """One firmware's parameter table: its specs in PARAM_VALUE index order, by name and index."""

    def __init__(self, specs: tuple[ParamSpec, ...]) -> None:
        self.specs = tuple(specs)
        self.by_name: dict[str, ParamSpec] = {s.name: s for s in self.specs}
        self.index_by_name: dict[str, int] = {s.name: i for i, s in enumerate(self.specs)}
        if len(self.by_name) != len(self.specs):
            raise ValueError("a parameter name appears twice")


#: ArduCopter's table (the module-level SPECS, SPEC_BY_NAME and INDEX_BY_NAME are its parts).
ARDUPILOT_TABLE = ParamTable(SPECS)
SPEC_BY_NAME: dict[str, ParamSpec] = ARDUPILOT_TABLE.by_name
INDEX_BY_NAME: dict[str, int] = ARDUPILOT_TABLE.index_by_name


def param_name(raw) -> str:
    """A PARAM_* message's ``param_id`` as a str: up to its first NUL (pymavlink gives str or bytes)."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


def coerce(spec: ParamSpec, value: float) -> float:
    """The value as the declared type stores it (integers rounded and clamped)."""
    if spec.ptype in _INT_RANGE:
        lo, hi = _INT_RANGE[spec.ptype]
        return float(min(max(int(round(value)), lo), hi))
    return float(value)


class ParamStore(dict):
    """Current values, by name; optionally persisted to a text file ("NAME VALUE" lines).

    A dict of every parameter's value (``store[name]`` and ``get`` are the dict's own, so the
    autopilot's many reads per tick cost no Python call); change values only with :meth:`set`.
    """

    def __init__(self, overrides: dict[str, float] | None = None, path: str | None = None,
                 defaults: dict[str, float] | None = None, table: ParamTable = ARDUPILOT_TABLE):
        """``defaults`` replace the table's defaults (a boot profile's timings); ``overrides``
        (file values, --set) go on top. ``table``: the firmware's parameters (ArduCopter's by
        default; mock_autopilot.px4.params for PX4)."""
        self.table = table
        super().__init__((s.name, float(s.default)) for s in table.specs)
        for name, value in (defaults or {}).items():
            self.set(name, value, save=False)
        self.path = path
        #: the loaded file's lines as they were (comments, blank lines, parameters the mock does
        #: not have, e.g. a full ArduPilot parameter file): save() keeps them and their order
        self.file_lines: list[str] = []
        for name, value in (overrides or {}).items():
            self.set(name, value, save=False)

    def get(self, name: str, default: float = 0.0) -> float:
        return dict.get(self, name, default)

    def __setitem__(self, name: str, value: float) -> None:
        raise TypeError("parameters change through ParamStore.set() (type coercion, saving)")

    def __len__(self) -> int:
        return len(self.table.specs)

    def as_dict(self) -> dict[str, float]:
        return dict(self)

    def by_index(self, index: int) -> tuple[ParamSpec, float]:
        """(spec, value) at ``index``; raises ParamError when out of range."""
        specs = self.table.specs
        if not 0 <= index < len(specs):
            raise ParamError(index)
        spec = specs[index]
        return spec, dict.__getitem__(self, spec.name)

    def set(self, name: str, value: float, save: bool = True) -> float:
        """Set and return the stored value; ParamError for unknown names, ValueError for NaN/inf."""
        spec = self.table.by_name.get(name)
        if spec is None:
            raise ParamError(name)
        if not math.isfinite(float(value)):
            raise ValueError(f"{name}: non-finite value")
        stored = coerce(spec, float(value))
        dict.__setitem__(self, name, stored)
        if save and self.path:
            self.save(self.path)
        return stored

    def save(self, path: str) -> None:
        """Write every parameter (MAVProxy/Mission Planner .parm format), losing nothing of the
        loaded file: its lines stay as they were, in their order, but the values of the mock's
        parameters (each such line keeps its separator and its comment); the mock's parameters
        the file did not hold follow as "NAME VALUE", in the table's order."""
        lines, held = [], set()
        for line in self.file_lines:
            m = _VALUE_LINE.match(line)
            if m and m.group(2) in self.table.by_name:
                held.add(m.group(2))
                line = f"{m.group(1)}{m.group(2)}{m.group(3)}{self[m.group(2)]:.7g}{m.group(5)}"
            lines.append(line)
        lines += [f"{spec.name} {self[spec.name]:.7g}" for spec in self.table.specs if spec.name not in held]
        replace_file(path, "".join(line + "\n" for line in lines))


def replace_file(path: str, text: str, mode: int | None = None) -> None:
    """Write ``text`` to ``path`` whole: into a hidden temporary of a name nobody else has, beside
    it, then renamed over it, so a killed mock leaves the old file and no other file is touched (a
    fixed ``PATH.tmp`` would have been written over whatever held that name). The file keeps its
    mode; a new one gets ``mode`` (default: what ``open`` gives, 0666 less the umask)."""
    folder, name = os.path.split(os.path.abspath(path))
    try:
        keep = os.stat(path).st_mode & 0o777
    except FileNotFoundError:
        keep = mode if mode is not None else 0o666 & ~_umask()
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.tmp-", dir=folder)
    try:
        os.fchmod(fd, keep)
        with os.fdopen(fd, "w", encoding="ascii") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def file_lines(path: str) -> list[str]:
    """The lines of ``path`` as they are (without their line ends), for :meth:`ParamStore.save`."""
    with open(path, encoding="ascii", errors="replace") as fh:
        return fh.read().splitlines()


#: a parameter line as save() rewrites it: indent, NAME, separator, value, the rest (a comment)
_VALUE_LINE = re.compile(r"^(\s*)([A-Za-z][A-Za-z0-9_]{0,15})([ \t,]+)([^\s#]+)(.*)$")


def load_file(path: str, table: ParamTable = ARDUPILOT_TABLE) -> dict[str, float]:
    """Read a .parm file ("NAME VALUE" or "NAME,VALUE", # comments); names not in ``table`` kept out."""
    known = table.by_name
    values: dict[str, float] = {}
    with open(path, encoding="ascii", errors="replace") as fh:
        for line in fh:
            line = line.split("#", 1)[0].strip().replace(",", " ")
            parts = line.split()
            if len(parts) >= 2 and parts[0] in known:
                try:
                    values[parts[0]] = float(parts[1])
                except ValueError:
                    continue
    return values


class ParamFileError(ValueError):
    """A --params path that must not be read or written (not a parameter file, a directory)."""


#: One parameter line: NAME VALUE or NAME,VALUE (MAVProxy / Mission Planner), NAME as
#: AP_Param allows (at most 16 characters).
_PARAM_LINE = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,15}[ \t,]+[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def check_param_file(path: str) -> None:
    """Raise ParamFileError unless ``path`` may be loaded and overwritten: a new file in an
    existing directory, an empty file, or one holding only parameter lines (# comments and
    blank lines allowed). So a scenario YAML or any other file is never overwritten."""
    if os.path.isdir(path):
        raise ParamFileError(f"--params {path}: is a directory")
    if not os.path.exists(path):
        parent = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(parent):
            raise ParamFileError(f"--params {path}: directory {parent} does not exist")
        return
    if not os.path.isfile(path):
        raise ParamFileError(f"--params {path}: not a regular file")
    try:
        with open(path, encoding="ascii") as fh:
            lines = fh.read().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamFileError(f"--params {path}: cannot read it as a parameter file ({exc})") from None
    for n, line in enumerate(lines, 1):
        text = line.split("#", 1)[0].strip()
        if text and not _PARAM_LINE.match(text):
            raise ParamFileError(f"--params {path}: line {n} is not NAME VALUE ({line.strip()[:40]!r}); "
                                 "refusing to overwrite a file that is not a parameter file")
