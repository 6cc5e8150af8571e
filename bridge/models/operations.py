"""The operation's scenario values (issue 22): wind (``world:``), losses (``faults:``) and the checks
of the ``uav:`` relief keys; flown by the in-process engine (bridge/inprocess/operations.py).

Parameter classes checked at construction (:func:`groundsim.checks.check_fields`), like the ground
and planner sections, so a value is refused from Python exactly as from a scenario file;
``bridge/config.py`` uses them as its ``world:`` and ``faults:`` sections and their checks for
``uav.endurance_min``, ``uav.base_m`` (the config layer adds the file and key names). A ``parse``
only normalises the YAML form (a list becomes a tuple); its ``check`` says why a value is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from groundsim.checks import check_fields, short_repr


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def as_tuple(value: Any, where: str = "") -> Any:
    """A YAML list as a tuple (anything else as given, for the check to judge)."""
    return tuple(value) if isinstance(value, list) else value


def check_endurance_min(v: Any) -> str | None:
    """``uav.endurance_min``: absent (None, unlimited: today's behaviour) or 1-1440 minutes."""
    if v is None:
        return None
    if not _number(v):
        return f"expected a number of minutes (or no key: unlimited), got {short_repr(v)}"
    return None if 1.0 <= v <= 1440.0 else f"{short_repr(v)} is outside 1-1440 minutes"


def check_base_m(v: Any) -> str | None:
    """``uav.base_m``: absent (None: the field's centre) or ``[x, y]`` metres."""
    if v is None or (isinstance(v, tuple) and len(v) == 2 and all(_number(x) for x in v)):
        return None
    return f"expected [x, y] in metres on the field, got {short_repr(v)}"


def check_uav_loss(v: Any) -> str | None:
    """``faults.uav_loss``: a list of steps (whole numbers >= 0, one UAV lost at each) or a rate
    (losses per UAV-hour, 0-60)."""
    if isinstance(v, tuple):
        if all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in v):
            return None
        return f"expected a list of steps (whole numbers >= 0), got {short_repr(v)}"
    if _number(v):
        return None if 0.0 <= v <= 60.0 else f"{short_repr(v)} losses per UAV-hour is outside 0-60"
    return f"expected a list of steps or a rate per UAV-hour, got {short_repr(v)}"


@dataclass(frozen=True)
class WorldParams:
    """``world:`` keys: the wind, blowing from ``wind_dir_deg`` (as ArduPilot's SIM_WIND_DIR:
    0 from the north, 90 from the east) at ``wind_m_s``, and its turbulence ``wind_turb_m_s`` (m/s,
    SIM_WIND_TURB's meaning: the standard deviation of SITL's random horizontal and vertical gust
    speeds; up to 10 m/s, a storm's turbulence around a small multicopter)."""

    wind_m_s: float = field(default=0.0, metadata={"min": 0.0, "max": 50.0})
    wind_dir_deg: float = field(default=0.0, metadata={"min": 0.0, "max": 360.0})
    wind_turb_m_s: float = field(default=0.0, metadata={"min": 0.0, "max": 10.0})

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class FaultParams:
    """``faults:`` keys: UAV losses (a lost UAV falls silent; its motors stop)."""

    uav_loss: tuple[int, ...] | float = field(default=(), metadata={"parse": as_tuple, "check": check_uav_loss})

    def __post_init__(self) -> None:
        check_fields(self)

    @property
    def loss_steps(self) -> tuple[int, ...]:
        """The given loss steps, sorted (none when a rate is given)."""
        return tuple(sorted(self.uav_loss)) if isinstance(self.uav_loss, tuple) else ()

    @property
    def loss_rate_per_uav_h(self) -> float:
        """Losses per UAV-hour (0 when steps are given)."""
        return 0.0 if isinstance(self.uav_loss, tuple) else float(self.uav_loss)


