"""swarm-ga and its shared picture: nothing unheard, nothing beyond budget, one plan per group, re-merge."""

import dataclasses

import numpy as np
import pytest

from bridge.config import ConfigError, load_scenario
from bridge.inprocess.engine import run_inprocess
from groundsim.layout_eval import uav_components
from planner import PlannerParams, make_planner
from planner.picture import RadioBudget, enforce_budget, make_payload
from planner.swarm_ga import SwarmGAPlanner, SwarmParams
from planner.types import make_local_view, make_observation

RECORD: dict = {}


class RecordingSwarm(SwarmGAPlanner):
    """swarm-ga that records its picture and the payloads it receives (for the tests below)."""

    def __init__(self, params: PlannerParams, rng) -> None:
        super().__init__(params.swarm, rng)
        RECORD.setdefault("planners", []).append(self)
        self.log_tracks: list = []
        self.log_received: list = []

    def decide(self, obs):
        for k in range(obs.n_neighbours):
            pay = obs.neighbour_payloads[k]
            self.log_received.append((obs.local.time_s, int(obs.neighbour_ids[k]), 0 if pay is None else pay.size_bytes))
        d = super().decide(obs)
        g = self.picture.ground
        ok = np.flatnonzero(g.valid)
        self.log_tracks.append((ok.copy(), g.t[ok].copy(), g.xy[ok].copy(), g.hops[ok].copy()))
        return d


def _run(steps, **sets):
    RECORD.clear()
    over = {"planner.kind": "tests.planner.test_swarm_ga:RecordingSwarm", "steps": steps, "output.plots": False,
            "output.record_stride": 1, "seed": 3}
    over.update(sets)
    sc = load_scenario("scenarios/paper_boids.yaml", over)
    return sc, run_inprocess(sc), RECORD["planners"]


def test_picture_holds_only_what_some_uav_heard_when_it_was_observed():
    sc, res, planners = _run(120)
    radio = sc.uav.radio_range_m
    checked = 0
    for p in planners:
        for ids, t_obs, xy, _hops in p.log_tracks:
            for a, t, q in zip(ids, t_obs, xy):
                step = int(round(t))
                if step == 0:
                    continue  # initial positions are not in the trajectory file
                g = res.ground_xy[step - 1].astype(np.float64)  # the state the step-`step` views were built on
                u = res.uav_xy[step - 1].astype(np.float64)
                assert np.min(np.hypot(*(u - g[a]).T)) <= radio + 1e-3, (a, t)  # within R of some UAV then
                assert np.allclose(q, g[a], atol=1e-3)  # and it is what was heard, not truth of later
                checked += 1
    assert checked > 1000


def test_received_payloads_never_exceed_the_budget():
    budget = 250.0
    _sc, _res, planners = _run(80, **{"sitl.radio.budget_bytes_s": budget})
    per_sender: dict = {}
    for p in planners:
        for t, sender, size in p.log_received:
            per_sender.setdefault((p.picture.uav_id, sender), []).append((t, size))
    assert per_sender
    for rows in per_sender.values():
        total = 0
        for t, size in sorted(rows):
            total += size
            assert total <= budget * (t + 1) + 1e-9
    assert any(size > 0 for rows in per_sender.values() for _, size in rows)


def test_zero_budget_means_only_own_hearing():
    _sc, _res, planners = _run(40, **{"sitl.radio.budget_bytes_s": 0.0})
    for p in planners:
        for _ids, _t, _xy, hops in p.log_tracks:
            assert (hops == 0).all()


def test_enforce_budget_cuts_to_the_bucket():
    b = RadioBudget(100.0, burst_s=2.0)
    ids = np.arange(10)
    pay = make_payload((ids, np.zeros((10, 2)), np.zeros((10, 2)), np.zeros(10), np.zeros(10, np.int64)))
    sent = [enforce_budget(pay, b, float(t)).size_bytes for t in range(6)]
    assert sent == [80, 80, 130, 80, 130, 80]  # header 30 B + 50 B per track; unused bytes carry over
    assert all(sum(sent[: t + 1]) <= 100.0 * (t + 1) for t in range(6))


