"""Relief from a base: when each UAV hands over, goes home, turns around and flies out again.

A per-UAV state machine, decided by every UAV from what it knows itself and nothing else: its
own battery (remaining mAh), its own position and landed state, the base (configured), its own
wind estimate, and the relief messages it has heard on the radio. No central scheduler: a spare
answers a call it heard, and two spares that answered the same call settle it between themselves
(the lower id flies). Pure: numpy and :mod:`bridge.models.energy` only, no I/O; the engines move
the UAVs, carry the messages over their radio and refill a battery on ``swap``.

Why here (``bridge/models``) and not in ``planner/``: the decision needs the energy model
(:mod:`bridge.models.energy`, the mock's physics), which the planner package may not import (the
bridge imports the planner, not the other way round); like the radio and the energy it is one
model both engines share. A planner flies an ON_STATION UAV; every other phase flies to
:attr:`Decision.goto_xy_m` (the base, or the station it relieves).

Phases::

    ON_STATION --(slack <= what waiting for a spare costs, + call_margin_s)--> HANDING_OVER (says CALL)
    HANDING_OVER --(heard ARRIVED for it, or slack for 2 more steps only)--> TRANSIT_HOME
    TRANSIT_HOME --(landed at the base)--> TURNAROUND --(turnaround_s; swap)--> READY
    READY --(heard a CALL, CLAIM stood claim_s unchallenged; takeoff)--> TRANSIT_OUT
    TRANSIT_OUT --(at the station; says ARRIVED, repeated for a minute)--> ON_STATION
    ON_STATION, HANDING_OVER, TRANSIT_OUT --(its autopilot took it home)--> TRANSIT_HOME (its CALL
        repeated until claimed)

A UAV its own autopilot takes off station (a battery failsafe's RTL or LAND: it sees its own mode
change, :attr:`Observation.forced_home`) calls as it goes and repeats the call on its way home until
a spare claims it, so its station is relieved like any other.

A call a spare heard claimed but never relieved (no ARRIVED within twice a spare's lead plus a
minute: the claimer was lost on the way) is open again, so the next spare takes the station.

``slack`` = remaining - energy home at cruise (wind included: its airspeed, and the ground speed the
airspeed ceiling leaves into a headwind) - reserve (``reserve_pct`` of the
capacity). The estimate holds when the engine flies home at ``cruise_m_s`` and descends at
``descend_m_s`` (or faster); a slower flight home would spend more than was kept for it. Units: m,
s, m/s, mAh, A; positions on the field (x north, y east).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from functools import lru_cache
from typing import NamedTuple, Sequence

import numpy as np

from bridge.models.energy import current_from_motion_a, current_from_speed_a
from mock_autopilot.wind import airspeed_scale

#: how long (s) a spare on station repeats its ARRIVED (see :func:`step`)
ARRIVED_REPEAT_S = 60.0
#: a UAV on station says HOLD this often (s); a station whose HOLD has not been heard for
#: SILENT_S while its UAV never called is taken as lost (the UAV fell silent, its motors stopped):
#: a spare takes it as a call. 24 HOLDs in a row lost on a 40 % lossy radio: 3e-10 (with 6 in a
#: row, 60 s, spares flew to stations that were held, and were missed where a call was real)
HOLD_PERIOD_S = 5.0
SILENT_S = 120.0


class Phase(IntEnum):
    ON_STATION = 0
    HANDING_OVER = 1
    TRANSIT_HOME = 2
    TURNAROUND = 3
    READY = 4
    TRANSIT_OUT = 5


class Kind(IntEnum):
    CALL = 1        # "I need relief at (x, y)" (repeated until claimed)
    CLAIM = 2       # "I (a spare) will relieve ``subject``"
    ARRIVED = 3     # "I am on station in place of ``subject``"
    HOLD = 4        # "I hold my station at (x, y)", episode: when I came on station (every HOLD_PERIOD_S)


#: the phases and kinds as plain ints for every step's masks and loops (a member looked up on the
#: enum class, and compared with a numpy array, costs more than the comparison itself)
_ON_STATION, _HANDING_OVER, _TRANSIT_HOME, _TURNAROUND, _READY, _TRANSIT_OUT = (int(ph) for ph in Phase)
_CALL, _CLAIM, _ARRIVED, _HOLD = int(Kind.CALL), int(Kind.CLAIM), int(Kind.ARRIVED), int(Kind.HOLD)
_SAY_CALL, _SAY_CLAIM, _SAY_ARRIVED, _SAY_HOLD = Kind.CALL, Kind.CLAIM, Kind.ARRIVED, Kind.HOLD  # as carried


class ReliefMsg(NamedTuple):
    """One relief broadcast: what it says, who says it, about whom, which call (the time the
    caller began handing over: a UAV may call again on a later battery), where (field m)."""

    kind: int
    sender: int
    subject: int
    episode_s: float
    x_m: float
    y_m: float


@dataclass(frozen=True)
class ReliefParams:
    """The operation's settings (what every UAV is configured with)."""

    capacity_mah: float
    reserve_pct: float
    base_xy_m: tuple[float, float]
    turnaround_s: float
    cruise_m_s: float = 5.0
    altitude_m: float = 30.0
    climb_m_s: float = 2.5
    descend_m_s: float = 1.5
    arrive_m: float = 5.0        # a target this close (horizontally) is reached
    claim_s: float = 1.0         # a spare's claim stands this long unchallenged before it takes off
    takeoff_s: float = 8.0       # arming and spool-up before the climb (ArduCopter: ~5-8 s)
    #: a call goes out this much (s) before a spare's lead: spares settling several calls at once
    #: (each rival claim a step or two) and a slow arming make a spare later than its lead. 0 (the
    #: engines' setting so far): four UAVs calling together leave a station empty for a few steps
    #: (tests/models/test_relief.py); 30 s closes it, not yet taken into the engines (issue 22)
    call_margin_s: float = 0.0
    #: the airspeed ceiling (m/s, the mock's and ArduCopter SITL's ANGLE_MAX 30 deg tilt against the
    #: frame's drag: mock_autopilot.dynamics): into a headwind above ``cruise_m_s`` less it, a UAV
    #: makes less ground speed than ``cruise_m_s`` and takes longer home
    airspeed_max_m_s: float = 10.3
    #: what a UAV adds to its home estimate when it knows of a wind (share of it): the mock's copter
    #: correcting the wind's push spends -4 % to +1.4 % of the estimate on the way home (82
    #: landings, 8 m/s, in process), and the worst of them landed at 19.94 % against a 20 % reserve
    wind_home_margin: float = 0.05

    @property
    def reserve_mah(self) -> float:
        """What is kept for the way home (mAh); 0 for an unlimited pack (spares without an endurance)."""
        if math.isinf(self.capacity_mah):
            return 0.0
        return self.capacity_mah * self.reserve_pct / 100.0


