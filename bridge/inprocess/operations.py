"""The operation flown in process (issue 22): energy, relief from a base, losses and wind.

Flown when the scenario sets ``uav.endurance_min``, ``uav.spares`` or ``faults.uav_loss``, or a
wind (:func:`bridge.models.operations.flies_operation`, :func:`~bridge.models.operations.has_wind`);
otherwise the engine takes its old path and no number changes.

* **Fleet**: ``n_uavs`` on station at their start corners plus ``uav.spares`` on the ground at
  ``uav.base_m``, UAV ids ``n_uavs..`` (one planner stream each, from the same spawn).
* **Energy**: every UAV's current from its motion (:mod:`bridge.models.energy`, the mock's physics;
  the multicopter's velocity and acceleration from its dynamics, the kinematic UAV's commanded
  velocity in steady flight), on the airspeed when there is wind; a pack of
  :func:`bridge.models.relief.capacity_for_endurance_mah`; disarmed on the ground it draws nothing.
* **Relief**: :func:`bridge.models.relief.step` decides for every UAV from its own battery,
  position, landed state, wind estimate and the relief messages it heard. The messages go over a
  :class:`~bridge.models.radio.RadioModel` of their own (``sitl.radio`` latency and loss, its own
  stream) with the reach of the UAVs' telemetry radios to the base: the whole field (a call must
  reach a spare waiting at the base; the relay radio's R would not). No scheduler: the engine
  only moves the UAVs as their own machines say (climb, cruise to the target, descend over the
  base) and refills a battery on ``swap``.
* **Planners**: only UAVs on station (ON_STATION or HANDING_OVER, airborne, climbed, not lost) are
  planned, broadcast and relay; the others are silent on the planners' radio. A UAV that reaches
  its station gets a *fresh* planner instance built on that UAV's own stream (which goes on where
  it was): it takes over from what it hears from then on, like a spare that never flew; an old
  instance would carry tracks, pictures and a GA population from an earlier sortie at another
  place and time.
* **Losses**: ``faults.uav_loss`` steps (one airborne UAV each, drawn from the loss stream) or a
  rate per UAV-hour (each airborne UAV each step); a lost UAV's motors stop, it falls silent and
  relays nothing, the others re-plan without it. A UAV whose battery empties in the air is lost too.
* **Wind** (multicopter): the mock's wind (:class:`bridge.models.wind.FleetWind`) pushes each UAV at
  the mock's 10 Hz tick and caps its airspeed, so flown and commanded velocity differ; energy is on
  the airspeed for both mobilities (the kinematic UAV flies its command exactly). With
  ``world.wind_turb_m_s`` the multicopters feel SITL's gusts too (energy: the steady wind).

Randomness: ``SeedSequence(seed, spawn_key=(5,))`` spawns (losses, relief radio), and with gusts
``SeedSequence(seed, spawn_key=(6,))`` one stream per UAV (:func:`bridge.models.wind.gust_rngs`);
nothing else's draws change. The settings, the relief radio, the transit flight and the summary are
:mod:`bridge.models.relief_fleet`'s, shared with the sitl engine.
"""

from __future__ import annotations

import numpy as np

from bridge.models import energy
from bridge.models import operations as ops
from bridge.models import relief as rl
from bridge.models.relief_fleet import (
    LOST,
    ReliefRadio,
    draw_losses,
    operation_rngs,
    operation_summary,
    relief_params,
    transit_velocity_m_s,
)
from bridge.models.wind import FleetWind
from bridge.models.wire import f32
from bridge.run.loop import NothingToFly
from mock_autopilot import dynamics
from mock_autopilot.energy import MAX_VOLTAGE_V
from mock_autopilot.params import ParamStore

#: a landed UAV: this close to the ground (m)
_GROUND_M = 0.05
#: the relief phases as plain ints (read at every step; an enum member is a slow lookup)
_ON_STATION, _HANDING_OVER, _TRANSIT_OUT = int(rl.Phase.ON_STATION), int(rl.Phase.HANDING_OVER), int(rl.Phase.TRANSIT_OUT)


def mock_wind_profile() -> tuple[int, float, float]:
    """The bundled mock's wind height profile (SIM_WIND_T, SIM_WIND_T_ALT m, SIM_WIND_T_COEF), as its defaults."""
    p = ParamStore({"SYSID_THISMAV": 1}).as_dict()
    return int(p["SIM_WIND_T"]), float(p["SIM_WIND_T_ALT"]), float(p["SIM_WIND_T_COEF"])


