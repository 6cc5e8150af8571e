"""survnet's decentralized planner `swarm-ga`: a per-UAV real-time GA over its radio group's layout.

Each UAV (docs/MODEL.md, "swarm-ga"):

1. keeps a :class:`~planner.picture_memory.SharedPicture` from its own hearing and from the
   payloads of the broadcasts it receives, and re-broadcasts it within its radio budget;
2. takes as its *group* every UAV whose state reached it (directly or relayed) within
   ``fresh_s``: exactly the UAVs it can reach over the radio, as far as it can know;
3. **agreement rule** (explicit, over the radio): the group's *leader* is its lowest id. Only the
   leader runs the GA, whose genome is the target layout of the whole group (other known UAVs
   held at their predicted positions), scored on the leader's picture with the exact metric
   (:func:`planner.layout_search.search_layout`); it re-plans every ``replan_steps`` and at once
   when the group's membership changes. The plan (leader, time, one target per member) travels
   hop by hop in the payloads; each UAV flies the newest plan of *its* leader that names it. So
   UAVs of one group fly one plan; a lost plan message only delays it (it is repeated every
   ``plan_repeat_s``); a split group elects a leader per part; on a merge the higher-id leader
   sees the lower id, defers, and the lower re-plans for the merged group;
4. each step moves by :func:`planner.layout_search.greedy_velocity` on its own picture: the
   reachable move that best keeps the exact metric one step ahead, plus progress to its target.

Nothing forces UAV-UAV links: where the picture says ground agents bridge two UAVs the plan may
drop the direct link. Everything is deterministic given the observations and the UAV's own rng.
"""

from __future__ import annotations

import bisect
import operator
from dataclasses import dataclass, field

import numpy as np

from groundsim.checks import check_fields
from planner._layout_kernels import SPLIT_OFF
from planner._picture_kernels import greedy_on_tracks, known_layout_rows, track_snapshot
from planner.explore import SeenGrid
from planner.layout_search import (
    SearchParams,
    Snapshot,
    score_weights,
    search_layout,
    split_args,
    step_candidates,
)
from planner.picture import RadioBudget
from planner.picture_memory import SharedPicture
from planner.types import Decision, LocalView, Observation, UavBroadcast, _build

_NO_XY = np.zeros((0, 2))
_NO_XY.setflags(write=False)
_SPLIT_OFF = (SPLIT_OFF, np.zeros(0, dtype=np.int64))  # greedy_on_tracks' split arguments when it is off


