"""The in-process engine: a vehicle model and an observation model, composed, in the one step loop.

Vehicle models (how a UAV moves, what its own telemetry says):

- :class:`KinematicVehicles`: the paper's ``P(t) = P(t-1) + V(t) dt``, exact positions;
- :class:`MulticopterVehicles`: the bundled mock's own multicopter dynamics
  (``mock_autopilot.dynamics``), commanded with the float32 NED velocity a
  SET_POSITION_TARGET_LOCAL_NED would carry, reporting float32 positions (LOCAL_POSITION_NED).

Observation models (what each planner hears, from its own telemetry):

- :class:`TruthObservation`: the paper's reading: the ground agents within R of the UAV, exactly,
  and the broadcasts of the UAVs within R, at once;
- :class:`LinkObservation`: the sitl engine's link models called directly: ground telemetry
  (:mod:`bridge.models.telemetry`) rounded as ADSB_VEHICLE, tracked per agent
  (:class:`planner.tracking.GroundTracker`), neighbours through :mod:`bridge.models.radio` rounded
  as LOCAL_POSITION_NED. With noise, latency and loss off, a sitl run with the same seed gives the
  same trajectories (tests/sitl/test_equivalence.py).

- :class:`~bridge.inprocess.oracle.CentralObservation`: ``planner.kind: oracle`` only, the labelled
  upper bound: one central planner that reads the ground truth (kinematic UAVs, in process; the
  config refuses it elsewhere), in its own module so the one reader of the truth stands apart.

``uav.mobility`` picks the vehicles; the observation follows it (kinematic -> truth, multicopter ->
links). Every step is two-phase: all UAVs observe and decide from one snapshot, then all move, so
results do not depend on UAV order.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from bridge.inprocess import operations as inops
from bridge.inprocess.oracle import CentralObservation
from bridge.inprocess.radio import PayloadRadio
from bridge.models import operations as ops
from bridge.models.picture import WirePayloads
from bridge.models.radio import RadioModel
from bridge.models.telemetry import GroundTelemetryModel
from bridge.models.wire import f32, field_to_ned, ground_wire
from bridge.run.core import PlannerCore, broadcast_wire, build_planner, call_planner, commands_wire
from bridge.run.geometry import geodetic_origin, mission_geometry, start_positions
from bridge.run.loop import NO_HOOKS, RunHooks, run_loop
from bridge.run.result import RunResult, fleet_battery_pct
from bridge.run.streams import RunStreams, spawn_streams, world_streams
from groundsim.telemetry import hearing
from mock_autopilot import dynamics
from mock_autopilot.params import ParamStore
from planner import CENTRAL_KINDS
from planner.types import Decision, make_local_views, make_observations_batched

# -- vehicles ------------------------------------------------------------------------------------


class KinematicVehicles:
    """The paper's UAVs: ``P(t) = P(t-1) + V(t) dt`` with the decided velocity (non-finite -> 0)."""

    def __init__(self, start_xy_m: np.ndarray) -> None:
        self.xy_m = np.array(start_xy_m, dtype=np.float64)
        self.vel_m_s = np.zeros_like(self.xy_m)

    def reported(self) -> tuple[np.ndarray, np.ndarray]:
        """``(U, 2)`` own position and velocity as each UAV knows them (exact here)."""
        return self.xy_m, self.vel_m_s

    def truth_xy(self) -> np.ndarray:
        """``(U, 2)`` true positions (metres)."""
        return self.xy_m

    def fly(self, decisions: list[Decision], dt_s: float) -> None:
        """Move every UAV for ``dt_s`` at its decided velocity."""
        command = np.array([d.velocity_xy_m_s for d in decisions]).reshape(len(decisions), 2)
        command = np.where(np.isfinite(command), command, 0.0)
        self.xy_m = self.xy_m + command * dt_s
        self.vel_m_s = command


def mock_dynamics_params() -> dynamics.DynamicsParams:
    """The bundled mock's vehicle model with its default parameters (as MockFleet builds it)."""
    return dynamics.DynamicsParams.from_arducopter(ParamStore({"SYSID_THISMAV": 1}).as_dict())


def mock_command_delay_s() -> float:
    """A setpoint received at a step boundary reaches the mock's dynamics at its next logic tick."""
    # the fleet module (sockets, every vehicle module: about 95 ms) only for this constant, and
    # only in the multicopter composition
    from mock_autopilot.fleet import LOGIC_RATE_HZ  # noqa: PLC0415 - see above

    return 1.0 / LOGIC_RATE_HZ