def capacity_for_endurance_mah(endurance_min: float) -> float:
    """The pack (mAh) that hovers ``endurance_min`` minutes (uav.endurance_min's meaning)."""
    return float(current_from_speed_a(0.0)) * endurance_min * 60.0 / 3.6


@dataclass
class ReliefState:
    """What each UAV remembers (row i: UAV i's own memory)."""

    phase: np.ndarray                  # (n,) Phase
    since_s: np.ndarray                # (n,) when the phase began
    target_xy_m: np.ndarray            # (n, 2) where a non-planner phase flies (nan: none)
    relieving: np.ndarray              # (n,) the UAV this one claimed or relieves (-1)
    relieving_ep: np.ndarray           # (n,) that call's episode
    claim_s: np.ndarray                # (n,) when its claim was made (nan)
    claimed: np.ndarray                # (n,) a HANDING_OVER UAV heard a CLAIM for its call
    open_call_s: np.ndarray            # (n,) the episode of its own call still open to claims (nan: none)
    call_from_m: np.ndarray            # (n, 2) where that call began (its station)
    relieved: np.ndarray               # (n,) it heard ARRIVED for its call
    call_ep: np.ndarray = field(repr=False)      # (n, n) episode of j's latest call i heard (-inf)
    call_xy_m: np.ndarray = field(repr=False)    # (n, n, 2) where j called from, as i heard it
    answered_ep: np.ndarray = field(repr=False)  # (n, n) latest episode of j's i heard taken (-inf)
    arrived_ep: np.ndarray = field(repr=False)   # (n, n) latest episode of j's i heard relieved (ARRIVED)
    claim_heard_s: np.ndarray = field(repr=False)  # (n, n) when i last heard a CLAIM of j's call (inf)
    hold_said_s: np.ndarray = field(repr=False)    # (n,) when it last said HOLD (-inf)
    hold_ep: np.ndarray = field(repr=False)        # (n, n) the station episode of j's latest HOLD i heard (-inf)
    hold_heard_s: np.ndarray = field(repr=False)   # (n, n) when i heard it (-inf)
    hold_xy_m: np.ndarray = field(repr=False)      # (n, n, 2) where j holds, as i heard it

    @property
    def n(self) -> int:
        return int(self.phase.shape[0])


