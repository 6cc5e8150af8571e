"""The operation flown over MAVLink (issue 22): batteries, relief from a base, losses and wind, in sitl.

Flown when the scenario sets ``uav.endurance_min``, ``uav.spares``, ``faults.uav_loss`` or a wind
(:func:`bridge.models.operations.flies_operation`, :func:`~bridge.models.operations.has_wind`), by
:class:`OperationEngine` (chosen in :mod:`bridge.engines`). The plain sitl run
(:class:`~bridge.sitl.engine.SitlRun`) does the MAVLink; this module adds what an operation does:

* **Fleet**: ``n_uavs`` vehicles at their start corners, flown up at start-up as ever, plus
  ``uav.spares`` at ``uav.base_m`` (their homes there), brought to ready-to-arm and left on the
  ground (:attr:`~bridge.sitl.vehicle.mission.Mission.stand_by`).
* **Relief**: each UAV's :func:`bridge.models.relief.step` (the one decision code, as in process)
  from what that UAV knows: its battery from its own autopilot's BATTERY_STATUS against the pack
  it is configured with, its position and height from its own telemetry, whether it stands
  disarmed on the ground, and the relief messages it heard (:class:`~bridge.models.relief_fleet.ReliefRadio`:
  the UAVs' telemetry radios, field-wide, ``sitl.radio`` latency and loss; modelled in the engine,
  not carried as MAVLink). No scheduler: the engine only does what each UAV's machine says.
* **Handover, vehicle side** (:mod:`bridge.sitl.vehicle.mission`): home is flown on velocity setpoints
  in the mission mode at the machine's ``cruise_m_s`` (GUIDED on ArduPilot, OFFBOARD on PX4), then
  the firmware's LAND, awaited to the disarm after touchdown. Not RTL: RTL flies to the vehicle's
  home, which for the first UAVs is where they armed (their start corners, not the base), climbs to
  RTL_ALT and cruises at WPNAV_SPEED, none of which the reserve estimate assumes. On the ground:
  the turnaround on the vehicle clock (the mission step, paced by the vehicles), then
  MAV_CMD_BATTERY_RESET (the swap, as a ground crew tells the battery monitor); called out: the
  profile's way up (GUIDED, arm, NAV_TAKEOFF; PX4: arm, takeoff, OFFBOARD), then velocity setpoints
  to the station; there a fresh planner takes over (:meth:`~bridge.sitl.node.PlannerNode.take_over`).
* **Planned**: only UAVs on station (ON_STATION or HANDING_OVER, airborne, nothing of the
  operation's under way on them, not released or lost) are planned, hear the ground and the radio,
  broadcast and relay (:meth:`OperationRun.hearing`); the others are still read every step.
* **The autopilot's own failsafe** (battery RTL/LAND, anyone's mode change): the UAV is released
  (the engine's watchdog says so), counted as flying home, followed until it disarms; landed at
  the base it goes on as any UAV home (turnaround), landed elsewhere it is lost to the operation.
* **Losses**: ``faults.uav_loss`` (the in-process draw, :func:`~bridge.models.relief_fleet.draw_losses`):
  the UAV's motors are stopped (forced disarm, COMPONENT_ARM_DISARM 0 / 21196) and it falls silent
  for good. A battery the autopilot reports empty in the air is lost the same way.
* **Wind**: ``world.wind_*`` set on the autopilots as ArduPilot SITL's SIM_WIND_SPD/SIM_WIND_DIR
  (:func:`bridge.sitl.autopilots.operation_params`); the UAVs' home estimate takes the forecast.

Metrics and ``summary.json`` ``operations`` as in process (:mod:`bridge.run.metrics`,
:func:`~bridge.models.relief_fleet.operation_summary`). Randomness: the in-process operation's
streams (:func:`~bridge.models.relief_fleet.operation_rngs`).
"""

from __future__ import annotations

from typing import Iterator

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.models import energy
from bridge.models import operations as ops
from bridge.models import relief as rl
from bridge.models import relief_fleet as rf
from bridge.models.wind import FleetWind
from bridge.run.core import PlannerCore, build_planner
from bridge.run.result import fleet_battery_pct
from bridge.sitl.engine import SitlEngine, SitlRun
from bridge.sitl.mavlink.link import LinkError
from bridge.sitl.vehicle.client import advance_task
from bridge.sitl.vehicle.errors import VehicleError
from bridge.sitl.vehicle.firmware import FlightMode
from mock_autopilot.energy import MAX_VOLTAGE_V
from mock_autopilot.params import ParamStore