@dataclass(frozen=True)
class SwarmParams:
    """``planner.swarm:`` keys (metres, seconds, m/s).

    Attributes:
        replan_steps: steps between the leader's searches; max_speed_m_s: UAV speed limit.
        ground_link_range_m: L the plan is scored with (mission knowledge; not a key: the scenario
            sets it to ``network.ground_link_range_m``).
        fresh_s: a UAV heard of within this long is in the group; plan_max_age_s: older plans are ignored.
        plan_repeat_s: a plan is re-sent this often (loss robustness).
        share_age_s: tracks older than this are not re-broadcast; drop_age_s: forgotten.
        lost_age_s: tracks older than this count as lost agents (w_lost in the search).
        tau_s: damping time of the track prediction; clear_margin_m: a track predicted this far
            inside R but not heard is dropped.
        burst_s: radio token bucket depth, seconds of budget.
        uav_keep_s: other UAVs are remembered this long (at their state, or the target of the newest
            plan naming them, whichever is newer); 1500 s tuned (600 s before: boids groups forgot
            each other; 3000 s: random walk worse, see docs/MODEL.md).
        explore_cell_m, explore_tau_s: the exploration grid (planner/explore.py).
        virtual_weight: v2 (0 = off, the tuned default): a remembered UAV out of radio contact
            counts as ``virtual_weight x`` its last directly heard coverage of agents at its believed
            position, so re-joining it pays in the exact metric (its flock is no longer in the picture).
        rejoin: the search's ``w_split``/``w_stretch`` penalty (``search``) also counts remembered
            UAVs out of radio contact (at their believed positions), so a split group is pulled back
            together, and a remembered UAV believed well inside R but not heard is forgotten;
            otherwise the penalty counts the radio group only. Off by default (unproven, see MODEL.md).
        search: layout search and greedy settings.
    """

    replan_steps: int = field(default=25, metadata={"min": 1})
    max_speed_m_s: float = field(default=5.0, metadata={"min": 0.0})
    ground_link_range_m: float = field(default=30.0, metadata={"min": 0.0, "config": False})
    fresh_s: float = field(default=6.0, metadata={"min": 0.0})
    plan_max_age_s: float = field(default=80.0, metadata={"min": 0.0})
    plan_repeat_s: float = field(default=5.0, metadata={"min": 0.0})
    share_age_s: float = field(default=60.0, metadata={"min": 0.0})
    drop_age_s: float = field(default=120.0, metadata={"min": 0.0})
    lost_age_s: float = field(default=5.0, metadata={"min": 0.0})
    tau_s: float = field(default=30.0, metadata={"min": 0.1})
    clear_margin_m: float = field(default=40.0, metadata={"min": 0.0})
    burst_s: float = field(default=2.0, metadata={"min": 1.0})
    uav_keep_s: float = field(default=1500.0, metadata={"min": 0.0})
    explore_cell_m: float = field(default=100.0, metadata={"min": 1.0})
    explore_tau_s: float = field(default=300.0, metadata={"min": 0.1})
    virtual_weight: float = field(default=0.0, metadata={"min": 0.0})
    rejoin: bool = False
    search: SearchParams = field(default_factory=SearchParams)

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class Plan:
    """A group's target layout: made by ``leader`` at ``time_s``; ``ids (g,)``, ``xy_m (g, 2)``; ``hops`` travelled."""

    leader: int
    time_s: float
    ids: tuple[int, ...]
    xy_m: np.ndarray
    hops: int = 0

    def target_of(self, uav: int) -> np.ndarray | None:
        """This plan's target for ``uav``, or None if it does not name it."""
        return self.xy_m[self.ids.index(uav)] if uav in self.ids else None