def initial_state(n_on_station: int, n_spares: int, t_s: float = 0.0) -> ReliefState:
    """UAVs 0..n_on_station-1 on station (their planners fly them), then the spares READY at the base."""
    n = n_on_station + n_spares
    phase = np.array([Phase.ON_STATION] * n_on_station + [Phase.READY] * n_spares, dtype=np.int8)
    return ReliefState(phase=phase, since_s=np.full(n, float(t_s)), target_xy_m=np.full((n, 2), np.nan),
                       relieving=np.full(n, -1, dtype=np.int64), relieving_ep=np.full(n, np.nan),
                       claim_s=np.full(n, np.nan), claimed=np.zeros(n, dtype=bool), open_call_s=np.full(n, np.nan),
                       call_from_m=np.full((n, 2), np.nan),
                       relieved=np.zeros(n, dtype=bool), call_ep=np.full((n, n), -np.inf),
                       call_xy_m=np.full((n, n, 2), np.nan), answered_ep=np.full((n, n), -np.inf),
                       arrived_ep=np.full((n, n), -np.inf), claim_heard_s=np.full((n, n), np.inf),
                       hold_said_s=np.full(n, -np.inf), hold_ep=np.full((n, n), -np.inf),
                       hold_heard_s=np.full((n, n), -np.inf), hold_xy_m=np.full((n, n, 2), np.nan))


@dataclass(frozen=True)
class Observation:
    """What each UAV knows this step (row i: UAV i's own readings; ``heard[i]``: what it heard)."""

    t_s: float
    remaining_mah: np.ndarray          # (n,) its battery
    xy_m: np.ndarray                   # (n, 2) its position
    alt_m: np.ndarray                  # (n,) its height above the base
    landed: np.ndarray                 # (n,) its autopilot says landed
    heard: Sequence[Sequence[ReliefMsg]]
    wind_xy_m_s: np.ndarray | None = None   # (n, 2) its own wind estimate (None: still air)
    #: (n,) its autopilot took it off its station or its way out (a failsafe RTL/LAND, seen in its
    #: own HEARTBEAT): it goes home now, calling for its station (None: never)
    forced_home: np.ndarray | None = None


@dataclass(frozen=True)
class Decision:
    """What each UAV does now."""

    phase: np.ndarray                  # (n,) after this step
    goto_xy_m: np.ndarray              # (n, 2) fly here (nan: the planner flies it / on the ground)
    land: np.ndarray                   # (n,) land now (at the base)
    takeoff: np.ndarray                # (n,) arm and take off now
    swap: np.ndarray                   # (n,) its battery was swapped (the engine refills it)
    say: tuple[ReliefMsg, ...]         # broadcasts, in UAV order