#: ArduCopter's LAND below LAND_ALT_LOW (10 m) descends at LAND_SPEED, 0.5 m/s: what the home
#: estimate takes for the descent (the in-process engine descends at the machine's 1.5 m/s)
LAND_DESCENT_M_S = 0.5
#: COMPONENT_ARM_DISARM param2 that disarms in flight (ArduPilot and PX4 alike): a loss's motors stop
FORCE_DISARM = 21196.0


class _Served:
    """The run's autopilots, with the operation's vehicles served at every advance of the clock
    (lockstep: the step's setpoint periods, start-up and landing ticks)."""

    def __init__(self, source, serve) -> None:
        self.source, self._serve = source, serve
        self.lockstep = source.lockstep

    def start(self) -> list[str]:
        return self.source.start()

    def now(self) -> float:
        return self.source.now()

    def advance(self, seconds: float) -> None:
        self.source.advance(seconds)
        self._serve()

    def truth_xy(self):
        return self.source.truth_xy()

    def kill(self, uav: int) -> None:
        self.source.kill(uav)

    def close(self) -> list[str]:
        return self.source.close()


class OperationRun(SitlRun):
    """A :class:`~bridge.sitl.engine.SitlRun` that flies an operation (module doc)."""

    def __init__(self, scenario, *args, **kwargs) -> None:
        super().__init__(scenario, *args, **kwargs)
        sc = self.sc
        n = sc.uav.n_uavs
        self.p = rf.relief_params(sc, descend_m_s=LAND_DESCENT_M_S)
        # spares alone (no endurance: an unlimited pack that never calls) still replace a UAV lost on station
        self.relief_on = sc.uav.endurance_min is not None or sc.uav.spares > 0
        self.state = rl.initial_state(n, sc.uav.spares)
        self.loss_rng, radio_rng = rf.operation_rngs(sc.seed)
        self.relief_radio = rf.ReliefRadio(sc, self.n, radio_rng)
        self.inbox: list[list[rl.ReliefMsg]] = [[] for _ in range(self.n)]
        self.loss_steps = list(sc.faults.loss_steps)
        self.flying = np.arange(self.n) < n      # up, climbed, flown by survnet (planner or transit)
        self.on_ground = ~self.flying            # disarmed at the base (a spare, or home and landed)
        self.tasks: dict[int, list[tuple[str, Iterator[None]]]] = {}  # vehicle-side steps under way
        self.handovers, self.landing_pct, self.lost_reasons = 0, [], []
        self.op_events: list[str] = []           # the handovers, as they happened (not faults)
        self.banked_wh = np.zeros(self.n)        # energy of the packs swapped out
        # each pack's lowest charge reported since it was fitted (mAh): what it landed with, also
        # where the autopilot refills the pack on disarm before survnet reads it (PX4 SITL)
        self.low_mah = np.full(self.n, np.inf)
        self.forced_home = np.zeros(self.n, dtype=bool)  # its autopilot took it off station (a failsafe)
        self.goto = np.full((self.n, 2), np.nan)
        self._planned = self.flying.copy()
        self._last_hb = np.full(self.n, -1e9)
        self._ending = False
        p = ParamStore({"SYSID_THISMAV": 1}).as_dict()
        self.forecast = (FleetWind(sc.world.wind_m_s, sc.world.wind_dir_deg, self.n,
                                   (int(p["SIM_WIND_T"]), float(p["SIM_WIND_T_ALT"]), float(p["SIM_WIND_T_COEF"])))
                         if ops.has_wind(sc) else None)
        self.autopilots = _Served(self.autopilots, self._serve)

    # -- what the plain run asks ---------------------------------------------------------------
    def new_node(self, i: int, rng=None):
        """UAV ``i``'s node; a spare's client stops its start-up on the ground, ready to arm."""
        node = super().new_node(i, rng)
        node.client.stand_by = i >= self.sc.uav.n_uavs and not self._planned[i]
        return node

    def is_live(self, i: int) -> bool:
        """Planned now: on station, airborne, nothing of the operation's under way (module doc)."""
        return super().is_live(i) and bool(self._planned[i])

    def hearing(self) -> np.ndarray:
        """The UAVs on station (the others are no relays and hear nothing they plan with)."""
        return self.alive & self._planned

    def paced_nodes(self) -> list[int]:
        """Every UAV with a node: a real-time step lasts dt on the clocks of all the vehicles flown."""
        return [i for i in range(self.n) if self.nodes[i] is not None and self.alive[i]]

    def _pump_live(self) -> None:
        super()._pump_live()
        self._serve()

    def land(self, lost_only: bool = False) -> None:
        """The operation's own steps end first (no spare takes off while the fleet lands)."""
        self._ending = True
        self.tasks.clear()
        super().land(lost_only)

    # -- what the operation adds ----------------------------------------------------------------
    def planned(self) -> np.ndarray:
        """``(U,)`` the UAVs on station (relays)."""
        return self.alive & self._planned & ~self.released

    def phases(self) -> np.ndarray:
        """``(U,)`` each UAV's relief phase, -1 once lost."""
        return np.where(self.alive, self.state.phase, rf.LOST).astype(np.int64)

    def battery_pct(self) -> np.ndarray:
        """``(U,)`` each UAV's battery left (%) by its autopilot's BATTERY_STATUS against its pack;
        nan once lost (no link) or with an unlimited pack."""
        cap = self.p.capacity_mah
        consumed, known = np.zeros(self.n), self.alive.copy()
        for i in range(self.n):
            c = self._client(i)
            known[i] &= c is not None
            if c is not None and np.isfinite(cap):
                consumed[i] = cap - c.remaining_mah(cap)
        return fleet_battery_pct(consumed, cap, ~known)

    def summary(self) -> dict:
        """summary.json ``operations``."""
        return rf.operation_summary(self.sc, self.p, self.handovers, ~self.alive, self.energy_wh(), self.landing_pct,
                                 self.lost_reasons)

    def energy_wh(self) -> float:
        """Energy the fleet's autopilots counted, packs swapped out included (Wh)."""
        return float(self.banked_wh.sum() + sum(self._pack_wh(i) for i in range(self.n) if self.nodes[i] is not None))

    def _pack_wh(self, i: int) -> float:
        """What UAV ``i``'s pack gave since it was fitted (Wh): its autopilot's count (ArduPilot), or
        where the autopilot counts none (PX4 SITL), the mAh its lowest charge says at the modelled
        pack's voltage (:data:`mock_autopilot.energy.MAX_VOLTAGE_V`, an estimate)."""
        c = self._client(i)
        if c.battery_consumed_wh is not None:
            return c.battery_consumed_wh
        low = min(self.low_mah[i], c.remaining_mah(self.p.capacity_mah))
        return 0.0 if not np.isfinite(low) else max(self.p.capacity_mah - low, 0.0) * MAX_VOLTAGE_V / 1000.0

    def step(self, t: int, ground) -> None:
        """Losses, each UAV's relief decision, its vehicle-side steps, then the planned UAVs' step."""
        self._t = t
        now = t * self.dt
        self._serve()
        self._losses(t)
        self._follow_released(now)
        if self.relief_on and not self._ending:
            self._relieve(now)
        self._update_planned()
        super().step(t, ground)

    def _update_planned(self) -> None:
        ph = self.state.phase
        on = (ph == rl.Phase.ON_STATION) | (ph == rl.Phase.HANDING_OVER)
        idle = np.array([not self.tasks.get(i) for i in range(self.n)])
        self._planned = on & self.flying & idle & self.alive & ~self.released

    def _client(self, i: int):
        node = self.nodes[i]
        return None if node is None else node.client

    def _known(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(U,)`` remaining mAh, ``(U, 2)`` positions, ``(U,)`` heights, each from its own autopilot."""
        rem = np.full(self.n, self.p.capacity_mah)
        xy = self.truth_xy().astype(np.float64)
        alt = np.zeros(self.n)
        for i in range(self.n):
            c = self._client(i)
            if c is None:
                continue
            # the reading's own error taken off (PX4: a whole percent, behind its volts' 1 s filter)
            rem[i] = c.remaining_mah(self.p.capacity_mah) - self.p.capacity_mah * c.profile.battery_margin_pct / 100.0
            if c.has_position:
                xy[i] = c.position_ned_m[:2]
                alt[i] = max(c.altitude_m, 0.0)
        return rem, xy, alt

    def _relieve(self, now: float) -> None:
        """Each UAV's relief machine on its own knowledge; its decisions begun; messages on the relief radio."""
        rem, xy, alt = self._known()
        live = self.alive.copy()
        wind = None if self.forecast is None else self.forecast.at(alt)[:, :2]
        obs = rl.Observation(t_s=now, remaining_mah=rem, xy_m=xy, alt_m=alt, landed=self.on_ground.copy(),
                             heard=self.inbox, wind_xy_m_s=wind, forced_home=self.forced_home.copy())
        before = self.state.phase.copy()
        self.state, d = rl.step(self.state, obs, self.p, self.dt)
        self.forced_home[:] = False   # said once: the machine is home-bound from here
        for i in np.flatnonzero(d.swap & live):
            self._queue(i, "swap", self._swap(i))
        for i in np.flatnonzero(d.takeoff & live & self.on_ground):
            self.on_ground[i] = False
            self._queue(i, "fly out", self._client(i).fly_out())
        for i in np.flatnonzero(d.land & live & self.flying):
            if not any(kind == "land" for kind, _ in self.tasks.get(i, [])):
                self.flying[i] = False
                self._queue(i, "land", self._client(i).land())
        arrived = (before == rl.Phase.TRANSIT_OUT) & (d.phase == rl.Phase.ON_STATION) & live
        self.handovers += int(arrived.sum())
        for i in np.flatnonzero(arrived):
            core = PlannerCore(int(i), build_planner(self.sc.planner, self._planner_rngs[i]), self.sc.sitl.tracking,
                               self.geometry)
            self.nodes[i].take_over(core)
            self.op_events.append(f"step {self._t}: UAV {i} on station in place of UAV {int(self.state.relieving[i])}")
        self.goto = d.goto_xy_m
        self._transit(xy, now)
        self.inbox = self.relief_radio.exchange(now, d.say, xy, live)

    def _transit(self, xy: np.ndarray, now: float) -> None:
        """Velocity setpoints of the UAVs flying home or out (the machine's target, ``cruise_m_s``)."""
        for i in np.flatnonzero(self.alive & self.flying & ~self.released):
            if self.tasks.get(i) or not np.all(np.isfinite(self.goto[i])):
                continue
            v = rf.transit_velocity_m_s(self.goto[i], xy[i], self.p, self.dt)
            self._guard(int(i), self._client(i).send_setpoint, np.array([v[0], v[1], 0.0]), self.now())

    def _swap(self, i: int) -> Iterator[None]:
        c = self._client(i)
        self.banked_wh[i] += self._pack_wh(i)
        yield from c.swap_battery()
        self.low_mah[i] = np.inf  # the fresh pack's readings from here on

    def _queue(self, i: int, kind: str, task: Iterator[None]) -> None:
        self.tasks.setdefault(int(i), []).append((kind, task))

    def _done(self, i: int, kind: str) -> None:
        """A vehicle-side step finished: what the operation knows of UAV ``i`` follows."""
        c = self._client(i)
        if kind == "fly out":
            self.flying[i] = True
        elif kind == "land":
            self.on_ground[i] = True
            landed = min(self.low_mah[i], c.remaining_mah(self.p.capacity_mah))
            self.landing_pct.append(float(energy.remaining_pct(self.p.capacity_mah - landed, self.p.capacity_mah)))

    def _serve(self) -> None:
        """Every UAV not planned now: its links read, its operation steps advanced, its setpoints
        re-sent, a GCS heartbeat each second; a closed link or a silent autopilot loses it."""
        if self._ending:
            return
        now = self.now()
        for i in range(self.n):
            node = self.nodes[i]
            if node is None or not self.alive[i] or self.is_live(i):
                continue
            try:
                node.pump()
                node.discard_heard()
                self.low_mah[i] = min(self.low_mah[i], node.client.remaining_mah(self.p.capacity_mah))
                self._advance(i)
                if self.nodes[i] is None:
                    continue
                c = node.client
                c.service_setpoint(now)
                if now - self._last_hb[i] >= 1.0:
                    self._last_hb[i] = now
                    c.send_heartbeat()
                if now - c.last_rx_clock > self.sc.sitl.telemetry_timeout_s:
                    self._lose(i, f"no telemetry for {now - c.last_rx_clock:.1f} s")
            except LinkError as exc:
                self._lose(i, f"autopilot link closed ({exc})")

    def _advance(self, i: int) -> None:
        queue = self.tasks.get(i)
        if not queue:
            return
        kind, task = queue[0]
        try:
            going = advance_task(task)
        except (VehicleError, LinkError) as exc:
            self.tasks.pop(i, None)
            self.events.append(f"step {self._t}: UAV {i}: {kind} failed: {exc}")
            self._gone(i, f"UAV {i}: {kind} failed at step {self._t}")
            return
        if not going:
            queue.pop(0)
            self._done(i, kind)

    def _follow_released(self, now: float) -> None:
        """UAVs whose autopilot took over (a failsafe RTL/LAND, another hand): counted as flying
        home; once disarmed, at the base they go on as any UAV home, elsewhere they are lost."""
        for i in np.flatnonzero(self.alive):
            c = self._client(i)
            if c is None:
                continue
            mine = self.flying[i] and not self.tasks.get(i) and not self._planned[i]
            if mine and not c.in_mission_mode and not self.released[i]:
                self.events.append(f"step {self._t}: UAV {i} left {c.mode_label(FlightMode.MISSION)} "
                                   f"(now {c.state()}); followed home")
                self.released[i] = True
            if not self.released[i]:
                continue
            if self.flying[i]:
                self.flying[i] = False
                c.stop_setpoints()
                if self.relief_on:   # its own machine goes home, calling for its station
                    self.forced_home[i] = True
                else:
                    self.state.phase[i], self.state.since_s[i] = rl.Phase.TRANSIT_HOME, now
                    self.state.target_xy_m[i] = self.p.base_xy_m
            if not c.armed:
                self.released[i] = False
                self._done(i, "land")
                base = np.asarray(self.p.base_xy_m)
                if np.hypot(*(c.position_ned_m[:2] - base)) > self.p.arrive_m:
                    self._gone(i, f"UAV {i}: landed by its autopilot away from the base at step {self._t}")

    def _losses(self, t: int) -> None:
        airborne = ~self.on_ground & self.alive
        for i in rf.draw_losses(t, self.loss_steps, self.sc.faults.loss_rate_per_uav_h, airborne, ~self.alive,
                             self.loss_rng, self.dt):
            self._gone(i, f"UAV {i} at step {t}")
        for i in np.flatnonzero(airborne & self.alive):
            c = self._client(i)
            if c is not None and c.remaining_mah(self.p.capacity_mah) <= 0.0 and self.relief_on:
                self._gone(int(i), f"UAV {i}: battery empty in the air")

    def _gone(self, i: int, why: str) -> None:
        """UAV ``i`` lost for good: its motors stopped (forced disarm), silent, no relay."""
        node = self.nodes[i]
        if node is not None:
            self.banked_wh[i] += self._pack_wh(i)
            try:
                node.client.send_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE_DISARM)
            except LinkError:
                pass
            node.close()
            self.nodes[i] = None
        self.tasks.pop(i, None)
        self.events.append(f"step {self._t}: {why}: lost (motors stopped)")
        self.lost_reasons.append(why)
        self.alive[i] = False
        self.lost_why[i] = why