def _views(positions, t, ground_xy):
    out = []
    for i, pos in enumerate(positions):
        d = np.hypot(*(ground_xy - pos).T)
        near = np.flatnonzero(d <= 300.0)
        out.append(make_local_view(i, t, float(t), pos, np.zeros(2), ground_xy[near], np.zeros((len(near), 2)),
                                   near, 300.0, 1000.0, 1.0))
    return out


def _exchange(planners, positions, t, ground_xy, linked):
    views = _views(positions, t, ground_xy)
    casts = [p.broadcast(v) for p, v in zip(planners, views)]
    return [p.decide(make_observation(v, [casts[j] for j in range(len(casts)) if j != i and linked(i, j)]))
            for i, (p, v) in enumerate(zip(planners, views))]


def test_same_inputs_same_plan():
    ground = np.random.default_rng(0).uniform(0, 1000, (100, 2))
    pos = np.array([[350.0, 350], [350, 650], [650, 650], [650, 350]])
    a = [SwarmGAPlanner(SwarmParams(), np.random.default_rng(42 + i)) for i in range(4)]
    b = [SwarmGAPlanner(SwarmParams(), np.random.default_rng(42 + i)) for i in range(4)]
    for t in range(30):
        da = _exchange(a, pos, t, ground, lambda i, j: True)
        db = _exchange(b, pos, t, ground, lambda i, j: True)
        for x, y in zip(da, db):
            assert np.array_equal(x.velocity_xy_m_s, y.velocity_xy_m_s)
    assert np.array_equal(a[0].plans[0].xy_m, b[0].plans[0].xy_m)
    # and within one group every UAV flies the leader's one plan
    for p in a:
        assert p._group(p.picture.uav_id, 29.0)[0] == 0
        assert p.plans[0].time_s == a[0].plans[0].time_s
        assert np.array_equal(p.plans[0].xy_m, a[0].plans[0].xy_m)


def test_split_group_elects_two_leaders_then_re_merges():
    ground = np.random.default_rng(1).uniform(0, 1000, (100, 2))
    pos = np.array([[350.0, 350], [350, 650], [650, 650], [650, 350]])
    ps = [SwarmGAPlanner(SwarmParams(), np.random.default_rng(i)) for i in range(4)]
    side = lambda i: i in (0, 1)  # noqa: E731
    for t in range(20):
        _exchange(ps, pos, t, ground, lambda i, j: True)
    assert [p.last_group for p in ps] == [(0, 1, 2, 3)] * 4
    for t in range(20, 50):  # the radio between {0,1} and {2,3} is cut
        _exchange(ps, pos, t, ground, lambda i, j: side(i) == side(j))
    assert [p.last_group for p in ps] == [(0, 1), (0, 1), (2, 3), (2, 3)]
    assert ps[2].plans[2].ids == (2, 3) and ps[3].plans[2].time_s == ps[2].plans[2].time_s
    for t in range(50, 70):  # restored
        _exchange(ps, pos, t, ground, lambda i, j: True)
    assert [p.last_group for p in ps] == [(0, 1, 2, 3)] * 4
    lead = ps[0].plans[0]
    assert lead.ids == (0, 1, 2, 3)
    for p in ps:
        assert p.plans[0].time_s == lead.time_s


def test_oracle_is_refused_where_no_truth_exists():
    with pytest.raises(ConfigError, match="oracle"):
        load_scenario("scenarios/paper_boids.yaml", {"planner.kind": "oracle", "engine": "sitl"})
    with pytest.raises(ValueError, match="centralized"):
        make_planner(PlannerParams(kind="oracle"), np.random.default_rng(0))


def test_oracle_and_swarm_ga_are_deterministic():
    for kind in ("oracle", "swarm-ga"):
        sc = load_scenario("scenarios/paper_boids.yaml", {"planner.kind": kind, "steps": 60, "output.plots": False})
        a, b = run_inprocess(sc), run_inprocess(sc)
        assert np.array_equal(a.largest, b.largest) and np.array_equal(a.uav_xy, b.uav_xy)