def home_need_mah(xy_m: np.ndarray, alt_m: np.ndarray, p: ReliefParams,
                  wind_xy_m_s: np.ndarray | None = None) -> np.ndarray:
    """Charge (mAh, ``(n,)``) to fly home at ``cruise_m_s`` ground speed (into the UAV's wind
    estimate), descend and land at the hover current (a little more than a descent draws).

    Asked by every UAV at every step, and a fleet that holds still (a static layout, the spares on
    the ground) asks the same: the last few answers are kept by their exact inputs (bytes)."""
    xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    alt = np.asarray(alt_m, dtype=np.float64)
    wind = None if wind_xy_m_s is None else np.asarray(wind_xy_m_s, dtype=np.float64).reshape(-1, 2)
    key = (id(p), xy.tobytes(), alt.shape, alt.tobytes(), None if wind is None else wind.tobytes())
    hit = _HOME_MEMO.get(key)
    if hit is None or hit[0] is not p:  # (the same params object: an id alone may be reused)
        if len(_HOME_MEMO) >= 4:
            _HOME_MEMO.clear()
        hit = _HOME_MEMO[key] = (p, _home_need_mah(xy, alt, p, wind))
    return hit[1].copy()


_HOME_MEMO: dict[tuple, tuple[ReliefParams, np.ndarray]] = {}


def _home_need_mah(xy: np.ndarray, alt_m: np.ndarray, p: ReliefParams, wind_xy_m_s: np.ndarray | None) -> np.ndarray:
    """:func:`home_need_mah` computed (``xy`` ``(n, 2)`` float64)."""
    d = np.asarray(p.base_xy_m, dtype=np.float64) - xy
    dist = np.hypot(d[:, 0], d[:, 1])
    unit = d / np.maximum(dist, 1e-9)[:, None]
    vel = np.zeros((xy.shape[0], 3))
    vel[:, :2] = unit * p.cruise_m_s
    ground_m_s = np.full(xy.shape[0], p.cruise_m_s)
    wind = None
    if wind_xy_m_s is not None:
        wind = np.zeros((xy.shape[0], 3))
        wind[:, :2] = np.asarray(wind_xy_m_s, dtype=np.float64).reshape(-1, 2)
        # the way home flown as the autopilot flies it: at most the airspeed ceiling (a 19.9 %
        # landing against a 20 % reserve, 8 m/s, when this assumed cruise over the ground)
        for i in range(xy.shape[0]):
            scale = airspeed_scale(vel[i, :2], wind[i, :2], p.airspeed_max_m_s)
            if scale < 1.0:
                vel[i, :2] *= scale
                ground_m_s[i] = p.cruise_m_s * scale
    cruise_a = current_from_motion_a(vel, wind_ned_m_s=wind)
    hover_a = _hover_a()
    down_s = np.maximum(np.asarray(alt_m, dtype=np.float64), 0.0) / p.descend_m_s + 5.0
    with np.errstate(divide="ignore", invalid="ignore"):  # no headway at all: home out of reach (inf)
        cruise_mas = np.where(dist > 0.0, cruise_a * dist / ground_m_s, 0.0)
    return (cruise_mas + hover_a * down_s) / 3.6


@lru_cache(maxsize=1)
def _hover_a() -> float:
    # a constant of the energy model, asked every step by every UAV: computed once
    return float(current_from_speed_a(0.0))


@lru_cache(maxsize=16)
def station_current_a(p: ReliefParams) -> float:
    """What flying on station draws (A): the worse of hovering and cruising."""
    return float(max(_hover_a(), current_from_speed_a(p.cruise_m_s)))


def spare_lead_s(xy_m: np.ndarray, p: ReliefParams) -> np.ndarray:
    """Seconds (``(n,)``) a spare at the base needs to reach ``xy_m``: claim, takeoff, climb, cruise."""
    d = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2) - np.asarray(p.base_xy_m, dtype=np.float64)
    return p.claim_s + p.takeoff_s + p.altitude_m / p.climb_m_s + np.hypot(d[:, 0], d[:, 1]) / p.cruise_m_s