class MulticopterVehicles:
    """The bundled mock's multicopters, flown with wire-rounded velocity setpoints.

    A setpoint sent at a step boundary takes effect at the mock's next 10 Hz logic tick; the previous
    one holds until then, as over MAVLink.
    """

    def __init__(self, start_xy_m: np.ndarray, altitude_m: float) -> None:
        self.params = mock_dynamics_params()
        self.delay_s = mock_command_delay_s()
        self.state = dynamics.initial_state(field_to_ned(start_xy_m, altitude_m), params=self.params)
        self.previous = np.zeros((len(start_xy_m), 3))
        # one target and one packed parameter array, reused: per step they cost more than the physics
        self._target = dynamics.velocity_target(self.previous)
        n = len(start_xy_m)
        self._target.climb_limit_m_s, self._target.descent_limit_m_s = np.full(n, np.inf), np.full(n, np.inf)
        self._packed = self.params.as_array()
        self._report()

    def _report(self) -> None:
        # LOCAL_POSITION_NED's float32 values, once per move (fresh arrays each time: callers may keep them)
        self._xy, self._vel = f32(self.state.position_ned_m[:, :2]), f32(self.state.velocity_ned_m_s[:, :2])

    def reported(self) -> tuple[np.ndarray, np.ndarray]:
        """``(U, 2)`` own position and velocity as LOCAL_POSITION_NED carries them (float32)."""
        return self._xy, self._vel

    def truth_xy(self) -> np.ndarray:
        """``(U, 2)`` positions as the autopilots report them (float32 of the state)."""
        return self._xy

    def fly(self, decisions: list[Decision], dt_s: float) -> None:
        """Advance ``dt_s``: the old setpoint until the next logic tick, then the new one."""
        command = commands_wire(decisions)
        p, target = self.params, self._target
        target.velocity_ned_m_s[:] = self.previous
        dynamics.advance_in_place(self.state, target, self.delay_s, p, packed=self._packed)
        target.velocity_ned_m_s[:] = command
        dynamics.advance_in_place(self.state, target, dt_s - self.delay_s, p, packed=self._packed)
        self.previous = command
        self._report()


# -- observations --------------------------------------------------------------------------------

#: the decision of a UAV that is not planned this step (not on station: bridge/inprocess/operations.py)
IDLE = Decision(velocity_xy_m_s=np.zeros(2), genes=np.zeros(0))


class TruthObservation:
    """The paper's reading: each UAV hears the agents within R exactly and its neighbours at once."""

    def __init__(self, scenario, planner_rngs) -> None:
        self.sc = scenario
        self.planners = [build_planner(scenario.planner, rng) for rng in planner_rngs]
        # range R on the UAVs' positions, sitl.radio latency/loss, payloads cut to the radio budget;
        # with latency and loss 0 it delivers what the paper's instant radio does
        self.air = PayloadRadio(scenario, scenario.uav.n_uavs)

    def decide(self, t: int, ground, own_xy: np.ndarray, own_vel: np.ndarray, active=None) -> list[Decision]:
        """Every planner's decision at step ``t`` (views, broadcasts, delivery, decisions); with
        ``active`` ``(U,)`` only those UAVs are planned and on the radio (the others: :data:`IDLE`)."""
        sc, r = self.sc, self.sc.uav.radio_range_m
        dt = sc.dt_s
        on = [True] * len(self.planners) if active is None else list(active)
        views = make_local_views(t, t * dt, own_xy, own_vel, ground.position_m, ground.velocity_m_s,
                                 hearing(ground.position_m, own_xy, r), r, sc.field_size_m, dt, self.air.budget_bytes_s)
        broadcasts = [call_planner(i, p, "broadcast", v) if on[i] else None
                      for i, (p, v) in enumerate(zip(self.planners, views))]
        delivered, receivers = self.air.exchange(t * dt, broadcasts, own_xy,
                                                 (ground.position_m, sc.network.ground_link_range_m), alive=active)
        observations = make_observations_batched(views, delivered, receivers)
        return [call_planner(i, p, "decide", obs) if on[i] else IDLE
                for i, (p, obs) in enumerate(zip(self.planners, observations))]

    def fresh_planner(self, i: int, rng: np.random.Generator) -> None:
        """UAV ``i`` starts a sortie: a new planner on its own stream (bridge/inprocess/operations.py)."""
        self.planners[i] = build_planner(self.sc.planner, rng)