class Operation:
    """The fleet's operation state, stepped by the in-process engine (module doc).

    Args:
        scenario: the run's scenario (``n_uavs`` on station, ``uav.spares`` at the base).
        vehicles: the engine's vehicles (``OperationKinematic`` or ``OperationMulticopters``).
        observation: the engine's observation model (``decide(..., active)``, ``fresh_planner``).
        planner_rngs: each UAV's planner stream.
    """

    def __init__(self, scenario, vehicles, observation, planner_rngs) -> None:
        sc = self.sc = scenario
        n, k = sc.uav.n_uavs, sc.uav.spares
        self.n = u = n + k
        self.vehicles, self.observation, self.planner_rngs = vehicles, observation, planner_rngs
        self.p = relief_params(sc)
        # spares alone (no endurance: an unlimited pack that never calls) still replace a UAV lost on station
        self.relief_on = sc.uav.endurance_min is not None or sc.uav.spares > 0
        self.state = rl.initial_state(n, k)
        self.consumed_mah = np.zeros(u)
        self.airborne = np.arange(u) < n
        self.climbing = np.zeros(u, dtype=bool)
        self.landing = np.zeros(u, dtype=bool)
        self.lost = np.zeros(u, dtype=bool)
        self.loss_rng, radio_rng = operation_rngs(sc.seed)
        self.radio = ReliefRadio(sc, u, radio_rng)
        self.inbox: list[list[rl.ReliefMsg]] = [[] for _ in range(u)]
        w = sc.world   # the gusts' streams: bridge.models.wind.gust_rngs, from the run's seed
        self.wind = (FleetWind(w.wind_m_s, w.wind_dir_deg, u, mock_wind_profile(), w.wind_turb_m_s, sc.seed)
                     if ops.has_wind(sc) else None)
        self.loss_steps = list(sc.faults.loss_steps)
        self.handovers = 0
        self.energy_wh = 0.0
        self.landing_pct: list[float] = []
        self.lost_reasons: list[str] = []

    # -- what the loop and the metrics read --------------------------------------------------------

    def planned(self) -> np.ndarray:
        """``(U,)`` UAVs on station (planned, broadcasting, relaying)."""
        ph = self.state.phase
        on = (ph == _ON_STATION) | (ph == _HANDING_OVER)
        return on & self.airborne & ~self.climbing & ~self.lost

    def phases(self) -> np.ndarray:
        """``(U,)`` each UAV's relief phase (:class:`bridge.models.relief.Phase`), -1 once lost."""
        return np.where(self.lost, LOST, self.state.phase).astype(np.int64)

    def summary(self) -> dict:
        """summary.json ``operations``."""
        return operation_summary(self.sc, self.p, self.handovers, self.lost, self.energy_wh, self.landing_pct,
                                 self.lost_reasons)

    # -- one step ----------------------------------------------------------------------------------

    def step(self, t: int, ground, own_xy: np.ndarray, own_vel: np.ndarray) -> np.ndarray:
        """Losses, relief decisions, planners for the UAVs on station, fly ``dt``, spend energy;
        ``(U,)`` speed genes (0 for the UAVs not planned)."""
        dt, now = self.sc.dt_s, t * self.sc.dt_s
        self._losses(t, dt)
        if self.lost.all():
            raise NothingToFly(f"every UAV lost ({'; '.join(self.lost_reasons)})")
        wind_now = self._wind_at()
        goto = np.full((self.n, 2), np.nan)
        if self.relief_on:
            goto = self._relieve(now, own_xy, wind_now, dt)
        active = self.planned()
        decisions = self.observation.decide(t, ground, own_xy, own_vel, active)
        command = self._commands(decisions, active, goto, own_xy, dt)
        self.vehicles.fly_ned(command, self.lost, self.wind, self.airborne, dt)
        self._spend(command, dt)
        return np.array([d.genes[0] if a and d.genes.size else 0.0 for d, a in zip(decisions, active.tolist())])

    def _height(self) -> np.ndarray:
        return self.vehicles.height_m()

    def _wind_at(self) -> np.ndarray | None:
        return None if self.wind is None else self.wind.at(self._height())

    def _losses(self, t: int, dt: float) -> None:
        down = draw_losses(t, self.loss_steps, self.sc.faults.loss_rate_per_uav_h, self.airborne, self.lost,
                           self.loss_rng, dt)
        for i in down:
            self._lose(i, f"UAV {i} at step {t}")

    def _lose(self, i: int, why: str) -> None:
        self.lost[i] = True
        self.lost_reasons.append(why)

    def _relieve(self, now: float, own_xy: np.ndarray, wind_now, dt: float) -> np.ndarray:
        """Each UAV's relief machine on its own knowledge; messages onto the relief radio."""
        obs = rl.Observation(t_s=now, remaining_mah=self.p.capacity_mah - self.consumed_mah,
                             xy_m=np.asarray(own_xy, dtype=np.float64), alt_m=self._height(),
                             landed=~self.airborne, heard=self.inbox,
                             wind_xy_m_s=None if wind_now is None else wind_now[:, :2])
        before = self.state.phase.copy()
        self.state, d = rl.step(self.state, obs, self.p, dt)
        live = ~self.lost
        if (d.swap | d.takeoff | d.land).any():  # (most steps none of them)
            self.consumed_mah[d.swap & live] = 0.0
            up = d.takeoff & live & ~self.airborne
            self.airborne |= up
            self.climbing |= up
            self.landing |= d.land & live & self.airborne
        if (before != d.phase).any():
            arrived = (before == _TRANSIT_OUT) & (d.phase == _ON_STATION) & live
            self.handovers += int(arrived.sum())
            for i in arrived.nonzero()[0]:
                self.observation.fresh_planner(int(i), self.planner_rngs[i])
        self.inbox = self.radio.exchange(now, d.say, own_xy, live)
        return d.goto_xy_m

    def _commands(self, decisions, active, goto, own_xy, dt) -> np.ndarray:
        """``(U, 3)`` NED velocity: the planners' for the UAVs on station, the machine's for the others."""
        p = self.p
        cmd = np.zeros((self.n, 3))
        on = active.nonzero()[0]
        if on.size:  # the planners' velocities in one array (a non-finite one flies as 0)
            v = np.array([np.asarray(decisions[i].velocity_xy_m_s, dtype=np.float64).reshape(2) for i in on])
            cmd[on, :2] = np.where(np.isfinite(v), v, 0.0)
        flown = (~active & self.airborne & ~self.lost).nonzero()[0]
        if not flown.size:
            return cmd
        height = self._height()
        for i in flown:
            if self.climbing[i]:
                cmd[i, 2] = -min(p.climb_m_s, max(p.altitude_m - height[i], 0.0) / dt)
            elif self.landing[i]:
                cmd[i, 2] = min(p.descend_m_s, max(height[i], 0.0) / dt + 0.5)
            elif np.all(np.isfinite(goto[i])):
                cmd[i, :2] = transit_velocity_m_s(goto[i], own_xy[i], p, dt)
        return cmd

    def _spend(self, command: np.ndarray, dt: float) -> None:
        """Energy for the step just flown; touchdowns and climbs completed; empty packs lost."""
        vel, acc = self.vehicles.motion(command)
        height = self._height()
        wind = self._wind_at()
        armed = self.airborne & ~self.lost
        amps = energy.current_from_motion_a(vel, acc, wind, airborne=armed, armed=armed)
        self.consumed_mah += energy.discharge_mah(amps, dt)
        self.energy_wh += float(amps.sum()) * MAX_VOLTAGE_V * dt / 3600.0
        self.climbing &= height < self.p.altitude_m - 0.5
        down = self.landing & (height <= _GROUND_M) & ~self.lost
        for i in down.nonzero()[0]:
            self.landing_pct.append(float(energy.remaining_pct(self.consumed_mah[i], self.p.capacity_mah)))
        self.airborne &= ~down
        self.landing &= ~down
        self.vehicles.hold_on_ground(~self.airborne | self.lost)
        empty = self.airborne & ~self.lost & (self.consumed_mah >= self.p.capacity_mah)
        for i in empty.nonzero()[0]:
            self._lose(int(i), f"UAV {i}: battery empty in the air")


