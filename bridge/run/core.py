"""One UAV's decision loop over decoded inputs, shared verbatim by the multicopter and sitl engines.

:class:`PlannerCore` holds a planner and its ground tracker. Its inputs are what arrives on the
UAV's links, already decoded to field units (own telemetry, ground reports, neighbour broadcasts);
the SITL node feeds it from sockets, the in-process multicopter engine from the same models called
directly (with the same float32/degE7 rounding, :mod:`bridge.models.wire`), so the two engines
cannot drift apart here.
"""

from __future__ import annotations

import math

import numpy as np

from bridge.models.wire import command_wire as _command_wire
from bridge.models.wire import commands_wire as _commands_wire
from bridge.models.wire import f32
from bridge.run.geometry import MissionGeometry
from groundsim.checks import short_repr
from planner import make_planner
from planner.tracking import GroundTracker, TrackerParams
from planner.types import MAX_SPEED_M_S, Decision, LocalView, UavBroadcast, make_local_view, make_observation


class PlannerError(RuntimeError):
    """A planner raised, or decided what no vehicle may be sent; the message names the UAV, the
    planner's class, the call and the error."""


def call_planner(uav_id: int, planner, method: str, arg):
    """``planner.<method>(arg)``; an exception becomes a :class:`PlannerError` naming the planner.

    A user's planner is code survnet does not know: the run's failure line must say whose it was.
    ``decide``'s :class:`Decision` is checked here too, the one place every engine (in process,
    sitl, ``survnet plan``) calls a planner through: a non-finite velocity or a speed beyond
    :data:`planner.types.MAX_SPEED_M_S` is a :class:`PlannerError` as a raise is, so no
    SET_POSITION_TARGET_LOCAL_NED is ever built from it (before, NaN was sent as 0: the UAV hovered
    and the run looked like ``static``).
    """
    try:
        out = getattr(planner, method)(arg)
    except Exception as exc:
        text = str(exc).splitlines()[0] if str(exc) else ""
        raise PlannerError(f"UAV {uav_id}'s planner {_planner_name(planner)}.{method} raised "
                           f"{type(exc).__name__}{': ' + text if text else ''}") from exc
    if method == "decide":
        problem = decision_problem(out)
        if problem is not None:
            raise PlannerError(f"UAV {uav_id}'s planner {_planner_name(planner)}.decide returned {problem}")
    return out


def _planner_name(planner) -> str:
    cls = type(planner)
    return f"{cls.__module__}:{cls.__qualname__}"


def decision_problem(decision) -> str | None:
    """Why ``decision`` may not be flown (``"a non-finite velocity (nan, 0.0)"``), or None.

    Flyable: a ``velocity_xy_m_s`` of two finite numbers whose speed is at most
    :data:`planner.types.MAX_SPEED_M_S` (m/s).
    """
    v = getattr(decision, "velocity_xy_m_s", None)
    if v is None:
        return f"{short_repr(decision)}, not a planner.types.Decision"
    try:
        vx, vy = (float(x) for x in np.ravel(v))
    except (TypeError, ValueError):
        return f"a velocity {short_repr(v)}, not two numbers (m/s north, east)"
    if not (math.isfinite(vx) and math.isfinite(vy)):
        return f"a non-finite velocity ({vx!r}, {vy!r})"
    speed = math.hypot(vx, vy)
    if speed > MAX_SPEED_M_S:
        return (f"a velocity of {speed:.4g} m/s ({vx:.4g}, {vy:.4g}), beyond the {MAX_SPEED_M_S:g} m/s "
                "any planner may ask for (planner.types.MAX_SPEED_M_S)")
    return None


class PlannerCore:
    """A planner plus its ground tracker, fed with decoded link inputs.

    Args:
        uav_id: this UAV's id (0-based).
        planner: the planner object (:func:`planner.make_planner`).
        tracking: tracker settings.
        geometry: mission geometry.
    """

    def __init__(self, uav_id: int, planner, tracking: TrackerParams, geometry: MissionGeometry) -> None:
        self.uav_id = uav_id
        self.planner = planner
        self.tracker = GroundTracker(tracking)
        self.geometry = geometry

    def view(self, step: int, time_s: float, own_xy_m, own_vel_m_s,
             reports: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> LocalView:
        """Fold the ground reports heard since the last step into the tracks; build the LocalView.

        Args:
            own_xy_m, own_vel_m_s: ``(2,)`` own position/velocity from own autopilot telemetry.
            reports: ``[(ids (k,), xy (k, 2), vel (k, 2)), ...]`` decoded ground reports, in arrival order.
        """
        if len(reports) == 1:
            ids, xy, vel = reports[0]
        elif reports:
            ids = np.concatenate([r[0] for r in reports])
            xy = np.concatenate([r[1] for r in reports])
            vel = np.concatenate([r[2] for r in reports])
        else:
            ids, xy, vel = np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros((0, 2))
        self.tracker.update(time_s, ids, xy, vel)
        # the tracks cover agents heard lately; the view keeps those estimated within R, as heard
        g = self.geometry
        t_ids, t_xy, t_vel = self.tracker.within(own_xy_m, g.radio_range_m)
        return make_local_view(self.uav_id, step, time_s, own_xy_m, own_vel_m_s, t_xy, t_vel, t_ids,
                               g.radio_range_m, g.field_size_m, g.dt_s, g.radio_budget_bytes_s,
                               copy=False)  # within() made these arrays for this view alone

    def broadcast(self, view: LocalView) -> UavBroadcast:
        """This step's radio message (the planner's own choice of content)."""
        return call_planner(self.uav_id, self.planner, "broadcast", view)

    def decide(self, view: LocalView, received: list[UavBroadcast]) -> Decision:
        """The planner's decision from the view and the broadcasts received this step."""
        return call_planner(self.uav_id, self.planner, "decide", make_observation(view, received))


def build_planner(section, rng: np.random.Generator):
    """One UAV's planner from the scenario's ``planner:`` section and its own stream."""
    return make_planner(section, rng)


def command_wire(decision: Decision) -> np.ndarray:
    """``(3,)`` NED velocity setpoint of a decision as it goes on the wire (float32, NaN -> 0, vz = 0)."""
    return _command_wire(decision.velocity_xy_m_s)


def commands_wire(decisions: list[Decision]) -> np.ndarray:
    """``(U, 3)`` :func:`command_wire` of every decision (one rounding for all: it is per value)."""
    return _commands_wire([np.asarray(d.velocity_xy_m_s, dtype=np.float64).reshape(2) for d in decisions])


def broadcast_wire(b: UavBroadcast, payload=None) -> UavBroadcast:
    """A broadcast as the receiver decodes it (float32 position/velocity, int coverage).

    ``payload``: its shared picture as decoded (:class:`bridge.models.picture.WirePayloads`), or None.
    """
    return UavBroadcast(uav_id=b.uav_id, position_xy_m=f32(b.position_xy_m), velocity_xy_m_s=f32(b.velocity_xy_m_s),
                        coverage=int(b.coverage), time_s=round(b.time_s * 1000.0) / 1000.0, payload=payload)
