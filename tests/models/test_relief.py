"""bridge/models/relief.py: the per-UAV relief state machine, flown by a small kinematic world in
the test (UAVs fly at cruise to where the machine says, climb and land at the set rates, drain the
energy model's current; every UAV hears every broadcast one step later)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bridge.models import relief as rl
from bridge.models.energy import current_from_speed_a
from bridge.models.relief import Kind, Phase, ReliefMsg

DT = 1.0


def params(**kw) -> rl.ReliefParams:
    base = dict(capacity_mah=rl.capacity_for_endurance_mah(10.0), reserve_pct=20.0, base_xy_m=(0.0, 0.0),
                turnaround_s=120.0)
    base.update(kw)
    return rl.ReliefParams(**base)


class World:
    """Kinematic UAVs for the machine: position, height, landed, battery; a lossless radio."""

    def __init__(self, p: rl.ReliefParams, stations: list[tuple[float, float]], spares: int,
                 arming_s: float = 0.0) -> None:
        """``arming_s``: a spare told to take off sits that long on the ground first (arming and
        spool-up, as a real autopilot spends them; the machine's lead allows ``takeoff_s``)."""
        self.p = p
        self.arming_s = arming_s
        n = len(stations) + spares
        self.n = n
        self.xy = np.array(list(stations) + [p.base_xy_m] * spares, dtype=float)
        self.station = self.xy.copy()
        self.alt = np.array([p.altitude_m] * len(stations) + [0.0] * spares)
        self.rem = np.full(n, p.capacity_mah)
        self.flying = self.alt > 0
        self.climbing = np.zeros(n, dtype=bool)
        self.landing = np.zeros(n, dtype=bool)
        self.state = rl.initial_state(len(stations), spares)
        self.inbox: list[list[ReliefMsg]] = [[] for _ in range(n)]
        self.t = 0.0
        self.log: list[tuple[float, rl.Decision]] = []
        self.landings: list[tuple[int, float]] = []        # (uav, remaining mAh at touchdown)
        self.dead: set[int] = set()                         # lost: silent, stopped
        self.arming_until = np.full(n, -np.inf)             # told to take off, still on the ground

    def observation(self) -> rl.Observation:
        return rl.Observation(t_s=self.t, remaining_mah=self.rem.copy(), xy_m=self.xy.copy(), alt_m=self.alt.copy(),
                              landed=~self.flying, heard=[list(m) for m in self.inbox])

    def run(self, seconds: float) -> None:
        for _ in range(int(seconds / DT)):
            self.state, d = rl.step(self.state, self.observation(), self.p, DT)
            self.log.append((self.t, d))
            self.inbox = [[m for m in d.say if m.sender != i and m.sender not in self.dead] for i in range(self.n)]
            self.rem[d.swap] = self.p.capacity_mah
            self.climbing |= d.takeoff
            self.landing |= d.land
            self.flying |= d.takeoff
            self.arming_until[d.takeoff] = self.t + self.arming_s
            for i in range(self.n):
                if not self.flying[i] or i in self.dead or self.t < self.arming_until[i]:
                    continue
                amps = float(current_from_speed_a(0.0))
                if self.landing[i]:
                    self.alt[i] = max(self.alt[i] - self.p.descend_m_s * DT, 0.0)
                    if self.alt[i] == 0.0:
                        self.flying[i] = self.landing[i] = False
                        self.landings.append((i, float(self.rem[i])))
                elif self.climbing[i] and self.alt[i] < self.p.altitude_m:
                    self.alt[i] = min(self.alt[i] + self.p.climb_m_s * DT, self.p.altitude_m)
                else:
                    self.climbing[i] = False
                    goal = d.goto_xy_m[i] if np.all(np.isfinite(d.goto_xy_m[i])) else self.station[i]
                    if d.phase[i] == Phase.ON_STATION:
                        self.station[i] = self.xy[i] if not np.all(np.isfinite(d.goto_xy_m[i])) else goal
                        goal = self.station[i]
                    step = goal - self.xy[i]
                    dist = float(np.hypot(*step))
                    if dist > 1e-9:
                        self.xy[i] += step * min(1.0, self.p.cruise_m_s * DT / dist)
                        amps = float(current_from_speed_a(self.p.cruise_m_s))
                self.rem[i] -= amps * DT / 3.6
            self.t += DT

    def phases(self, i: int) -> list[int]:
        out: list[int] = []
        for _, d in self.log:
            if not out or out[-1] != d.phase[i]:
                out.append(int(d.phase[i]))
        return out


def test_alone_it_hands_over_and_lands_at_the_base_with_its_reserve():
    p = params()
    w = World(p, [(300.0, 0.0)], spares=0)
    w.run(900)
    assert w.phases(0) == [Phase.ON_STATION, Phase.HANDING_OVER, Phase.TRANSIT_HOME, Phase.TURNAROUND, Phase.READY]
    (uav, left), = w.landings
    assert left >= p.reserve_mah                                      # home without its reserve touched
    assert left <= p.reserve_mah + 0.05 * p.capacity_mah             # ...and it did not come home early
    calls = [m for _, d in w.log for m in d.say if m.kind == Kind.CALL]
    assert calls and all(m.sender == 0 for m in calls)                # it said so (no spare: repeatedly)
    assert w.rem[0] == p.capacity_mah                                  # swapped after the turnaround


def test_a_spare_relieves_it_and_after_the_turnaround_the_first_one_is_the_spare():
    p = params()
    w = World(p, [(300.0, 0.0)], spares=1)
    w.run(1500)
    t_claim = next(t for t, d in w.log if any(m.kind == Kind.CLAIM and m.sender == 1 for m in d.say))
    t_up = next(t for t, d in w.log if d.takeoff[1])
    assert t_up - t_claim == pytest.approx(p.claim_s, abs=DT)
    t_arrive = next(t for t, d in w.log if any(m.kind == Kind.ARRIVED and m.sender == 1 for m in d.say))
    t_leave = next(t for t, d in w.log if d.phase[0] == Phase.TRANSIT_HOME)
    assert t_leave == pytest.approx(t_arrive + DT, abs=DT)          # it goes as soon as it hears the relief
    assert all(left >= p.reserve_mah for _, left in w.landings)
    # UAV 0, turned around, is the spare that takes off when UAV 1 calls in its turn
    t_ready = next(t for t, d in w.log if d.swap[0])
    t_up0 = next(t for t, d in w.log if d.takeoff[0])
    assert t_ready < t_up0
    assert w.phases(1)[:5] == [Phase.READY, Phase.TRANSIT_OUT, Phase.ON_STATION, Phase.HANDING_OVER, Phase.TRANSIT_HOME]


def test_two_spares_answer_one_call_only_the_lower_id_flies():
    p = params()
    w = World(p, [(300.0, 0.0)], spares=2)
    w.run(600)
    claims = [(t, m.sender) for t, d in w.log for m in d.say if m.kind == Kind.CLAIM and m.subject == 0]
    assert {s for _, s in claims} == {1, 2} and claims[0][0] == claims[1][0]   # both claimed at once
    assert [i for _, d in w.log for i in np.flatnonzero(d.takeoff)][:1] == [1]
    assert 2 not in [i for _, d in w.log for i in np.flatnonzero(d.takeoff)]


def test_headwind_home_calls_earlier():
    p = params()
    xy, alt = np.array([[300.0, 0.0]]), np.array([30.0])
    still = rl.home_need_mah(xy, alt, p)
    head = rl.home_need_mah(xy, alt, p, np.array([[8.0, 0.0]]))     # blowing away from home
    tail = rl.home_need_mah(xy, alt, p, np.array([[-8.0, 0.0]]))
    assert head > still > tail * 0.99


def test_each_decision_uses_only_that_uavs_own_knowledge():
    p = params()
    rng = np.random.default_rng(3)
    n = 5
    s = rl.initial_state(3, 2)
    s.phase[:] = [Phase.ON_STATION, Phase.HANDING_OVER, Phase.TRANSIT_HOME, Phase.READY, Phase.TURNAROUND]
    s.since_s[:] = [0.0, 90.0, 50.0, 0.0, 0.0]
    s.target_xy_m[2] = p.base_xy_m
    heard = [[], [], [], [ReliefMsg(Kind.CALL, 1, 1, 90.0, 250.0, 10.0)], []]
    obs = rl.Observation(t_s=100.0, remaining_mah=np.array([2000.0, 3000.0, 1500.0, 4685.0, 400.0]),
                         xy_m=np.array([[300.0, 0.0], [250.0, 10.0], [2.0, 1.0], [0.0, 0.0], [0.0, 0.0]]),
                         alt_m=np.array([30.0, 30.0, 10.0, 0.0, 0.0]), landed=np.array([0, 0, 0, 1, 1], bool),
                         heard=heard)
    s0, d0 = rl.step(s, obs, p, DT)
    for i in range(n):
        others = np.arange(n) != i
        for _ in range(5):
            s2 = rl.initial_state(3, 2)
            for k, v in vars(s).items():
                getattr(s2, k)[i] = v[i]                       # UAV i's memory kept, the others' random
            s2.phase[others] = rng.integers(0, 6, others.sum())
            s2.since_s[others] = rng.uniform(0, 100, others.sum())
            rem, xy = obs.remaining_mah.copy(), obs.xy_m.copy()
            rem[others] = rng.uniform(0, 5000, others.sum())
            xy[others] = rng.uniform(-500, 500, (others.sum(), 2))
            landed = obs.landed.copy()
            landed[others] = rng.integers(0, 2, others.sum()).astype(bool)
            h = [list(heard[i]) if j == i else [ReliefMsg(Kind.CALL, (j + 1) % n, (j + 1) % n, 5.0, 1.0, 1.0)]
                 for j in range(n)]
            o2 = rl.Observation(t_s=100.0, remaining_mah=rem, xy_m=xy, alt_m=obs.alt_m, landed=landed, heard=h)
            _, d2 = rl.step(s2, o2, p, DT)
            for f in ("phase", "land", "takeoff", "swap"):
                assert getattr(d2, f)[i] == getattr(d0, f)[i], (i, f)
            np.testing.assert_array_equal(d2.goto_xy_m[i], d0.goto_xy_m[i])
            assert [m for m in d2.say if m.sender == i] == [m for m in d0.say if m.sender == i]
    # and the situation does decide something: 0 calls, 3 claims 1's call, 2 lands
    assert d0.phase[0] == Phase.HANDING_OVER and d0.land[2]
    assert any(m.kind == Kind.CLAIM and m.sender == 3 and m.subject == 1 for m in d0.say)


def test_a_spare_lost_on_its_way_is_replaced_by_the_next_one():
    p = params()
    w = World(p, [(300.0, 0.0)], spares=2)
    while not any(d.takeoff[1] for _, d in w.log):
        w.run(1)
    w.dead.add(1)                                        # UAV 1 took off for UAV 0's call and is lost
    w.run(900)
    t_up1 = next(t for t, d in w.log if d.takeoff[1])
    t_up2 = next(t for t, d in w.log if d.takeoff[2])
    lead = float(rl.spare_lead_s(np.array([[300.0, 0.0]]), p)[0])
    assert t_up2 - t_up1 >= 2.0 * lead + 60.0 - p.claim_s - DT   # not before the claimer is overdue
    arrived = [m for _, d in w.log for m in d.say if m.kind == Kind.ARRIVED]
    assert [(m.sender, m.subject) for m in arrived][:1] == [(2, 0)]   # the station is taken again
    assert np.hypot(arrived[0].x_m - 300.0, arrived[0].y_m) <= p.arrive_m        # at UAV 0's station


def test_a_spare_back_from_a_relief_does_not_answer_its_own_old_call_again():
    p = params()
    w = World(p, [(300.0, 0.0)], spares=2)
    w.run(4000)                                          # several rounds of 10-minute batteries
    episodes = {(m.sender, m.episode_s) for _, d in w.log for m in d.say if m.kind == Kind.CALL}
    takeoffs = [i for _, d in w.log for i in np.flatnonzero(d.takeoff)]
    assert len(takeoffs) >= 5 and len(takeoffs) == len(episodes)     # one flight per call, no more
    on = [int(np.isin(d.phase, (Phase.ON_STATION, Phase.HANDING_OVER)).sum()) for _, d in w.log]
    assert max(on) <= 2                                   # the station and its relief, never a third


def test_four_uavs_calling_at_once_are_all_relieved_before_any_station_is_left_empty():
    """Four UAVs launched together call together; four spares settle the calls between themselves
    one after another (a rival's claim costs each a step or two) and must still all arrive before
    the callers have to go: seen in the 22000-step sitl run, where the station count fell to 0."""
    p = params(call_margin_s=30.0)
    w = World(p, [(300.0, 0.0), (0.0, 300.0), (-300.0, 0.0), (0.0, -300.0)], spares=4, arming_s=p.takeoff_s)
    w.run(900)
    held = [int(np.isin(d.phase, (Phase.ON_STATION, Phase.HANDING_OVER)).sum()) for _, d in w.log]
    assert sum(1 for _, d in w.log for m in d.say if m.kind == Kind.ARRIVED) >= 4   # the relief happened
    assert min(held) >= 4, [(t, h) for (t, _), h in zip(w.log, held) if h < 4][:5]


def test_without_a_call_margin_four_calls_at_once_leave_a_station_empty():
    """What call_margin_s is for (the engines' setting is still 0: issue 22)."""
    p = params()
    w = World(p, [(300.0, 0.0), (0.0, 300.0), (-300.0, 0.0), (0.0, -300.0)], spares=4, arming_s=p.takeoff_s)
    w.run(900)
    assert min(int(np.isin(d.phase, (Phase.ON_STATION, Phase.HANDING_OVER)).sum()) for _, d in w.log) < 4


def test_a_repeated_home_estimate_is_the_same_and_a_callers_copy_is_its_own():
    # the energy model answers a fleet that holds still from a memo (bridge/models/energy.py): the
    # answer is the computed one, and changing an answer a caller got changes no later answer
    from bridge.models.energy import current_from_motion_a

    p = params(base_xy_m=(50.0, 80.0))
    xy, alt = np.array([[300.0, 400.0], [50.0, 80.0], [900.0, 20.0]]), np.array([10.0, 0.0, 10.0])
    wind = np.array([[3.0, -4.0], [0.0, 0.0], [3.0, -4.0]])
    first = rl.home_need_mah(xy, alt, p, wind)
    vel = np.array([[5.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, -5.0, 1.0]])
    amps = current_from_motion_a(vel)
    amps[:] = -1.0
    again = current_from_motion_a(vel.copy())
    assert np.all(again > 20.0) and again[0] > again[1]       # cruising costs more than hovering
    assert rl.home_need_mah(xy.copy(), alt.copy(), p, wind.copy()).tobytes() == first.tobytes()
    assert first[2] > first[0] > first[1]                      # farther from the base, more to keep


def test_taken_home_by_its_autopilot_it_calls_for_its_station_on_the_way_and_a_spare_takes_it():
    """A battery failsafe's RTL (the UAV sees its own mode change: ``forced_home``) at t = 60 s,
    long before it would call: it goes home at once, its CALL names its station, not where it is
    on the way, and is repeated until a spare claims it; the spare flies to that station."""
    p = params()
    w = World(p, [(300.0, 0.0)], spares=1)
    w.run(60)
    obs = w.observation()
    forced = rl.Observation(**{**vars(obs), "forced_home": np.array([True, False])})
    w.state, d = rl.step(w.state, forced, p, DT)
    assert d.phase[0] == Phase.TRANSIT_HOME and np.allclose(d.goto_xy_m[0], p.base_xy_m)
    first = [m for m in d.say if m.kind == Kind.CALL]
    assert [(m.sender, m.x_m, m.y_m) for m in first] == [(0, 300.0, 0.0)]
    w.inbox = [[m for m in d.say if m.sender != i] for i in range(w.n)]
    w.t += DT
    w.run(200)
    calls = [m for _, d in w.log[60:] for m in d.say if m.kind == Kind.CALL]
    assert calls and all((m.x_m, m.y_m) == (300.0, 0.0) and m.episode_s == first[0].episode_s for m in calls)
    assert any(m.kind == Kind.CLAIM and m.sender == 1 and m.subject == 0 for _, d in w.log for m in d.say)
    assert Phase.ON_STATION in w.phases(1)[1:] and np.hypot(*(w.xy[1] - (300.0, 0.0))) <= p.arrive_m


def test_a_uav_lost_on_station_falls_silent_and_a_spare_takes_its_station():
    """UAV 1 dies on station (its motors stop, it says nothing more): its HOLDs stop; the spare,
    having heard none for SILENT_S and no call from it, takes the station as a call (episode: the
    station's), flies to where UAV 1 last said it held, and holds it. UAV 0, alive, keeps its own."""
    p = params(capacity_mah=rl.capacity_for_endurance_mah(20.0))
    w = World(p, [(300.0, 0.0), (0.0, 300.0)], spares=1)
    w.run(120)
    assert [m.kind for _, d in w.log[:1] for m in d.say] == [Kind.HOLD, Kind.HOLD]   # both say they hold
    w.dead.add(1)
    t_dead = w.t
    w.run(300)
    t_up = next(t for t, d in w.log if d.takeoff[2])
    assert t_dead + rl.SILENT_S - rl.HOLD_PERIOD_S <= t_up <= t_dead + rl.SILENT_S + p.claim_s + 2 * DT
    claim = next(m for _, d in w.log for m in d.say if m.kind == Kind.CLAIM)
    assert (claim.sender, claim.subject, claim.episode_s) == (2, 1, 0.0)
    assert np.hypot(*(w.xy[2] - (0.0, 300.0))) <= p.arrive_m and w.state.phase[2] == Phase.ON_STATION
    assert w.state.phase[0] == Phase.ON_STATION and np.hypot(*(w.xy[0] - (300.0, 0.0))) <= 1.0


def test_a_headwind_past_the_airspeed_ceiling_costs_the_longer_way_home():
    """8 m/s blowing away from home at 5 m/s cruise needs 13 m/s of airspeed, past the 10.3 m/s
    ceiling: the autopilot makes 2.3 m/s over the ground, so the way home takes 2.2x as long. The
    estimate that assumed 5 m/s over the ground landed a UAV at 19.9 % against a 20 % reserve."""
    p = params()
    xy, alt = np.array([[600.0, 0.0]]), np.array([30.0])
    head = rl.home_need_mah(xy, alt, p, np.array([[8.0, 0.0]]))
    as_if_no_ceiling = rl.home_need_mah(xy, alt, replace(p, airspeed_max_m_s=1e9), np.array([[8.0, 0.0]]))
    down = rl.home_need_mah(np.array([[0.0, 0.0]]), alt, p, np.array([[8.0, 0.0]]))
    # the cruise part grows by the ground speeds' ratio, 5 / 2.3
    assert (head - down) / (as_if_no_ceiling - down) > 1.8
    # within the ceiling nothing changes, and a gale it cannot fly against leaves home out of reach
    side = np.array([[0.0, 3.0]])
    assert rl.home_need_mah(xy, alt, p, side) == rl.home_need_mah(xy, alt, replace(p, airspeed_max_m_s=1e9), side)
    assert np.isinf(rl.home_need_mah(xy, alt, p, np.array([[12.0, 0.0]]))).all()


def test_a_uav_that_knows_of_a_wind_keeps_a_margin_for_the_way_home():
    """In 8 m/s the way home cost up to 1.4 % more than its estimate and a UAV landed at 19.94 %
    against a 20 % reserve; knowing of a wind, a UAV handing over goes while 5 % of its estimate
    is still left over, where in still air the same charge keeps it on station."""
    p = params()
    xy, alt = np.array([[400.0, 0.0]]), np.array([30.0])
    calm = np.zeros((1, 2))
    need = rl.home_need_mah(xy, alt, p, calm)[0]
    assert need == rl.home_need_mah(xy, alt, p)[0]   # a calm forecast is still air's estimate
    rem = p.reserve_mah + need * 1.03                # 3 % over: within the margin

    def goes(wind):
        s = rl.initial_state(1, 0)
        s.phase[:] = Phase.HANDING_OVER
        obs = rl.Observation(t_s=100.0, remaining_mah=np.array([rem]), xy_m=xy, alt_m=alt,
                             landed=np.zeros(1, bool), heard=[[]], wind_xy_m_s=wind)
        return rl.step(s, obs, p, DT)[1].phase[0] == Phase.TRANSIT_HOME

    assert goes(calm) and not goes(None)
