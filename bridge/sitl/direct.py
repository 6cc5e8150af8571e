"""The in-process engine's multicopter path: the SITL vehicle and observations, called directly.

Same vehicle: UAVs move with ``mock_autopilot.dynamics.advance`` (the bundled mock's own physics),
commanded with the float32 NED velocity a SET_POSITION_TARGET_LOCAL_NED would carry. Same
observations: own state as float32 (LOCAL_POSITION_NED), ground agents through
:class:`~bridge.sitl.ground_telemetry.GroundTelemetryModel` rounded as ADSB_VEHICLE, tracked by
:class:`~planner.tracking.GroundTracker`, neighbours through :class:`~bridge.sitl.radio.RadioModel`
rounded as LOCAL_POSITION_NED. With noise, latency and loss off, a sitl run with the same seed
gives the same trajectories (tests/sitl/test_equivalence.py).

One step ``t`` (time ``t dt``), in the order the SITL engine runs it over sockets:

1. the world measures: UAV positions as their autopilots report them (float32), ground telemetry
   batches queued and delivered;
2. each planner folds its reports into its tracks and builds its view and broadcast;
3. the radio delivers the broadcasts (range on the reported UAV positions);
4. each planner decides; the setpoint takes effect at the mock's next logic tick (0.1 s) and holds
   for the step (re-sent at the setpoint rate in sitl);
5. vehicles and ground agents advance ``dt``; metrics on the new positions.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from bridge.sitl import codec
from bridge.sitl.core import (MissionGeometry, PlannerCore, broadcast_wire, build_planner, command_wire,
                              world_streams)
from bridge.sitl.ground_telemetry import GroundTelemetryModel
from bridge.sitl.picture_codec import WirePayloads
from bridge.sitl.radio import RadioModel
from groundsim import boids
from groundsim.metrics import step_metrics
from mock_autopilot import dynamics


def geodetic_origin(scenario) -> codec.GeodeticOrigin:
    """The scenario's geodetic origin of the field."""
    s = scenario.sitl
    return codec.GeodeticOrigin(s.origin_lat_deg, s.origin_lon_deg, s.origin_alt_m)


def autopilot_homes(scenario) -> list[str]:
    """Each UAV's start corner as ArduPilot SITL's ``--home LAT,LON,ALT,YAW`` value (degrees, metres AMSL).

    An external autopilot must start where the field puts its UAV: the engine maps its
    GLOBAL_POSITION_INT to field coordinates through the same geodetic origin.
    """
    from bridge.inprocess import initial_uav_positions

    origin = geodetic_origin(scenario)
    start = initial_uav_positions(scenario.uav.n_uavs, scenario.uav.initial_square_m, scenario.field_size_m)
    lat, lon = codec.field_to_degE7(start, origin)
    return [f"{la / 1e7:.7f},{lo / 1e7:.7f},{origin.alt_m:g},0" for la, lo in zip(lat, lon)]


def mission_geometry(scenario) -> MissionGeometry:
    """What each planner knows in advance."""
    return MissionGeometry(scenario.uav.radio_range_m, scenario.field_size_m, scenario.dt_s, scenario.uav.altitude_m,
                           scenario.sitl.radio.budget_bytes_s, scenario.planner.swarm.burst_s)


def mock_dynamics_params() -> dynamics.DynamicsParams:
    """The bundled mock's vehicle model with its default parameters (as MockFleet builds it)."""
    from mock_autopilot.params import ParamStore

    return dynamics.DynamicsParams.from_arducopter(ParamStore({"SYSID_THISMAV": 1}).as_dict())


def mock_command_delay_s() -> float:
    """A setpoint received at a step boundary reaches the mock's dynamics at its next logic tick."""
    from mock_autopilot.fleet import LOGIC_RATE_HZ

    return 1.0 / LOGIC_RATE_HZ


def run_multicopter(scenario, steps: int | None = None, progress: Callable[[int], None] | None = None):
    """Run ``scenario`` in process with the SITL vehicle and observation path (see module doc).

    Returns:
        :class:`bridge.inprocess.RunResult`; partial on KeyboardInterrupt.
    """
    from bridge.inprocess import RunRecorder, initial_uav_positions, spawn_streams

    steps = scenario.steps if steps is None else steps
    gp, n, dt = scenario.ground, scenario.uav.n_uavs, scenario.dt_s
    radio_m = scenario.uav.radio_range_m
    streams = spawn_streams(scenario.seed, n)
    wstreams = world_streams(scenario.seed)
    origin = geodetic_origin(scenario)
    ground = boids.initial_state(gp, streams.ground_init)
    start_xy = initial_uav_positions(n, scenario.uav.initial_square_m, scenario.field_size_m)
    dyn = mock_dynamics_params()
    delay = mock_command_delay_s()
    previous = np.zeros((n, 3))
    state = dynamics.initial_state(codec.field_to_ned(start_xy, scenario.uav.altitude_m), params=dyn)
    geom = mission_geometry(scenario)
    cores = [PlannerCore(i, build_planner(scenario.planner, streams.planners[i]), scenario.sitl.tracking, geom)
             for i in range(n)]
    tel = GroundTelemetryModel(scenario.sitl.ground_telemetry, n, dt, wstreams.ground_telemetry)
    radio = RadioModel(scenario.sitl.radio, n, wstreams.radio)
    payloads = WirePayloads(n, geom.radio_budget_bytes_s, geom.burst_s, origin)  # shared pictures, as sitl sends them

    rec = RunRecorder(steps, gp.n_agents, n, scenario.output.record_stride)
    partial = False
    try:
        for t in range(steps):
            now = t * dt
            own_xy = codec.f32(state.position_ned_m[:, :2])
            own_vel = codec.f32(state.velocity_ned_m_s[:, :2])
            tel.measure(t, now, ground.position_m, ground.velocity_m_s, own_xy, radio_m)
            reports: list[list] = [[] for _ in range(n)]
            for b in tel.deliver(now):
                reports[b.uav].append(codec.ground_wire(b.ids, b.xy_m, b.vel_m_s, origin))
            views = [cores[i].view(t, now, own_xy[i], own_vel[i], reports[i]) for i in range(n)]
            for i in range(n):
                b = cores[i].broadcast(views[i])
                radio.send(now, i, broadcast_wire(b, payloads(i, b.payload, now)), own_xy, radio_m)
            received: list[list] = [[] for _ in range(n)]
            for receiver, _sender, payload in radio.deliver(now):
                received[receiver].append(payload)
            decisions = [cores[i].decide(views[i], received[i]) for i in range(n)]
            command = np.array([command_wire(d) for d in decisions]).reshape(n, 3)
            for i, d in enumerate(decisions):
                if d.genes.size:
                    rec.speed_gene[t, i] = d.genes[0]
            # the mock applies a new setpoint at its next 10 Hz logic tick: the old one holds until then
            state = dynamics.advance(state, dynamics.velocity_target(previous), delay, dyn)
            state = dynamics.advance(state, dynamics.velocity_target(command), dt - delay, dyn)
            previous = command
            ground = boids.step(ground, gp, streams.ground_motion)
            uav_xy = codec.f32(state.position_ned_m[:, :2])
            m = step_metrics(ground.position_m, uav_xy, scenario.network.ground_link_range_m, radio_m)
            rec.record(t, m, ground.position_m, uav_xy)
            if progress is not None:
                progress(1)
    except KeyboardInterrupt:
        partial = True
    return rec.result(partial, extra={"mobility": "multicopter"})
