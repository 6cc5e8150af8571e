"""The sitl engine: the paper's swarm flown through real MAVLink command paths.

Composition (all on loopback): the autopilots (:mod:`bridge.sitl.autopilots`: the bundled
:class:`mock_autopilot.fleet.MockFleet`, autopilots at ``sitl.autopilots``, or ArduCopter / PX4
SITLs started here), a :class:`~bridge.sitl.ground_station.GroundStation`,
a :class:`~bridge.sitl.radio_hub.RadioHub`, and one :class:`~bridge.sitl.node.PlannerNode` per UAV,
hosted here as objects that talk to the world only through their three links.

Lockstep (bundled mocks): the engine is the only clock. Startup ticks the fleet by 0.1 s while
every node runs the careful GCS sequence concurrently; the mission step ``t`` is:

1. truth: UAV positions as their autopilots report them (the fleet's float32 LOCAL_POSITION_NED);
2. ground station publishes step ``t`` (ADSB_VEHICLE + marker); nodes build views, broadcast;
3. the radio hub collects every live node's broadcast, relays within R, sends its marker;
4. nodes decide and send SET_POSITION_TARGET_LOCAL_NED;
5. the fleet advances ``dt`` in setpoint periods, nodes re-sending their setpoints in between;
6. the ground swarm steps; metrics on the truth.

With noise, latency and loss off this is the in-process multicopter path step for step
(``uav.mobility: multicopter``, bridge/inprocess/engine.py), so trajectories agree up to float32.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

import numpy as np

from bridge.models.operations import fleet_size
from bridge.models.radio import RadioModel
from bridge.models.telemetry import GroundTelemetryModel
from bridge.run.core import PlannerCore, build_planner
from bridge.run.geometry import geodetic_origin, mission_geometry, start_positions
from bridge.run.loop import NO_HOOKS, NothingToFly, RunHooks, run_loop
from bridge.run.streams import RunStreams, spawn_streams, world_streams
from bridge.sitl.autopilots import autopilot_source
from bridge.sitl.contract import SitlContract
from bridge.sitl.external import RemotePlanners, config_digest
from bridge.sitl.faults import Faults, apply_faults
from bridge.sitl.gcs_out import GcsForwarder
from bridge.sitl.ground_station import GroundStation
from bridge.sitl.keeper import SetpointKeeper
from bridge.sitl.lost import LostUavs
from bridge.sitl.mavlink import codec, signing
from bridge.sitl.mavlink.link import LinkError, Readiness, connect
from bridge.sitl.mavlink.tlog import TlogWriter
from bridge.sitl.node import NodeConfig, PlannerNode, join_world, nodes_events
from bridge.sitl.pacing import judge_clock_rate, load_step_kernels, wait_for_clocks
from bridge.sitl.radio_hub import RadioHub
from bridge.sitl.vehicle.client import VehicleClient, drive, wait_for_clock_rates
from bridge.sitl.vehicle.connection import ClientConfig
from bridge.sitl.vehicle.errors import VehicleError
from bridge.sitl.vehicle.firmware import FlightMode
from bridge.sitl.vehicle.profiles import BY_NAME

#: Startup tick of the lockstep fleet (s): the mock's logic period.
STARTUP_TICK_S = 0.1


class SitlRun:
    """One sitl run's wiring and state (composition root of the engine).

    Args:
        scenario: validated scenario.
        out_dir: where tlogs go (``tlogs/uav<i>.tlog``); None = no tlogs.
        faults: injected faults (tests).
        announce: called once with ``{uav: {"autopilot": url, "ground": url, "radio": url}}`` for the
            UAVs planned outside (``sitl.external_planners``), before the world waits for them.
    """

    def __init__(self, scenario, out_dir: Path | None = None, faults: Faults | None = None,
                 announce: Callable[[dict], None] | None = None, streams: RunStreams | None = None) -> None:
        self.sc = scenario
        self.n = fleet_size(scenario)  # an operation's spares too (bridge/sitl/operations.py)
        self.dt = scenario.dt_s
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.faults = faults or Faults()
        self.streams = streams if streams is not None else spawn_streams(scenario.seed, self.n)
        self.world = world_streams(scenario.seed)
        self.origin = geodetic_origin(scenario)
        self.geometry = mission_geometry(scenario)
        self.start_xy = start_positions(scenario)
        self.epoch_us = int(time.time() * 1e6)
        self.signing_key = signing.scenario_key(scenario)  # None: unsigned links
        self.closed = False
        self.nodes: list[PlannerNode | None] = [None] * self.n
        self.alive = np.ones(self.n, dtype=bool)  # UAV exists (not lost for good)
        # UAV left GUIDED by someone else's hand (RC, a GCS, a failsafe): its planner stops commanding it
        self.released = np.zeros(self.n, dtype=bool)
        self._t = 0  # the mission step being run (for events)
        self.tlogs: list[TlogWriter | None] = [None] * self.n
        self.autopilot_urls: list[str] = []
        self.events: list[str] = []
        # the bundled mocks, autopilots given by URL, or SITLs started here (bridge/sitl/autopilots.py)
        self.autopilots = autopilot_source(scenario, self.origin, self.start_xy, self.out_dir, self.events)
        # lost UAVs' vehicles, kept within reach until they are made safe (bridge/sitl/lost.py); a
        # closed link is opened again in one attempt, no waiting (a refused TCP connect fails at once)
        self.lost = LostUavs(scenario.sitl.lost_uav_action, lambda i: self.connect_autopilot(i, 0.0), self.events)
        self.lost_why: dict[int, str] = {}
        self.mission_t0_s = 0.0
        self._mission_t0_ap: dict[int, float] = {}  # each autopilot's own clock at mission start (s)
        # external autopilots: each one's measured clock rate as a fraction of sitl.speedup (start-up)
        self.clock_rates: dict[int, float] = {}
        self._planner_rngs = list(self.streams.planners)
        self.external_ids = list(scenario.sitl.external_planners)
        if self.external_ids and scenario.sitl.external:
            raise ValueError("sitl.external_planners needs the bundled mocks (lockstep); sitl.autopilots is set")
        self.hosted_ids = [i for i in range(self.n) if i not in self.external_ids]
        self.remote: RemotePlanners | None = None
        # the world's two servers, made at start-up once the autopilots are up (None before: a
        # start-up that fails earlier still closes and reports, bridge/sitl/contract.py)
        self.ground: GroundStation | None = None
        self.radio: RadioHub | None = None
        self.announce = announce
        self._last_xy = self.start_xy.copy()
        self._readiness = Readiness()  # one poll() over the autopilot links before pumping them all
        self.keeper = SetpointKeeper(lambda: [self.nodes[i].client for i in self.live_nodes()])
        self.gcs = None  # sitl.gcs_out: the ground station's feed
        if scenario.sitl.gcs_out:
            self.gcs = GcsForwarder(scenario.sitl.gcs_out, self.origin, scenario.sitl.gcs_ground_rate_hz)

    # -- clock ---------------------------------------------------------------------------------
    def now(self) -> float:
        """Seconds: the fleet's simulated time, or wall time times the autopilots' speed-up."""
        return self.autopilots.now()

    @property
    def lockstep(self) -> bool:
        """True when the engine drives the bundled mocks' clock."""
        return self.autopilots.lockstep

    def tick(self, seconds: float = STARTUP_TICK_S) -> None:
        """Let ``seconds`` of (simulated) time pass and service the servers.

        Setpoint streams that the firmware needs kept up (PX4 leaves OFFBOARD about a second after
        the last one) go on meanwhile, for UAVs done with start-up while others are not."""
        if self.lockstep:
            self.autopilots.advance(seconds)
        else:
            self._sleep_until(self.now() + seconds)
        for i in self.live_nodes():
            client = self.nodes[i].client
            if client.profile.min_setpoint_rate_hz:
                self._guard(i, client.keep_alive)
        self.ground.service()
        self.radio.service()

    def _pump_live(self) -> None:
        for i in self.live_nodes():
            self._guard(i, self._pump_and_resend, i)

    def _sleep_until(self, t_s: float) -> None:
        """Real time: pump every node (setpoints re-sent on time) until clock time ``t_s``."""
        while True:
            self._pump_live()
            left = (t_s - self.now()) / self.sc.sitl.speedup
            if left <= 0:
                return
            time.sleep(min(left, 0.02))

    def _sleep_until_autopilots(self, steps: int) -> None:
        """Real time: wait until every live autopilot's own clock shows ``steps`` dt since the mission began.

        Pacing by the vehicles' clocks (SYSTEM_TIME at 10 Hz), not by wall time x ``sitl.speedup``,
        keeps each step ``dt`` long for the vehicle even when a loaded machine slows a SITL down;
        the slowest vehicle sets the pace (the others fly on meanwhile, as real ones would). A
        stopped clock is the watchdog's, after ``telemetry_timeout_s`` of nominal speed-up (+1 wall s).
        """
        target = steps * self.dt

        def behind() -> dict[int, float]:
            clocks = {i: self.nodes[i].client.autopilot_now() for i in self.paced_nodes()}
            return {i: c for i, c in clocks.items() if c - self._mission_t0_ap.get(i, 0.0) < target - 1e-6}

        wait_for_clocks(self._pump_live, behind, self.sc.sitl.telemetry_timeout_s / max(self.sc.sitl.speedup, 1e-3) + 1)

    # -- wiring --------------------------------------------------------------------------------
    def start(self) -> None:
        """Start the autopilots, the ground station and the radio; connect and prepare every planner."""
        self.autopilot_urls = self.autopilots.start()
        if not self.lockstep:  # late setpoints re-sent from a thread of its own (bridge/sitl/keeper.py)
            self.keeper.start()
        self._start_world_and_nodes()

    def _start_world_and_nodes(self) -> None:
        s = self.sc.sitl
        self.ground = GroundStation(GroundTelemetryModel(s.ground_telemetry, self.n, self.dt, self.world.ground_telemetry),
                                    self.origin, self.now, port=s.ground_port)
        self.radio = RadioHub(RadioModel(s.radio, self.n, self.world.radio), self.now, port=s.radio_port)
        signing.sign_world_servers(self.signing_key, self.ground, self.radio)
        if self.out_dir is not None:
            # an external planner owns its autopilot link and writes that tlog itself (survnet plan --tlog)
            self.tlogs = [TlogWriter(self.out_dir / "tlogs" / f"uav{i}.tlog", self.epoch_us)
                          if i in self.hosted_ids else None for i in range(self.n)]
        for i in self.hosted_ids:
            self.nodes[i] = self.new_node(i)
        if self.external_ids:
            self.remote = RemotePlanners(self.external_ids, self.ground, self.radio, self._clock_ms,
                                         s.external_step_timeout_s, self.events)
            if self.announce is not None:
                self.announce({i: {"autopilot": self.autopilot_urls[i], "ground": self.ground.url,
                                   "radio": self.radio.url} for i in self.external_ids})
            # the fleet does not tick while we wait: the run starts as an all-hosted one would
            self.remote.wait_connected(self.external_ids, s.external_timeout_s,
                                       {i: config_digest(self.sc, i) for i in self.external_ids})
        self.prepare(list(self.hosted_ids), list(self.external_ids))
        # align the mission clock with the streams' phase (requested at the same tick by all)
        self.mission_t0_s = self.now()
        self._mission_t0_ap = {i: self.nodes[i].client.autopilot_now() for i in self.hosted_ids}

    def _client_config(self) -> ClientConfig:
        return ClientConfig.from_scenario(self.sc, self.origin)

    def connect_autopilot(self, i: int, timeout_s: float = 10.0) -> VehicleClient:
        """A client on UAV ``i``'s autopilot link (opened now; tlogged, signed where configured)."""
        tlog = self.gcs.tap(self.tlogs[i]) if self.gcs is not None else self.tlogs[i]  # gcs_out sees it all
        link = connect(self.autopilot_urls[i], codec.PLANNER_SYSID, codec.PLANNER_COMPID, self.now, timeout_s, tlog)
        signing.sign_planner_links(self.signing_key, link, None, None)
        return VehicleClient(link, self.now, self._client_config(), start_xy_m=self.start_xy[i])

    def new_node(self, i: int, rng: np.random.Generator | None = None) -> PlannerNode:
        """UAV ``i``'s planner with its three links (``rng``: its stream; default the run's)."""
        planner = build_planner(self.sc.planner, rng if rng is not None else self._planner_rngs[i])
        core = PlannerCore(i, planner, self.sc.sitl.tracking, self.geometry)
        return join_world(core, self.connect_autopilot(i), self.ground.url, self.radio.url, self.now, self.origin,
                          self.signing_key, NodeConfig(lockstep=self.lockstep))

    def _clock_ms(self) -> int:
        return int(round(self.now() * 1000.0))

    def _drive(self, tasks: list, ext: list[int], phase: str, tick: Callable[[], None],
               max_ticks: int = 10_000_000) -> None:
        """:func:`drive`, or with external planners :meth:`RemotePlanners.drive` (they do each round too)."""
        if ext and self.remote is not None:
            self.remote.drive(tasks, ext, phase, tick, max_ticks)
        else:
            drive(tasks, tick, max_ticks)

    def prepare(self, ids: list[int], ext: list[int] = ()) -> None:
        """Run the GCS sequence of these nodes (and external planners) concurrently, ticking the fleet."""
        for i in ids:
            self.nodes[i].client.send_heartbeat()
        last_hb = [self.now()]

        def tick() -> None:
            self.tick()
            if self.now() - last_hb[0] >= 1.0:
                last_hb[0] = self.now()
                for i in ids:
                    self.nodes[i].client.send_heartbeat()
            if not self.lockstep:  # judged as soon as measured: a wrong speed-up is refused before arming
                self._check_speedup(ids)

        self._drive([self.nodes[i].client.prepare() for i in ids], list(ext), "prepare", tick)
        self.tick(0.0)  # identify on the servers
        for i in ids:
            self.events.extend(f"UAV {i}: {note}" for note in self.nodes[i].client.notes)
            self.nodes[i].client.notes.clear()
        if not self.lockstep:
            wait_for_clock_rates([self.nodes[i].client for i in ids if i not in self.clock_rates], self.tick)
            self._check_speedup(ids)

    def _check_speedup(self, ids: list[int]) -> None:
        """External autopilots: judge each one's clock rate once measured (:func:`judge_clock_rate`:
        slower is an event, a clear mismatch raises VehicleError naming both rates)."""
        for i in ids:
            rate = None if i in self.clock_rates else self.nodes[i].client.clock_rate()
            if rate is not None:
                self.clock_rates[i] = rate
                warning = judge_clock_rate(i, rate, self.sc.sitl.speedup, self.nodes[i].client.declared_speedup)
                if warning:
                    self.events.append(warning)

    # -- mission -------------------------------------------------------------------------------
    def truth_xy(self) -> np.ndarray:
        """``(U, 2)`` UAV positions as their autopilots report them (float32 of the fleet state).

        External autopilots: their own telemetry, as last received (a lost UAV keeps its last fix).
        """
        truth = self.autopilots.truth_xy()
        if truth is not None:
            return truth
        for i, node in enumerate(self.nodes):
            if node is not None and np.all(np.isfinite(node.client.position_ned_m[:2])):
                self._last_xy[i] = node.client.position_ned_m[:2]
        return self._last_xy.copy()

    def live_nodes(self) -> list[int]:
        """UAVs whose planner is running (and commanding its vehicle)."""
        return [i for i in range(self.n) if self.is_live(i)]

    def paced_nodes(self) -> list[int]:
        """UAVs whose clocks pace a real-time step (an operation's: every one flown, bridge/sitl/operations.py)."""
        return self.live_nodes()

    def hearing(self) -> np.ndarray:
        """``(U,)`` UAVs that hear the ground and the radio and relay (an operation's: those on station)."""
        return self.alive

    def is_live(self, i: int) -> bool:
        """UAV ``i``'s planner is running; asked again inside a phase's loop, since serving one node
        (its guard, the setpoints re-sent between nodes) can find another lost."""
        return self.nodes[i] is not None and self.alive[i] and not self.released[i]

    def watchdog(self, t: int) -> None:
        """Mission faults seen on each hosted autopilot link, each an event, never a hang.

        * closed link or no message for ``sitl.telemetry_timeout_s`` (engine clock): the UAV is lost
          (its planner stops; it no longer relays in the metrics);
        * a mode other than the mission mode (GUIDED, OFFBOARD) set by anyone but us, or PX4 leaving
          OFFBOARD by itself (offboard loss, a failsafe): the planner stops commanding that UAV (it
          keeps relaying where its autopilot flies it).
        """
        self._t = t
        released = [i for i in np.flatnonzero(self.released & self.alive) if self.nodes[i] is not None]
        events = nodes_events(self._readiness, self.nodes, released + (live := self.live_nodes()), clients_only=True)
        for i in released:  # keep reading it: its position is still truth for the metrics
            try:
                self.nodes[i].client.pump(events[i])
            except LinkError:
                pass
        for i in live:
            client = self.nodes[i].client
            # telemetry_timeout_s of the vehicle's own clock: one measured slower than sitl.speedup
            # sends its messages that much more rarely on the engine clock
            limit = self.sc.sitl.telemetry_timeout_s / min(1.0, self.clock_rates.get(i, 1.0))
            why = None
            try:
                client.pump(events[i])
            except LinkError as exc:
                why = f"autopilot link closed ({exc})"
            if why is None and self.now() - client.last_rx_clock > limit:
                why = f"no telemetry for {self.now() - client.last_rx_clock:.1f} s (limit {limit:.3g} s)"
            if why is not None:
                self._lose(i, why)
            elif not client.in_mission_mode:
                self.events.append(f"step {t}: UAV {i} left {client.mode_label(FlightMode.MISSION)} "
                                   f"(now {client.state()}); "
                                   "its planner stops commanding it")
                self.released[i] = True

    def _lose(self, i: int, why: str) -> None:
        """UAV ``i`` is lost: an event, its planner stops, it no longer relays; its autopilot link
        stays open, so the vehicle is told to LAND/RTL if it answers again (:class:`LostUavs`)."""
        self.events.append(f"step {self._t}: UAV {i} lost: {why}")
        node = self.nodes[i]
        if node is not None:
            node.close(keep_autopilot=True)
            self.lost.add(i, self._t, node.client)
            self.nodes[i] = None
        self.alive[i] = False
        self.lost_why[i] = why

    def check_alive(self) -> None:
        """Raises :class:`NothingToFly` when every UAV is lost: a run with no relay left is over."""
        if self.n and not self.alive.any():
            why = "; ".join(f"UAV {i}: {w}" for i, w in sorted(self.lost_why.items()))
            raise NothingToFly(f"every UAV lost ({why or 'lost by a fault'})")

    def _guard(self, i: int, fn: Callable, *args):
        """``fn(*args)`` for node ``i``; a link failure makes UAV ``i`` lost instead of ending the run."""
        try:
            return fn(*args)
        except LinkError as exc:
            self._lose(i, f"link closed ({exc})")
            return None

    def _resend_due(self) -> None:
        """Real time: re-send every setpoint that is due, between one planner's work and the next (4
        decisions in a row were 0.56 wall s, more than PX4's offboard loss, 0.5 wall s at any factor)."""
        if self.lockstep:
            return
        for j in self.live_nodes():
            if self.is_live(j) and self.nodes[j].last_decision is not None:
                self._guard(j, self.nodes[j].service_setpoint, self.now())

    def _pump_and_resend(self, i: int, events: tuple | None = None) -> None:
        self.nodes[i].pump(events)
        if self.nodes[i].last_decision is not None:
            self.nodes[i].service_setpoint(self.now())

    def _decide(self, i: int, t: int, now_mission: float, events: tuple | None = None) -> None:
        client = self.nodes[i].client
        with client.link.corked():  # the setpoint and the heartbeat right after it: one write
            self.nodes[i].decide_phase(t, now_mission, self.now(), events)
            if (t % max(1, int(round(1.0 / self.dt)))) == 0:
                client.send_heartbeat()

    def step(self, t: int, ground) -> None:
        """Mission step ``t`` (see module doc), ground at step-t state; the fleet advances dt."""
        now_mission = t * self.dt
        self._t = t
        r = self.remote
        if r is not None:
            r.step = t
            for i in r.rejoining():  # a killed external planner came back: it resumes its flying vehicle
                self.prepare([], [i])
        truth = self.truth_xy()
        self.ground.service()
        self.ground.publish(t, now_mission, ground.position_m, ground.velocity_m_s, truth,
                            self.sc.uav.radio_range_m, self.hearing())
        live = self.live_nodes()
        ext: list[int] = []
        if r is not None and r.live:
            ext, t_ms = r.send(sorted(r.live), "view", t)
        events = nodes_events(self._readiness, self.nodes, live)
        for i in live:
            if not self.is_live(i):
                continue
            self._guard(i, self.nodes[i].view_phase, t, now_mission, events[i])
            self._resend_due()
        live = self.live_nodes()
        self.radio.wait_for(sorted(live + ext), int(round(now_mission * 1000)), self.sc.sitl.external_step_timeout_s)
        if ext:
            r.wait(ext, "view", t, t_ms)
        self.radio.relay(now_mission, truth, self.sc.uav.radio_range_m, self.hearing(),
                         (ground.position_m, self.sc.network.ground_link_range_m))
        if ext:
            ext, t_ms = r.send(sorted(r.live), "decide", t)
        events = nodes_events(self._readiness, self.nodes, live)
        for i in live:
            if not self.is_live(i):
                continue
            self._guard(i, self._decide, i, t, now_mission, events[i])
            self._resend_due()
        live = self.live_nodes()
        if ext:
            r.wait(ext, "decide", t, t_ms)  # their setpoints are on the autopilot links now
        # setpoints re-sent at the fastest rate any vehicle needs (PX4: at least 5 Hz)
        rates = [self.nodes[i].client.setpoint_rate_hz for i in live]
        if r is not None and r.live:  # planners elsewhere: their vehicles' firmware as configured
            rates += [BY_NAME[self.sc.sitl.firmwares(self.n)[i]].min_setpoint_rate_hz for i in r.live]
        period = 1.0 / max([self.sc.sitl.setpoint_rate_hz] + rates)
        chunks = max(1, int(round(self.dt / period)))
        if not self.lockstep:
            self._sleep_until_autopilots(t + 1)
            return
        for k in range(chunks):
            self.autopilots.advance(self.dt / chunks)
            if k < chunks - 1:
                if r is not None and r.live:
                    ext, t_ms = r.send(sorted(r.live), "resend", t)
                events = nodes_events(self._readiness, self.nodes, live := self.live_nodes())
                for i in live:
                    if self.is_live(i):
                        self._guard(i, self._pump_and_resend, i, events[i])
                if r is not None and ext:
                    r.wait(ext, "resend", t, t_ms)
        events = nodes_events(self._readiness, self.nodes, live := self.live_nodes(), clients_only=True)
        for i in live:
            if self.is_live(i):
                self._guard(i, self.nodes[i].client.pump, events[i])

    def land(self, lost_only: bool = False) -> None:
        """Land every reachable UAV (LAND mode, wait for disarm); best effort, each on its own.

        A UAV that cannot be landed (link gone, refused) is an event; the others still land. Lost
        UAVs get one more try too (:meth:`LostUavs.final_tasks`); ``lost_only``: only they
        (``sitl.land_at_end: false`` leaves the others flying).
        """
        live = [] if lost_only else [i for i in range(self.n) if self.nodes[i] is not None and self.alive[i]]
        ext = sorted(self.remote.live) if self.remote is not None and not lost_only else []

        def one(i: int):
            try:
                yield from self.nodes[i].client.land()
            except (VehicleError, LinkError) as exc:
                self.events.append(f"landing UAV {i}: {exc}")

        try:
            tasks = [one(i) for i in live] + self.lost.final_tasks()
            self._drive(tasks, ext, "land", lambda: self.tick(0.5), max_ticks=2000)
        except (VehicleError, LinkError, RuntimeError) as exc:
            self.events.append(f"landing: {exc}")

    def close(self) -> None:
        """Close every link, server, tlog, the fleet and launched SITLs (idempotent).

        External planners are told the mission ended.
        """
        if self.closed:
            return
        self.closed = True
        self.keeper.stop()
        if self.remote is not None:
            self.remote.end()
        for node in self.nodes:
            if node is not None:
                node.close()
        self.lost.close()
        for w in self.tlogs:
            if w is not None:
                w.close()
        for s in (self.ground, self.radio):
            if s is not None:
                s.close()
        if self.gcs is not None:
            self.gcs.close()
        self.events.extend(self.autopilots.close())

    def codec_seconds(self) -> float:
        """Wall seconds spent encoding and decoding MAVLink on every open link so far."""
        return sum(node.client.link.codec_s + node.ground.codec_s + node.radio.codec_s
                   for node in self.nodes if node is not None) + (self.ground.codec_s if self.ground is not None else 0.0)