class LinkObservation:
    """The sitl engine's link models called directly: telemetry + tracking, radio, wire rounding."""

    def __init__(self, scenario, planner_rngs, seed: int) -> None:
        n = scenario.uav.n_uavs
        wstreams = world_streams(seed)
        geom = mission_geometry(scenario)
        self.sc = scenario
        self.origin = geodetic_origin(scenario)
        self.cores = [PlannerCore(i, build_planner(scenario.planner, rng), scenario.sitl.tracking, geom)
                      for i, rng in enumerate(planner_rngs)]
        self.telemetry = GroundTelemetryModel(scenario.sitl.ground_telemetry, n, scenario.dt_s, wstreams.ground_telemetry)
        self.radio = RadioModel(scenario.sitl.radio, n, wstreams.radio)
        # shared pictures as the sitl node sends and decodes them (budget, MAVLink rounding)
        self.payloads = WirePayloads(n, geom.radio_budget_bytes_s, geom.burst_s, self.origin)

    def decide(self, t: int, ground, own_xy: np.ndarray, own_vel: np.ndarray, active=None) -> list[Decision]:
        """Every planner's decision at step ``t``, in the order the sitl engine runs it over sockets;
        with ``active`` ``(U,)`` only those UAVs are planned and on the radio (the others: :data:`IDLE`)."""
        n, now, r = len(self.cores), t * self.sc.dt_s, self.sc.uav.radio_range_m
        on = range(n) if active is None else np.flatnonzero(active).tolist()
        self.telemetry.measure(t, now, ground.position_m, ground.velocity_m_s, own_xy, r)
        reports = self._reports(self.telemetry.deliver(now), n)
        views = {i: self.cores[i].view(t, now, own_xy[i], own_vel[i], reports[i]) for i in on}
        sent = {}
        for i in on:
            b = self.cores[i].broadcast(views[i])
            sent[i] = broadcast_wire(b, self.payloads(i, b.payload, now))
        self.radio.send_all(now, sent, own_xy, r, alive=active,
                            ground=(ground.position_m, self.sc.network.ground_link_range_m))
        received: list[list] = [[] for _ in range(n)]
        for receiver, _sender, payload in self.radio.deliver(now):
            received[receiver].append(payload)
        return [self.cores[i].decide(views[i], received[i]) if i in views else IDLE for i in range(n)]

    def fresh_planner(self, i: int, rng: np.random.Generator) -> None:
        """UAV ``i`` starts a sortie: a new planner and tracker on its own stream (bridge/inprocess/operations.py)."""
        self.cores[i] = PlannerCore(i, build_planner(self.sc.planner, rng), self.sc.sitl.tracking, mission_geometry(self.sc))


    def _reports(self, batches: list, n: int) -> list[list]:
        """Per UAV, its ground reports as decoded from ADSB_VEHICLE (all batches rounded in one go:
        the rounding is per value, so it is the same as one batch at a time)."""
        reports: list[list] = [[] for _ in range(n)]
        if not batches:
            return reports
        ids, xy, vel = ground_wire(np.concatenate([b.ids for b in batches]), np.concatenate([b.xy_m for b in batches]),
                                   np.concatenate([b.vel_m_s for b in batches]), self.origin)
        start = 0
        for b in batches:
            end = start + len(b.ids)
            reports[b.uav].append((ids[start:end], xy[start:end], vel[start:end]))
            start = end
        return reports


# -- the engine ----------------------------------------------------------------------------------