def overdue_s(xy_m: np.ndarray, p: ReliefParams) -> np.ndarray:
    """Seconds (``(n,)``) after a CLAIM heard for a call at ``xy_m`` without its ARRIVED, after which
    a spare takes the call as open again: twice a spare's lead plus a minute (a claimer slowed by
    wind still arrives within it; one lost on the way never does). nan positions: never (inf)."""
    lead = spare_lead_s(np.nan_to_num(np.asarray(xy_m, dtype=np.float64), nan=np.inf), p)
    return np.where(np.isfinite(lead), 2.0 * lead + 60.0, np.inf)


def _listen(s: ReliefState, heard: Sequence[Sequence[ReliefMsg]], t: float) -> np.ndarray:
    """Fold what each UAV heard into its own memory. Returns ``(n,)``: the lowest id of another
    spare heard claiming the same call as UAV i's own claim (n when none)."""
    n = s.n
    rival = np.full(n, n, dtype=np.int64)
    call_ep, answered_ep, arrived_ep, claim_heard_s = s.call_ep, s.answered_ep, s.arrived_ep, s.claim_heard_s
    for i, msgs in enumerate(heard):
        if not msgs:
            continue
        # what UAV i itself is doing, read once for all it heard
        calling_since = float(s.open_call_s[i]) if math.isfinite(s.open_call_s[i]) else None
        relieving, relieving_ep = int(s.relieving[i]), float(s.relieving_ep[i])
        for msg in msgs:
            kind, j, subj, ep = msg.kind, int(msg.sender), int(msg.subject), float(msg.episode_s)
            if not (0 <= j < n and 0 <= subj < n) or j == i or not math.isfinite(ep):
                continue
            if kind == _CALL:
                if ep >= call_ep[i, subj]:
                    call_ep[i, subj] = ep
                    s.call_xy_m[i, subj] = (msg.x_m, msg.y_m)
            elif kind == _HOLD:
                if ep >= s.hold_ep[i, j]:
                    s.hold_ep[i, j], s.hold_heard_s[i, j] = ep, t
                    s.hold_xy_m[i, j] = (msg.x_m, msg.y_m)
            elif kind == _CLAIM or kind == _ARRIVED:
                answered_ep[i, subj] = max(answered_ep[i, subj], ep)
                mine = subj == i and ep == calling_since
                if kind == _CLAIM:
                    claim_heard_s[i, subj] = t
                    s.claimed[i] |= mine
                    if subj == relieving and ep == relieving_ep:
                        rival[i] = min(rival[i], j)
                else:
                    arrived_ep[i, subj] = max(arrived_ep[i, subj], ep)
                    s.relieved[i] |= mine
    return rival