class OperationEngine(SitlEngine):
    """The sitl engine flying an operation: an :class:`OperationRun`, its relays, phases and summary."""

    run_class = OperationRun

    def relays(self) -> np.ndarray:
        """The UAVs on station."""
        return self.run.planned()

    def fleet_phases(self) -> np.ndarray | None:
        """``(U,)`` each UAV's relief phase (-1: lost) when an operation is flown (not for wind alone)."""
        return self.run.phases() if ops.flies_operation(self.sc) else None

    def fleet_battery_pct(self) -> np.ndarray | None:
        """``(U,)`` each UAV's battery left (%, BATTERY_STATUS; nan: not known) when an operation is flown."""
        return self.run.battery_pct() if ops.flies_operation(self.sc) else None

    def extra(self, steps_done: int) -> dict:
        """The ``sitl`` block (with ``operation_events``: each handover), and ``operations`` when an
        operation is flown."""
        out = super().extra(steps_done)
        out["operation_events"] = list(self.run.op_events)
        if ops.flies_operation(self.sc):
            out["operations"] = self.run.summary()
        return out

    def summary_block(self, extra: dict) -> dict:
        """``sitl`` as ever, ``operations`` beside it at the top of summary.json (as in process)."""
        block = super().summary_block({k: v for k, v in extra.items() if k != "operations"})
        if "operations" in extra:
            block["operations"] = extra["operations"]
        return block
