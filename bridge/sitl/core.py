"""One UAV's decision loop over decoded inputs, shared verbatim by both engines.

:class:`PlannerCore` holds a planner and its ground tracker. Its inputs are what arrives on the
UAV's links, already decoded to field units (own telemetry, ground reports, neighbour broadcasts);
the SITL node feeds it from sockets, the in-process multicopter path from the same models called
directly (with the same float32/degE7 rounding), so the two engines cannot drift apart here.

Also here: the run's extra random streams and the vehicle's start state, both engines' common ground.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bridge.sitl import codec
from planner.tracking import GroundTracker, TrackerParams
from planner.types import Decision, LocalView, UavBroadcast, make_local_view, make_observation

#: spawn_key of the sitl path's streams: the fifth child of the run's SeedSequence. spawn_streams
#: (bridge/inprocess.py) uses the first four, so these never change the existing draws.
SITL_STREAMS_KEY = 4


@dataclass(frozen=True)
class WorldStreams:
    """Random streams of the world-side link models (ground telemetry, radio)."""

    ground_telemetry: np.random.Generator
    radio: np.random.Generator


def world_streams(seed: int) -> WorldStreams:
    """Streams for the ground telemetry and radio models, children of ``SeedSequence(seed)``'s 5th child."""
    root = np.random.SeedSequence(seed, spawn_key=(SITL_STREAMS_KEY,))
    g, r = root.spawn(2)
    return WorldStreams(np.random.default_rng(g), np.random.default_rng(r))


@dataclass(frozen=True)
class MissionGeometry:
    """What every planner knows of the mission before it starts (not the world's state)."""

    radio_range_m: float
    field_size_m: float
    dt_s: float
    altitude_m: float
    radio_budget_bytes_s: float = 1e9  # payload budget (sitl.radio.budget_bytes_s)
    burst_s: float = 2.0  # its token bucket depth (planner.swarm.burst_s)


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
        if reports:
            ids = np.concatenate([r[0] for r in reports])
            xy = np.concatenate([r[1] for r in reports])
            vel = np.concatenate([r[2] for r in reports])
        else:
            ids, xy, vel = np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros((0, 2))
        t_ids, t_xy, t_vel = self.tracker.step(time_s, ids, xy, vel)
        # the tracks cover agents heard lately; the view keeps those estimated within R, as heard
        d = t_xy - np.asarray(own_xy_m, dtype=np.float64)
        near = d[:, 0] ** 2 + d[:, 1] ** 2 <= self.geometry.radio_range_m**2
        g = self.geometry
        return make_local_view(self.uav_id, step, time_s, own_xy_m, own_vel_m_s, t_xy[near], t_vel[near],
                               t_ids[near], g.radio_range_m, g.field_size_m, g.dt_s, g.radio_budget_bytes_s)

    def broadcast(self, view: LocalView) -> UavBroadcast:
        """This step's radio message (the planner's own choice of content)."""
        return self.planner.broadcast(view)

    def decide(self, view: LocalView, received: list[UavBroadcast]) -> Decision:
        """The planner's decision from the view and the broadcasts received this step."""
        return self.planner.decide(make_observation(view, received))


def build_planner(section, rng: np.random.Generator):
    """``planner.make_planner`` for this scenario's ``planner:`` section (either API generation)."""
    import planner

    if hasattr(planner, "PlannerParams"):
        return planner.make_planner(section, rng)
    return planner.make_planner(section.kind, section.ga, rng)


def command_wire(decision: Decision) -> np.ndarray:
    """``(3,)`` NED velocity setpoint as it goes on the wire: float32, non-finite -> 0, vz = 0."""
    v = np.asarray(decision.velocity_xy_m_s, dtype=np.float64).reshape(2)
    v = np.where(np.isfinite(v), v, 0.0)
    return codec.f32(np.array([v[0], v[1], 0.0]))


def broadcast_wire(b: UavBroadcast, payload=None) -> UavBroadcast:
    """A broadcast as the receiver decodes it (float32 position/velocity, int coverage).

    ``payload``: its shared picture as decoded (``bridge.sitl.picture_codec.WirePayloads``), or None.
    """
    xy, vel = codec.broadcast_wire(b.position_xy_m, b.velocity_xy_m_s)
    return UavBroadcast(uav_id=b.uav_id, position_xy_m=xy, velocity_xy_m_s=vel, coverage=int(b.coverage),
                        time_s=round(b.time_s * 1000.0) / 1000.0, payload=payload)