def step(s: ReliefState, obs: Observation, p: ReliefParams, dt_s: float) -> tuple[ReliefState, Decision]:
    """One decision step for every UAV (each from its own row and its own ``heard`` only).

    The fleet's arithmetic (energy home, a spare's lead, distances) in one array each; then each
    UAV with something to decide runs its own machine, in the order of the phases (a UAV may pass
    through several in one step: a call that has to go at once, a landing whose turnaround is 0).
    A UAV on station that does not call and has nothing to say has nothing to decide."""
    s = ReliefState(**{k: np.array(v, copy=True) for k, v in vars(s).items()})
    n, t = s.n, float(obs.t_s)
    rival = _listen(s, obs.heard, t)
    xy = np.asarray(obs.xy_m, dtype=np.float64).reshape(n, 2)
    base = np.asarray(p.base_xy_m, dtype=np.float64)
    landed = np.asarray(obs.landed, dtype=bool)
    rem = np.asarray(obs.remaining_mah, dtype=np.float64)
    need = home_need_mah(xy, obs.alt_m, p, obs.wind_xy_m_s)
    if obs.wind_xy_m_s is not None:
        need *= 1.0 + p.wind_home_margin
    slack = rem - need - p.reserve_mah
    per_s = station_current_a(p) / 3.6                        # mAh per second on station
    land = np.zeros(n, dtype=bool)
    takeoff = np.zeros(n, dtype=bool)
    swap = np.zeros(n, dtype=bool)
    say: list[ReliefMsg] = []
    phase = s.phase
    # on station: call for relief while a spare can still arrive before it must leave
    call = (phase == _ON_STATION) & (slack <= per_s * (spare_lead_s(xy, p) + p.call_margin_s + dt_s))
    at_base = np.hypot(*(xy - base).T) <= p.arrive_m
    at_target = np.hypot(*(xy - s.target_xy_m).T) <= p.arrive_m
    # who has nothing to decide: on station without a call or an ARRIVED to repeat; turning
    # around, not done; a spare with no claim of its own that heard no call open to it (see _spare)
    _silent_stations(s, t)
    calls, answered = s.call_ep, s.answered_ep
    heard_open = ((calls > answered) | ((answered >= calls) & (s.arrived_ep < calls))).any(axis=1)
    hold_due = (phase == _ON_STATION) & (t - s.hold_said_s >= HOLD_PERIOD_S)
    idle = (((phase == _ON_STATION) & ~call & ~hold_due & ~((s.relieving >= 0) & (t - s.since_s <= ARRIVED_REPEAT_S)))
            | ((phase == _TURNAROUND) & ~(t - s.since_s >= p.turnaround_s))
            | ((phase == _READY) & (s.relieving < 0) & ~heard_open))
    forced = np.zeros(n, dtype=bool) if obs.forced_home is None else np.asarray(obs.forced_home, dtype=bool)
    forced &= (phase == _ON_STATION) | (phase == _HANDING_OVER) | (phase == _TRANSIT_OUT)
    call |= forced & (phase == _ON_STATION)
    idle &= ~forced
    go_slack = per_s * 2.0 * dt_s
    for i in (~idle).nonzero()[0]:
        ph = int(phase[i])
        if call[i]:
            s.claimed[i] = s.relieved[i] = False
            ph = phase[i] = _HANDING_OVER
            s.since_s[i] = s.open_call_s[i] = t
            s.call_from_m[i] = xy[i]
        # handing over: go when relieved or when two more steps would dip into the reserve; taken
        # home by its autopilot it goes now and keeps its call open until a spare claims it
        if forced[i] and ph == _TRANSIT_OUT:
            s.relieving[i], s.relieving_ep[i] = -1, np.nan   # its claim lapses: overdue to the others
        if forced[i] or (ph == _HANDING_OVER and (s.relieved[i] or slack[i] <= go_slack)):
            ph = phase[i] = _TRANSIT_HOME
            s.since_s[i] = t
            s.target_xy_m[i] = base
            if not (forced[i] and math.isfinite(s.open_call_s[i]) and not s.claimed[i]):
                s.open_call_s[i] = np.nan
        # home: land over the base; landed there, the turnaround starts
        if ph == _TRANSIT_HOME and at_base[i]:
            if not landed[i]:
                land[i] = True
            else:
                ph = phase[i] = _TURNAROUND
                s.since_s[i] = t
                s.target_xy_m[i] = s.open_call_s[i] = np.nan
        if ph == _TURNAROUND and t - s.since_s[i] >= p.turnaround_s:
            swap[i] = True
            ph = phase[i] = _READY
            s.since_s[i] = t
            s.relieving[i], s.relieving_ep[i], s.claim_s[i] = -1, np.nan, np.nan
        # out: at the station it is on station (its planner takes over) and says so
        arrived = ph == _TRANSIT_OUT and at_target[i]
        if arrived:
            ph = phase[i] = _ON_STATION
            s.since_s[i] = t
            c = int(s.relieving[i])  # its own relief is done: that call is never overdue to it
            s.arrived_ep[i, c] = max(s.arrived_ep[i, c], s.relieving_ep[i])
            s.target_xy_m[i] = np.nan
        # ...and repeats it for ARRIVED_REPEAT_S: a spare that missed it on a lossy radio would take
        # the call as overdue later and fly out to a station that is held
        if arrived or (ph == _ON_STATION and s.relieving[i] >= 0 and t - s.since_s[i] <= ARRIVED_REPEAT_S):
            say.append(ReliefMsg(_SAY_ARRIVED, int(i), int(s.relieving[i]), float(s.relieving_ep[i]),
                                 float(xy[i, 0]), float(xy[i, 1])))
        if phase[i] == _ON_STATION and t - s.hold_said_s[i] >= HOLD_PERIOD_S:
            s.hold_said_s[i] = t
            say.append(ReliefMsg(_SAY_HOLD, int(i), int(i), float(s.since_s[i]), float(xy[i, 0]), float(xy[i, 1])))
        if ph == _READY:
            _spare(s, i, t, p, rival[i], takeoff, say)
        # callers repeat their call until a spare claims it (a lost broadcast is heard next time);
        # the station called for is where the call began
        if math.isfinite(s.open_call_s[i]) and not s.claimed[i]:
            where = xy[i] if phase[i] == _HANDING_OVER else s.call_from_m[i]
            say.append(ReliefMsg(_SAY_CALL, int(i), int(i), float(s.open_call_s[i]), float(where[0]), float(where[1])))
        elif call[i]:
            say.append(ReliefMsg(_SAY_CALL, int(i), int(i), t, float(xy[i, 0]), float(xy[i, 1])))
    say.sort(key=lambda m: m.sender)
    goto = np.where(((phase == _TRANSIT_HOME) | (phase == _TRANSIT_OUT))[:, None], s.target_xy_m, np.nan)
    return s, Decision(phase=phase.copy(), goto_xy_m=goto, land=land, takeoff=takeoff, swap=swap, say=tuple(say))