class InProcessEngine:
    """Vehicles + observation, stepped by :func:`bridge.run.loop.run_loop` (see the module doc).

    Resumable by snapshot: the engine object is its whole state (vehicles, planners, trackers,
    telemetry and radio queues, their Generators), so :meth:`snapshot` gives itself to pickle.
    """

    resume_mode = "snapshot"

    def __init__(self, scenario, streams: RunStreams) -> None:
        start = start_positions(scenario)
        self.sc = scenario
        self.multicopter = scenario.uav.mobility == "multicopter"
        self.operation = None
        flying = ops.flies_operation(scenario) or ops.has_wind(scenario)
        # an operation's fleet (spares included) is the UAVs every model below is built for
        fleet = (dataclasses.replace(scenario, uav=dataclasses.replace(
            scenario.uav, n_uavs=ops.fleet_size(scenario), spares=0)) if flying else scenario)
        central = scenario.planner.kind in CENTRAL_KINDS  # the oracle: config allows it only here
        if self.multicopter:
            self.vehicles = MulticopterVehicles(start, scenario.uav.altitude_m)
            self.observation = (CentralObservation(fleet, streams) if central
                                else LinkObservation(fleet, streams.planners, scenario.seed))
        else:
            self.vehicles = KinematicVehicles(start)
            self.observation = (CentralObservation(fleet, streams) if central
                                else TruthObservation(fleet, streams.planners))
        if flying:  # bridge/inprocess/operations.py
            self.vehicles = inops.operation_vehicles(scenario, self.vehicles)
            self.operation = inops.Operation(scenario, self.vehicles, self.observation, streams.planners)
        self._all = np.ones(ops.fleet_size(scenario), dtype=bool)

    def start(self) -> None:
        """Nothing to bring up: the vehicles start airborne at their corners."""

    def snapshot(self) -> "InProcessEngine":
        """The state a checkpoint pickles: the engine itself (pickled together with the streams)."""
        return self

    def restore(self, state: "InProcessEngine") -> None:
        """Take over a snapshot's state (the scenario stays this run's own, equal in every number)."""
        self.__dict__.update({k: v for k, v in vars(state).items() if k != "sc"})

    def planners(self) -> list:
        """Each UAV's planner object (to name one that cannot be pickled)."""
        obs = self.observation
        return list(obs.planners) if not isinstance(obs, LinkObservation) else [c.planner for c in obs.cores]

    def step(self, t: int, ground) -> np.ndarray:
        """Observe and decide from one snapshot, then fly ``dt``; ``(U,)`` speed genes."""
        own_xy, own_vel = self.vehicles.reported()
        if self.operation is not None:
            return self.operation.step(t, ground, own_xy, own_vel)
        decisions = self.observation.decide(t, ground, own_xy, own_vel)
        self.vehicles.fly(decisions, self.sc.dt_s)
        return np.array([d.genes[0] if d.genes.size else 0.0 for d in decisions])

    def truth_xy(self) -> np.ndarray:
        """``(U, 2)`` positions for the metrics."""
        return self.vehicles.truth_xy()

    def relays(self) -> np.ndarray:
        """The UAVs on station relay (an operation's others and the lost do not); else every UAV."""
        return self._all if self.operation is None else self.operation.planned()

    def fleet_phases(self) -> np.ndarray | None:
        """``(U,)`` each UAV's relief phase (-1: lost) when an operation is flown, else None."""
        return self.operation.phases() if self.operation is not None and ops.flies_operation(self.sc) else None

    def fleet_battery_pct(self) -> np.ndarray | None:
        """``(U,)`` each UAV's battery left (%; nan: lost or an unlimited pack) when an operation is flown."""
        op = self.operation
        if op is None or not ops.flies_operation(self.sc):
            return None
        return fleet_battery_pct(op.consumed_mah, op.p.capacity_mah, op.lost)

    def finish(self) -> None:
        """Nothing to land."""

    abort = finish

    def close(self) -> None:
        """Nothing to release."""

    def extra(self, steps_done: int) -> dict:
        """``{"mobility": "multicopter"}`` for the multicopter composition; ``operations`` when one is
        flown; ``ground_mesh`` (the costed relay's airtime) when the ground relays."""
        out = {"mobility": "multicopter"} if self.multicopter else {}
        if self.operation is not None and ops.flies_operation(self.sc):
            out["operations"] = self.operation.summary()
        mesh = self._ground_mesh()
        if mesh is not None:
            out["ground_mesh"] = mesh.summary(steps_done * self.sc.dt_s)
        return out

    def _ground_mesh(self):
        """The costed ground relay of the observation's radio (None: none, or not relayed)."""
        obs = self.observation
        model = obs.air.model if hasattr(obs, "air") else getattr(obs, "radio", None)
        return getattr(model, "mesh", None)

    def resume_how(self) -> str:
        """``--resume`` restores the pickled engine and goes on from the checkpoint's step."""
        return "by snapshot"

    def summary_block(self, extra: dict) -> dict | None:
        """``extra`` at the top of ``summary.json`` (``mobility``, a failure's lines), or nothing."""
        return extra or None

    def console_lines(self, extra: dict) -> list[str]:  # noqa: ARG002 - the Engine signature
        """Nothing goes wrong in process without stopping the run: no lines."""
        return []


def run_inprocess(scenario, hooks: RunHooks = NO_HOOKS, steps: int | None = None) -> RunResult:
    """Run a scenario in process (its seed fixes the run); see :func:`bridge.run.loop.run_loop`
    (``hooks.checkpoint``/``hooks.resume``: :mod:`bridge.run.checkpoint`; announce and out_dir unused)."""
    streams = spawn_streams(scenario.seed, ops.fleet_size(scenario))
    return run_loop(scenario, InProcessEngine(scenario, streams), streams, steps, hooks)