# -- the vehicles, with height, vertical commands, motors off and wind ----------------------------


class OperationKinematic:
    """The paper's UAVs (the engine's :class:`~bridge.inprocess.engine.KinematicVehicles`) with a
    height: ``P(t) = P(t-1) + V(t) dt`` in three axes (NED velocity)."""

    def __init__(self, base, height_m: np.ndarray) -> None:
        self.base = base
        self.h_m = np.array(height_m, dtype=np.float64)
        self._vel3 = np.zeros((len(self.h_m), 3))

    def reported(self) -> tuple[np.ndarray, np.ndarray]:
        """``(U, 2)`` own position and velocity (exact)."""
        return self.base.reported()

    def truth_xy(self) -> np.ndarray:
        """``(U, 2)`` true positions (metres)."""
        return self.base.truth_xy()

    def height_m(self) -> np.ndarray:
        """``(U,)`` height above the base (m)."""
        return self.h_m.copy()

    def fly_ned(self, command: np.ndarray, lost: np.ndarray, wind, airborne: np.ndarray, dt_s: float) -> None:  # noqa: ARG002
        """Move every UAV at its command (a lost one falls where it was); the wind changes only the energy."""
        cmd = np.where(lost[:, None], 0.0, command)
        b = self.base
        b.xy_m = b.xy_m + cmd[:, :2] * dt_s
        b.vel_m_s = cmd[:, :2]
        self.h_m = np.maximum(self.h_m - cmd[:, 2] * dt_s, 0.0)
        self.h_m[lost] = 0.0
        self._vel3 = cmd

    def motion(self, command: np.ndarray) -> tuple[np.ndarray, None]:  # noqa: ARG002
        """``(U, 3)`` velocity flown (NED), no acceleration (steady flight at the commanded velocity)."""
        return self._vel3, None

    def hold_on_ground(self, mask: np.ndarray) -> None:
        """Nothing to hold: a kinematic UAV on the ground is commanded zero."""