def _silent_stations(s: ReliefState, t: float) -> None:
    """Each UAV's own view: a station whose HOLD it has not heard for SILENT_S, whose UAV never
    called since it came on station, is a call from that station (episode: the station's own, so
    every spare that heard the same names the same call; where: the last HOLD's position)."""
    silent = (t - s.hold_heard_s > SILENT_S) & (s.call_ep < s.hold_ep)
    if silent.any():
        s.call_ep[silent] = s.hold_ep[silent]
        s.call_xy_m[silent] = s.hold_xy_m[silent]


def _spare(s: ReliefState, i: int, t: float, p: ReliefParams, rival: int, takeoff: np.ndarray,
           say: list[ReliefMsg]) -> None:
    """READY spare ``i`` (its own row of ``s``): claim the oldest open call; a lower id heard
    claiming the same call (``rival``) flies instead; a claim that stood ``claim_s`` takes off."""
    c = int(s.relieving[i])
    if c >= 0:
        if rival < i:
            s.relieving[i], s.relieving_ep[i], s.claim_s[i] = -1, np.nan, np.nan
        elif t - s.claim_s[i] >= p.claim_s:
            s.phase[i] = _TRANSIT_OUT
            s.since_s[i] = t
            takeoff[i] = True
            s.target_xy_m[i] = s.call_xy_m[i, c]
        return
    # a call is open while unanswered, or claimed but not relieved long after the claimer
    # should have arrived (it was lost on the way): then the station is still to be taken
    calls, answered = s.call_ep[i], s.answered_ep[i]
    open_mask = calls > answered
    taken = (answered >= calls) & (s.arrived_ep[i] < calls)   # claimed, no ARRIVED heard yet
    if taken.any():  # (most steps none: then nothing can be overdue)
        open_mask |= taken & (t - s.claim_heard_s[i] > overdue_s(s.call_xy_m[i], p))
    open_calls = open_mask.nonzero()[0]
    if open_calls.size:
        c = int(open_calls[np.lexsort((open_calls, s.call_ep[i, open_calls]))][0])
        s.claim_heard_s[i, c] = t
        s.relieving[i], s.relieving_ep[i], s.claim_s[i] = c, s.call_ep[i, c], t
        s.answered_ep[i, c] = s.call_ep[i, c]
        say.append(ReliefMsg(_SAY_CLAIM, int(i), c, float(s.call_ep[i, c]),
                             float(s.call_xy_m[i, c, 0]), float(s.call_xy_m[i, c, 1])))