class SitlEngine(SitlContract):
    """The sitl engine as the step loop sees it (:class:`bridge.run.loop.Engine`): a :class:`SitlRun`.

    Resumable by replay in lockstep only (the engine is the mocks' only clock); external autopilots
    and planners fly in real time or elsewhere: not resumable (:mod:`bridge.run.checkpoint`).
    """

    run_class = SitlRun  # an operation's: bridge/sitl/operations.py

    def __init__(self, scenario, streams: RunStreams, hooks: RunHooks = NO_HOOKS, faults: Faults | None = None) -> None:
        self.sc = scenario
        self.run = self.run_class(scenario, hooks.out_dir, faults, hooks.announce, streams)
        self._alive: list[np.ndarray] = []
        self._codec_s = 0.0
        s = scenario.sitl
        self.resume_mode = None if (s.external or s.external_planners) else "replay"

    def start(self) -> None:
        """Start the autopilots, the ground station and the radio; prepare every planner (in real
        time the step loop's kernels first: :func:`~bridge.sitl.pacing.load_step_kernels`)."""
        if not self.run.lockstep:
            load_step_kernels(self.sc)
        self.run.start()

    def step(self, t: int, ground) -> np.ndarray:
        """Faults, watchdog, mission step ``t``; ``(U,)`` the active speed genes (0 where none)."""
        run = self.run
        if run.gcs is not None:  # the ground team as ADSB_VEHICLE for a ground station (sitl.gcs_out)
            run.gcs.ground(ground.position_m, ground.velocity_m_s)
        apply_faults(run, t)
        run.watchdog(t)
        run.lost.service(t)
        run.check_alive()
        run.step(t, ground)
        run.check_alive()  # a link that closed during the step
        genes = np.zeros(run.n)
        for i in run.live_nodes():
            d = run.nodes[i].last_decision
            if d is not None and d.genes.size:
                genes[i] = d.genes[0]
        if run.remote is not None:  # external planners report their speed gene with each decision
            for i in run.remote.live:
                if i in run.remote.genes:
                    genes[i] = run.remote.genes[i]
        self._alive.append(run.alive.copy())
        return genes

    def truth_xy(self) -> np.ndarray:
        """``(U, 2)`` positions as the autopilots report them."""
        return self.run.truth_xy()

    def relays(self) -> np.ndarray:
        """UAVs not lost."""
        return self.run.alive.copy()

    def finish(self) -> None:
        """Land every UAV (``sitl.land_at_end``; lost ones that can be reached always)."""
        self.run.land(lost_only=not self.sc.sitl.land_at_end)

    def abort(self) -> None:
        """Land every reachable UAV."""
        self.run.land()

    def close(self) -> None:
        """Close links, servers, tlogs, the fleet and launched SITLs (idempotent)."""
        if not self.run.closed:
            self._codec_s = self.run.codec_seconds()
        self.run.close()


def run_sitl(scenario, hooks: RunHooks = NO_HOOKS, steps: int | None = None, faults: Faults | None = None):
    """Run ``scenario`` through the sitl engine and the one step loop (:func:`bridge.run.loop.run_loop`).

    Args:
        hooks: :class:`~bridge.run.loop.RunHooks`; ``out_dir``: tlogs go to ``out_dir/tlogs``,
            launched SITLs to ``out_dir/ardupilot`` and ``out_dir/px4``; ``announce``: with ``sitl.external_planners``,
            gets the URLs each outside planner must be given; checkpoints resume by replay.
        faults: injected faults (tests).

    Raises:
        ExternalPlannerError: external planners did not connect in time, or run another scenario.

    Returns:
        RunResult; ``partial`` on KeyboardInterrupt/SIGTERM or a failure (UAVs landed, logs flushed).
    """
    streams = spawn_streams(scenario.seed, fleet_size(scenario))
    return run_loop(scenario, SitlEngine(scenario, streams, hooks, faults), streams, steps, hooks)