class SwarmGAPlanner:
    """One UAV's `swarm-ga` planner (module doc). Built from its params and rng only."""

    def __init__(self, params: SwarmParams, rng: np.random.Generator) -> None:
        self.p = params
        self.rng = rng
        self.picture: SharedPicture | None = None
        self.budget: RadioBudget | None = None
        self.plans: dict[int, Plan] = {}
        self.last_group: tuple[int, ...] = ()
        self.sent_plan: tuple[int, float, float] = (-1, -1.0, -np.inf)  # leader, plan time, sent at
        self._cands = step_candidates(params.max_speed_m_s)
        self._cache = None
        self.coverage_heard: dict[int, int] = {}  # last coverage each UAV broadcast to us directly
        self._group_key: tuple | None = None  # the group, cached per (UAV table version, time, own id)
        self._group_ids: tuple[int, ...] = ()
        self._moving_key: tuple | None = None  # (plan, known UAV ids) the others' expected moves are for
        self._moving: tuple = ()

    # -- radio -------------------------------------------------------------------------------
    def broadcast(self, view: LocalView) -> UavBroadcast:
        """Fold own hearing into the picture; own state + as much of the picture as the budget allows."""
        if self.picture is None:
            self.picture = SharedPicture(view.uav_id, view.field_size_m, self.p.tau_s)
            self.budget = RadioBudget(view.radio_budget_bytes_s, self.p.burst_s)
            self.seen = SeenGrid(view.field_size_m, self.p.explore_cell_m, view.radio_range_m, self.p.explore_tau_s)
        now = view.time_s
        # the plan is chosen before own hearing is folded in: that writes own state alone in the UAV
        # table, and the group always holds this UAV, so its leader is the same either way
        plan = self._plan_to_send(view.uav_id, now)
        room = self.budget.allowance(now)
        payload = self.picture.observe_and_payload(now, view.position_xy_m, view.velocity_xy_m_s, view.ground_ids,
                                                   view.ground_xy_m, view.ground_velocity_xy_m_s, view.radio_range_m,
                                                   self.p.clear_margin_m, self.p.share_age_s, self.p.fresh_s, room,
                                                   plan)
        self._cache = None
        self.budget.spend(payload.size_bytes)
        if payload.plan_leader >= 0:
            self.sent_plan = (payload.plan_leader, payload.plan_t_s, now)
        # the view's own read-only arrays, as planner.types.coverage_broadcast sends them (every
        # receiver gets copies of the values alone: planner.types.make_observations_batched), in a
        # UavBroadcast built as coverage_broadcast builds it (the frozen __init__ costs 3x as much)
        return _build(UavBroadcast, (view.uav_id, view.position_xy_m, view.velocity_xy_m_s,
                                     int(view.ground_ids.shape[0]), now, payload))

    def _plan_to_send(self, me: int, now: float):
        plan = self.plans.get(self._leader(me, now)) if self.picture is not None else None
        if plan is None:
            return None
        leader, t_plan, sent_at = self.sent_plan
        if (leader, t_plan) == (plan.leader, plan.time_s) and now - sent_at < self.p.plan_repeat_s:
            return None
        return (plan.leader, plan.time_s, np.array(plan.ids), plan.xy_m, plan.hops)

    def _group(self, me: int, now: float) -> tuple[int, ...]:
        key = (self.picture.uavs.version, now, me)
        if self._group_key != key:
            ids = self.picture.uavs.alive(now, self.p.fresh_s).tolist()  # ascending, each id once
            if me not in ids:
                bisect.insort(ids, me)
            self._group_key, self._group_ids = key, tuple(ids)
        return self._group_ids

    def _leader(self, me: int, now: float) -> int:
        return self._group(me, now)[0]

    # -- decision ----------------------------------------------------------------------------
    def decide(self, obs: Observation) -> Decision:
        """Merge what was heard, re-plan if this UAV leads, then the greedy move towards its target."""
        v = obs.local
        me, now, pic = v.uav_id, v.time_s, self.picture
        pays, xy, vel = obs.neighbour_payloads, obs.neighbours_xy_m, obs.neighbours_velocity_xy_m_s
        cov, times = obs.neighbours_coverage.tolist(), obs.neighbours_time_s.tolist()
        senders = obs.neighbour_ids.tolist()  # (Python ints and floats, as int()/float())
        pic.receive_all(senders, xy, vel, times, pays)  # the picture first: plans and coverages never read it
        self.coverage_heard.update(zip(senders, cov))
        for pay in pays[:len(senders)]:  # in arrival order, as the plans were taken one reception at a time
            if pay is not None and pay.plan_leader >= 0 and self._newer_plan(pay.plan_leader, pay.plan_t_s,
                                                                              pay.plan_hops + 1):
                self.plans[pay.plan_leader] = Plan(pay.plan_leader, pay.plan_t_s, tuple(int(i) for i in pay.plan_ids),
                                                   np.array(pay.plan_xy_m), pay.plan_hops + 1)
        self._cache = None
        group = self._group(me, now)
        if self.p.rejoin or self.p.virtual_weight > 0.0:
            self._forget_absent(v, group)
        if group[0] == me:
            mine = self.plans.get(me)
            due = mine is None or now - mine.time_s >= self.p.replan_steps * v.dt_s - 1e-9
            if due or group != self.last_group or mine.ids != group:
                self._replan(v, group)
        self.last_group = group
        plan = self.plans.get(group[0])
        target = None
        if plan is not None and now - plan.time_s <= self.p.plan_max_age_s:
            target = plan.target_of(me)
        if target is None:
            target = np.asarray(v.position_xy_m, dtype=np.float64)
        out = self._step(v, plan, target)  # (vx, vy, speed): the speed gene computed with the move
        return Decision(velocity_xy_m_s=out[:2], genes=out[2:])

    def _forget_absent(self, v: LocalView, group: tuple[int, ...]) -> None:
        """Negative information: a remembered UAV believed well inside R but not heard is not there."""
        ids, xy = self._known_layout(v.time_s)
        d = np.hypot(*(xy - np.asarray(v.position_xy_m)).T)
        gone = [int(u) for u, dj in zip(ids.tolist(), d) if u not in group and dj <= v.radio_range_m - self.p.clear_margin_m]
        if gone:
            self.picture.uavs.forget(gone)
            self._cache = None

    def _newer_plan(self, leader: int, time_s: float, hops: int) -> bool:
        """A plan of ``leader`` made at ``time_s`` (s), ``hops`` away, replaces the one held (if any):
        newer, or as new over fewer hops (tested before a received plan is built: most are repeats)."""
        held = self.plans.get(leader)
        return held is None or time_s > held.time_s or (time_s == held.time_s and hops < held.hops)

    def _snapshots(self, now: float, horizons) -> list:
        return [Snapshot(*track_snapshot(*self._track_args(now, h))) for h in horizons]

    def _track_args(self, now: float, h: float) -> tuple:
        """:func:`planner._picture_kernels.track_snapshot`'s arguments: the picture ``h`` s ahead."""
        g = self.picture.ground
        virt = self._virtual(now) if self.p.virtual_weight > 0.0 else _NO_XY
        return (g.xy, g.vel, g.t, g.valid, float(now), float(self.p.drop_age_s), float(self.p.lost_age_s), float(h),
                float(self.p.tau_s), float(self.picture.field_m), virt, float(self.p.ground_link_range_m))

    def _virtual(self, now: float) -> np.ndarray:
        """``(k, 2)`` virtual agents: each remembered UAV out of contact, its coverage at its believed position."""
        group = set(self._group(self.picture.uav_id, now))
        ids, xy = self._known_layout(now)
        rows = [np.repeat(xy[j][None], int(round(self.p.virtual_weight * self.coverage_heard.get(int(u), 0))), axis=0)
                for j, u in enumerate(ids.tolist()) if u not in group]
        return np.ascontiguousarray(np.vstack(rows), dtype=np.float64) if rows else _NO_XY

    def _known_layout(self, now: float) -> tuple[np.ndarray, np.ndarray]:
        """``ids (k,)`` and positions ``(k, 2)`` (m) of the UAVs known within ``uav_keep_s``: each at its
        state predicted to ``now`` (s), or at its target in the newest held plan naming it when that
        plan is newer than its state (one compiled call, planner._picture_kernels.known_layout_rows)."""
        if self._cache is None or self._cache[0] != now:
            u = self.picture.uavs
            plan_t, plan_xy = self._plan_targets()
            ids, xy = known_layout_rows(u.xy, u.vel, u.t, u.valid, float(now), float(self.p.uav_keep_s),
                                        float(self.picture.field_m), plan_t, plan_xy)
            self._cache = (now, ids, xy)
        return self._cache[1], self._cache[2].copy()

    def _plan_targets(self) -> tuple[np.ndarray, np.ndarray]:
        """``(time (n,), target (n, 2))`` per UAV id: the newest held plan naming it (the first of equal
        times, in ``plans``' order), its time (s; -inf: none, and for this UAV itself) and its target
        (m); kept while ``plans`` holds the same plan objects (they change every few steps, not every step)."""
        held = tuple(self.plans.values())
        cached = getattr(self, "_targets_key", None)  # (None too in a planner pickled before it was kept)
        if cached is not None and len(cached[0]) == len(held) and all(map(operator.is_, cached[0], held)):
            return cached[1]
        newest: dict[int, Plan] = {}
        for pl in held:
            for u in pl.ids:
                if u not in newest or pl.time_s > newest[u].time_s:
                    newest[u] = pl
        n = max(newest, default=-1) + 1
        plan_t, plan_xy = np.full(n, -np.inf), np.zeros((n, 2))
        for u, pl in newest.items():
            if u != self.picture.uav_id:
                plan_t[u], plan_xy[u] = pl.time_s, pl.target_of(u)
        self._targets_key = (held, (plan_t, plan_xy))  # (holding the plans: their ids are not reused meanwhile)
        return plan_t, plan_xy

    def _replan(self, v: LocalView, group: tuple[int, ...]) -> None:
        sp = self.p.search
        ids, xy = self._known_layout(v.time_s)
        free = _rows_of(ids, group)
        snaps = self._snapshots(v.time_s, sp.horizons_s)
        seeds = []
        old = self.plans.get(v.uav_id)
        if old is not None:
            seed = xy.copy()
            for j, u in enumerate(ids):
                t = old.target_of(int(u))
                if t is not None:
                    seed[j] = t
            seeds.append(seed)
        u = self.picture.uavs
        known = u.alive(v.time_s, self.p.uav_keep_s)
        self.seen.see(u.xy[known], u.t[known])
        self.seen.update(v.time_s)
        best, _ = search_layout(snaps, xy, free, seeds, v.radio_range_m, v.field_size_m, sp, self.rng,
                                explore=self.seen, split_rows=self._split_rows(ids, group))
        self.plans[v.uav_id] = Plan(v.uav_id, v.time_s, tuple(int(u) for u in ids[free]), best[free].copy(), 0)

    def _step(self, v: LocalView, plan: Plan | None, target: np.ndarray) -> np.ndarray:
        """``(3,)``: the greedy velocity (m/s) on the picture one step ahead, the others flying their
        plan targets (as far as this UAV knows), then its speed: one compiled call
        (planner._picture_kernels.greedy_on_tracks)."""
        ids, xy = self._known_layout(v.time_s)  # a copy: the expected layout next step is built in it
        dt, me_id = v.dt_s, v.uav_id
        order = ids.tolist()
        key = (plan, order)  # the plan and the known UAVs change every few steps, not every step
        held = getattr(self, "_moving_key", None)  # (None too in a planner pickled before it was kept)
        if held is None or held[0] is not plan or held[1] != order:
            moving = np.zeros(len(order), dtype=np.bool_)
            plan_xy = np.zeros((len(order), 2))  # read only where moving (the kernel writes neither)
            if plan is not None:
                for j, u in enumerate(order):
                    if u != me_id and u in plan.ids:
                        moving[j] = True
                        plan_xy[j] = plan.xy_m[plan.ids.index(u)]
            self._moving_key, self._moving = key, (moving, plan_xy)
        moving, plan_xy = self._moving
        me = order.index(me_id)
        xy[me] = v.position_xy_m
        sp = self.p.search
        # the rows only matter to the w_split/w_stretch penalty (off by default)
        mode, rows = (split_args(sp, len(xy), self._split_rows(ids, self.last_group), 1)
                      if sp.w_split > 0.0 or sp.w_stretch > 0.0 else _SPLIT_OFF)
        return greedy_on_tracks(*self._track_args(v.time_s, dt), xy, moving, plan_xy, float(self.p.max_speed_m_s),
                                int(me), np.ascontiguousarray(target, dtype=np.float64), self._cands, float(dt),
                                float(v.radio_range_m), float(v.field_size_m), score_weights(sp, v.radio_range_m),
                                float(sp.progress_weight), mode, rows)

    def _split_rows(self, ids: np.ndarray, group: tuple[int, ...]) -> np.ndarray | None:
        """Rows of the known layout whose radio components the search's ``w_split`` counts (None = all)."""
        if self.p.rejoin:
            return None
        return _rows_of(ids, group)


def _rows_of(ids: np.ndarray, members: tuple[int, ...]) -> np.ndarray:
    """Positions in ``ids`` of the UAVs in ``members`` (a few UAVs: a set beats ``np.isin``)."""
    wanted = set(members)
    return np.array([j for j, u in enumerate(ids.tolist()) if u in wanted], dtype=np.int64)