def _fly(planners, pos, ground, steps, t0=0, linked=None):
    """Closed loop: each step the UAVs decide and move; the radio links UAVs within R (or ``linked``)."""
    for t in range(t0, t0 + steps):
        near = lambda i, j, p=pos: np.hypot(*(p[i] - p[j])) <= 300.0  # noqa: E731
        dec = _exchange(planners, pos, t, ground, linked or near)
        pos = pos + np.array([d.velocity_xy_m_s for d in dec])
    return pos


def _two_clumps():
    rng = np.random.default_rng(5)
    return np.vstack([rng.normal([150.0, 500.0], 8.0, (50, 2)), rng.normal([850.0, 500.0], 8.0, (50, 2))])


def test_split_penalty_keeps_the_uavs_in_radio_contact():
    """boids run: without w_split the UAVs fan out of radio range at once; with it they stay one radio group."""

    def split_share(w_split):
        sc = load_scenario("scenarios/paper_boids.yaml", {
            "planner.kind": "swarm-ga", "steps": 300, "output.plots": False, "output.record_stride": 1, "seed": 3,
            "planner.swarm.search.w_split": w_split, "planner.swarm.search.w_stretch": w_split / 100.0,
            "planner.swarm.search.split_margin_m": 20.0})
        u = run_inprocess(sc).uav_xy.astype(np.float64)
        return float(np.mean(uav_components(u, sc.uav.radio_range_m, np.arange(u.shape[1])) > 1))

    assert split_share(0.0) > 0.5
    assert split_share(5.0) == 0.0


def test_split_group_flies_back_and_re_merges():
    """Groups {0,1} and {2,3}, out of radio range over their own clumps, find each other again (rejoin)."""
    ground = _two_clumps()
    pos = np.array([[150.0, 450], [150, 550], [850, 450], [850, 550]])

    def run(rejoin):
        search = dataclasses.replace(SwarmParams().search, w_split=2.0, w_stretch=0.02, split_bridged=True)
        params = SwarmParams(rejoin=rejoin, uav_keep_s=3000.0, search=search)
        ps = [SwarmGAPlanner(params, np.random.default_rng(i)) for i in range(4)]
        p = _fly(ps, pos, ground, 3, linked=lambda i, j: True)  # they knew each other once
        p = _fly(ps, p, ground, 10, t0=3, linked=lambda i, j: (i < 2) == (j < 2))  # then the radio split them
        assert [q.last_group for q in ps] == [(0, 1), (0, 1), (2, 3), (2, 3)]
        _fly(ps, p, ground, 200, t0=13)
        return [q.last_group for q in ps]

    assert run(rejoin=False) == [(0, 1), (0, 1), (2, 3), (2, 3)]  # on its own a part never looks for the other
    assert run(rejoin=True) == [(0, 1, 2, 3)] * 4


def test_known_layout_flies_newer_plan_targets_and_keeps_later_states():
    """A UAV named in a plan newer than its last heard state is believed at its target; one heard
    after the plan at its own predicted state; the UAV itself never at a plan's target."""
    from planner.picture_memory import SharedPicture
    from planner.swarm_ga import Plan

    p = SwarmGAPlanner(SwarmParams(), np.random.default_rng(0))
    p.picture = SharedPicture(0, 1000.0)
    for uav, t in ((0, 10.0), (1, 10.0), (2, 30.0)):  # states heard at t (s), still (no velocity)
        p.picture.merge_sender_state(uav, (100.0 * (uav + 1), 50.0), (0.0, 0.0), t)
    p.plans[0] = Plan(0, 20.0, (0, 1, 2), np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]))
    p.plans[5] = Plan(5, 15.0, (1, 3), np.array([[7.0, 8.0], [9.0, 9.0]]))  # older for UAV 1; UAV 3 unknown
    ids, xy = p._known_layout(31.0)
    assert ids.tolist() == [0, 1, 2]
    assert xy.tolist() == [[100.0, 50.0], [3.0, 4.0], [300.0, 50.0]]
    p.plans[0] = Plan(0, 25.0, (0, 1), np.array([[1.0, 2.0], [11.0, 12.0]]))  # a new plan object: re-read
    p._cache = None
    assert p._known_layout(31.0)[1].tolist() == [[100.0, 50.0], [11.0, 12.0], [300.0, 50.0]]
