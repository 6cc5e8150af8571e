"""How a scenario names its autopilots' firmware and SITL binaries, checked without starting anything."""

from __future__ import annotations

import os
from pathlib import Path

#: ``sitl.firmware`` names: the bundled mocks' profile and the SITL binary launched per UAV
FIRMWARES = ("ardupilot", "px4")


def firmware_names(names) -> tuple[str, ...] | None:
    """The firmware names of a YAML list or ``ardupilot,px4,...`` text, lower case; None if any is not one."""
    if isinstance(names, str):
        names = names.split(",")
    if not isinstance(names, (list, tuple)) or not all(isinstance(x, str) for x in names):
        return None
    out = tuple(x.strip().lower() for x in names if x.strip())
    return out if out and all(x in FIRMWARES for x in out) else None


def executable_problem(path: str, what: str = "an arducopter SITL binary") -> str | None:
    """Why ``path`` cannot be the SITL binary ``what`` (PX4's needs its ``etc/`` beside ``bin/``), or None."""
    p = Path(path).expanduser()
    if path and not (p.is_file() and os.access(p, os.X_OK)):
        return f"{path!r} is not an executable file (the path to {what})"
    if what.startswith("PX4") and path and not (p.resolve().parent.parent / "etc").is_dir():
        return f"{path!r}: no etc/ folder beside its bin/ (PX4's build leaves build/px4_sitl_default/etc there)"
    return None


def file_problem(path: str) -> str | None:
    """Why ``path`` is not a file, or None (empty: nothing named)."""
    return f"{path!r}: no such file" if path and not Path(path).expanduser().is_file() else None


def launch_problem(firmwares: list[str], n_uavs: int, binaries: dict[str, str]) -> str | None:
    """Why ``sitl.firmware`` (one name per UAV, or one for all) and the SITL binaries given
    (``{firmware: path or ""}``) do not fit together, or None: a launched fleet needs a binary for
    each firmware it names and names each one given."""
    if len(firmwares) != n_uavs:
        return f"sitl.firmware: {len(firmwares)} names for {n_uavs} UAVs (one for all, or one each)"
    kinds, given = set(firmwares), {n for n, path in binaries.items() if path}
    for name in sorted(kinds ^ given) if given and n_uavs else ():
        return (f"sitl.firmware {'names' if name in kinds else 'has no'} {name} UAVs but --{name} (sitl.{name}.binary) "
                f"is {'not ' if name in kinds else ''}given: set sitl.firmware (e.g. px4, or ardupilot,ardupilot,px4,px4) "
                "to say which UAV flies which")
    return None