class OperationMulticopters:
    """The mock's multicopters (the engine's :class:`~bridge.inprocess.engine.MulticopterVehicles`)
    with the whole NED command, motors off, the wind, and UAVs that start on the ground at the base."""

    def __init__(self, base, on_ground: np.ndarray) -> None:
        self.base = base
        base.state.position_ned_m[on_ground, 2] = 0.0
        base._report()

    def reported(self) -> tuple[np.ndarray, np.ndarray]:
        """``(U, 2)`` own position and velocity as LOCAL_POSITION_NED carries them (float32)."""
        return self.base.reported()

    def truth_xy(self) -> np.ndarray:
        """``(U, 2)`` positions as the autopilots report them."""
        return self.base.truth_xy()

    def height_m(self) -> np.ndarray:
        """``(U,)`` height above the base (m): the NED origin's ground is the base's."""
        return np.maximum(-self.base.state.position_ned_m[:, 2], 0.0)

    def fly_ned(self, command: np.ndarray, lost: np.ndarray, wind: FleetWind | None, airborne: np.ndarray,
                dt_s: float) -> None:
        """Advance ``dt_s``: the old setpoint until the next logic tick, then the new one (float32,
        as SET_POSITION_TARGET_LOCAL_NED carries it); in wind, tick by tick as the mock does."""
        b = self.base
        command = f32(command).astype(np.float64)
        p, target, packed = b.params, b._target, b._packed
        target.motors_off = np.asarray(lost, dtype=bool)
        if wind is None or not wind.on:
            target.velocity_ned_m_s[:] = b.previous
            dynamics.advance_in_place(b.state, target, b.delay_s, p, packed=packed)
            target.velocity_ned_m_s[:] = command
            dynamics.advance_in_place(b.state, target, dt_s - b.delay_s, p, packed=packed)
        else:
            ticks = max(int(round(dt_s / b.delay_s)), 1)
            for k in range(ticks):
                target.velocity_ned_m_s[:] = b.previous if k == 0 else command
                w = wind.at(self.height_m())
                target.disturbance_m_s2 = wind.tick(b.state.velocity_ned_m_s, w, airborne & ~lost, dt_s / ticks)
                wind.cap(target.velocity_ned_m_s, w, p.speed_max_h_m_s)
                dynamics.advance_in_place(b.state, target, dt_s / ticks, p, packed=packed)
            target.disturbance_m_s2 = None
        b.previous = command
        b._report()

    def motion(self, command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # noqa: ARG002
        """``(U, 3)`` velocity and acceleration flown (NED), from the dynamics."""
        return self.base.state.velocity_ned_m_s.copy(), self.base.state.accel_ned_m_s2.copy()

    def hold_on_ground(self, mask: np.ndarray) -> None:
        """UAVs on the ground stay there (the mock's landed copter sits, disarmed)."""
        s = self.base.state
        rows = np.flatnonzero(np.asarray(mask, dtype=bool) & (s.position_ned_m[:, 2] >= -_GROUND_M))
        if rows.size:
            s.position_ned_m[rows, 2] = 0.0
            for a in (s.velocity_ned_m_s, s.accel_ned_m_s2, s.shaped_velocity_ned_m_s, s.shaped_accel_ned_m_s2,
                      s.vel_integral_m_s):
                a[rows] = 0.0
            s.delay_buffer_m_s[rows] = 0.0
            self.base._report()


def operation_vehicles(sc, base):
    """The fleet's vehicles around the engine's ``base`` vehicles (built at
    :func:`bridge.run.geometry.start_positions`, the spares' rows at the base):
    ``n_uavs`` at altitude, the spares on the ground at the base."""
    on_ground = np.arange(ops.fleet_size(sc)) >= sc.uav.n_uavs
    if sc.uav.mobility == "multicopter":
        return OperationMulticopters(base, on_ground)
    return OperationKinematic(base, np.where(on_ground, 0.0, sc.uav.altitude_m))