# -- what a scenario flies (the engines, the metrics and the streams ask here, one answer) -----------


def flies_operation(scenario) -> bool:
    """True when the run flies an operation: ``uav.endurance_min``, ``uav.spares`` or
    ``faults.uav_loss`` set (then metrics.csv has the fleet's columns and summary.json ``operations``)."""
    u, f = scenario.uav, scenario.faults
    return u.endurance_min is not None or u.spares > 0 or bool(f.loss_steps) or f.loss_rate_per_uav_h > 0.0


def has_wind(scenario) -> bool:
    """True when ``world.wind_m_s`` blows or ``world.wind_turb_m_s`` gusts (a gust alone is a wind too)."""
    w = scenario.world
    return w.wind_m_s > 0.0 or w.wind_turb_m_s > 0.0


def fleet_size(scenario) -> int:
    """UAVs in the run: ``n_uavs`` on station plus ``uav.spares`` at the base."""
    return scenario.uav.n_uavs + scenario.uav.spares


def px4_params(scenario) -> dict[str, float]:
    """An operation's PX4 parameters (issue 22), set by PARAM_SET at start-up: SITL's battery
    simulator drains the pack in ``uav.endurance_min`` armed (SIM_BAT_DRAIN, s; it drains by the
    clock, not by the load) down to empty (SIM_BAT_MIN_PCT 0: by default it stops at 50 %), and the
    estimate reads the simulated volts as they are (BAT1_V_LOAD_DROP 0: the simulated pack does not
    sag under load, so PX4's default throttle correction would read ~10 % high in a hover)."""
    if scenario.uav.endurance_min is None:
        return {}
    return {"SIM_BAT_DRAIN": float(scenario.uav.endurance_min) * 60.0, "SIM_BAT_MIN_PCT": 0.0,
            "BAT1_V_LOAD_DROP": 0.0}


def base_xy_m(scenario) -> tuple[float, float]:
    """``uav.base_m``, or the field's centre when absent (metres)."""
    b = scenario.uav.base_m
    c = scenario.field_size_m / 2.0
    return (c, c) if b is None else (float(b[0]), float(b[1]))


def check_across_sections(sc) -> None:
    """The operation keys against the rest of scenario ``sc`` (bridge/config.py calls it once the
    sections are built): the base on the field, the fleet within the limit, the losses within the
    run, and in sitl what its operation needs (hosted planners, ArduPilot).

    Raises:
        ValueError: naming the key.
    """
    u = sc.uav
    if u.base_m is not None and not all(0.0 <= c <= sc.field_size_m for c in u.base_m):
        raise ValueError(f"uav.base_m: {list(u.base_m)} is off the {sc.field_size_m:g} m field")
    if u.spares and u.n_uavs + u.spares > 250:  # a fleet with spares (without: uav.n_uavs' own bound)
        raise ValueError(f"uav.spares: {u.n_uavs} UAVs + {u.spares} spares is more than 250")
    late = [k for k in sc.faults.loss_steps if k >= sc.steps]
    if late:
        raise ValueError(f"faults.uav_loss: step {late[0]} is not within the run's {sc.steps} steps")
    if sc.engine == "sitl" and (flies_operation(sc) or has_wind(sc)):
        s = sc.sitl
        if s.external_planners:
            raise ValueError("sitl.external_planners: an operation (uav.endurance_min, uav.spares, faults.uav_loss, "
                             "world.wind_m_s, world.wind_turb_m_s) is flown with hosted planners only")
        if "px4" in s.firmware and has_wind(sc):  # SIH (PX4 v1.15) has no wind parameter
            key = "world.wind_m_s" if sc.world.wind_m_s > 0.0 else "world.wind_turb_m_s"
            raise ValueError(f"{key}: PX4 SITL's SIH quad has no wind model (v1.15 has no SIH wind "
                             "parameter): a wind is flown on ArduPilot and in process only, not with px4 in sitl.firmware")
