"""Planners: decentralized by construction; the paper's GA and mobility behave as described."""

import numpy as np
import pytest

from groundsim.telemetry import agents_in_range
from planner import GAParams, PlannerParams, make_planner
from planner.mobility import PAPER_BOUNDS, uav_velocity
from planner.types import UavBroadcast, make_local_view, make_observation

R = 300.0


def _observation(uav_xy, ground_xy, ground_vel, others_xy, step=0):
    """Build UAV 0's observation exactly as the engines do: range filter, own view, radio within R."""
    heard = agents_in_range(ground_xy, uav_xy, R)
    view = make_local_view(0, step, float(step), uav_xy, np.zeros(2), ground_xy[heard], ground_vel[heard],
                           heard, R, 1000.0, 1.0)
    received = [
        UavBroadcast(j + 1, p, np.zeros(2), coverage=int(len(agents_in_range(ground_xy, p, R))))
        for j, p in enumerate(others_xy) if np.hypot(*(p - uav_xy)) <= R
    ]
    return make_observation(view, received)


@pytest.mark.parametrize("kind", ["paper-ga", "static", "relay"])
def test_decision_ignores_everything_out_of_range(kind):
    rng = np.random.default_rng(0)
    uav = np.array([500.0, 500.0])
    ground = rng.uniform(0, 1000, size=(200, 2))
    vel = rng.normal(size=(200, 2))
    others = np.array([[500.0, 750.0], [900.0, 950.0]])  # one in range, one far
    far_g = np.hypot(*(ground - uav).T) > R
    moved_ground = ground.copy()
    moved_ground[far_g] = rng.uniform(0, 1000, size=(far_g.sum(), 2))
    moved_ground[far_g & (np.hypot(*(moved_ground - uav).T) <= R)] = [0.0, 0.0]  # keep them out of range
    moved_vel = vel.copy()
    moved_vel[far_g] *= -7.0
    moved_others = np.array([[500.0, 750.0], [50.0, 20.0]])

    a = make_planner(PlannerParams(kind=kind), np.random.default_rng(42))
    b = make_planner(PlannerParams(kind=kind), np.random.default_rng(42))
    for step in range(35):  # several GA windows
        da = a.decide(_observation(uav, ground, vel, others, step))
        db = b.decide(_observation(uav, moved_ground, moved_vel, moved_others, step))
        np.testing.assert_array_equal(da.velocity_xy_m_s, db.velocity_xy_m_s)


def test_observation_is_a_frozen_copy():
    ground = np.array([[510.0, 500.0]])
    obs = _observation(np.array([500.0, 500.0]), ground, np.zeros((1, 2)), np.zeros((0, 2)))
    ground[0] = [0.0, 0.0]  # the world changes afterwards...
    assert obs.local.ground_xy_m[0, 0] == 510.0  # ...the planner's copy does not
    with pytest.raises(ValueError):
        obs.local.ground_xy_m[0, 0] = 1.0  # and the planner cannot write into it


def test_planner_factory_takes_no_world():
    import inspect

    assert list(inspect.signature(make_planner).parameters) == ["params", "rng"]


def test_velocity_has_the_speed_gene_magnitude_and_points_at_the_ground_centroid():
    genes = np.array([3.0, 0.0, 0.5, 0.0, 0.0, 1.0])  # only air-ground cohesion
    ground = np.array([[600.0, 500.0], [600.0, 520.0]])
    v = uav_velocity(np.array([500.0, 510.0]), np.zeros(2), genes, ground, np.zeros((2, 2)),
                     np.zeros((0, 2)), np.zeros((0, 2)), R, 30.0)
    np.testing.assert_allclose(v, [3.0, 0.0])
    hover = uav_velocity(np.array([500.0, 510.0]), np.ones(2), np.r_[0.0, genes[1:]], ground,
                         np.zeros((2, 2)), np.zeros((0, 2)), np.zeros((0, 2)), R, 30.0)
    np.testing.assert_allclose(hover, [0.0, 0.0])


def test_ga_active_chromosome_stays_in_bounds_and_evolves():
    planner = make_planner(PlannerParams(ga=GAParams(window_steps=5)), np.random.default_rng(1))
    rng = np.random.default_rng(2)
    ground = rng.uniform(0, 1000, size=(100, 2))
    first = planner.active_genes
    for step in range(50):
        d = planner.decide(_observation(np.array([500.0, 500.0]), ground, np.zeros((100, 2)), np.zeros((0, 2)), step))
        assert np.all(d.genes >= PAPER_BOUNDS[:, 0]) and np.all(d.genes <= PAPER_BOUNDS[:, 1])
        assert np.hypot(*d.velocity_xy_m_s) <= d.genes[0] + 1e-9
    assert planner.generations == 10
    assert not np.array_equal(first, planner.active_genes)


def test_ga_uav_moves_towards_a_cluster_it_partly_hears():
    # A cluster at the edge of the UAV's range: the GA should learn to fly to it.
    rng = np.random.default_rng(5)
    cluster = np.array([800.0, 500.0]) + rng.normal(0, 15, size=(40, 2))
    start_heard = len(agents_in_range(cluster, np.array([500.0, 500.0]), R))
    assert start_heard < 30
    planner = make_planner(PlannerParams(ga=GAParams(window_steps=5)), np.random.default_rng(3))
    pos, vel = np.array([500.0, 500.0]), np.zeros(2)
    for step in range(150):
        heard = agents_in_range(cluster, pos, R)
        view = make_local_view(0, step, float(step), pos, vel, cluster[heard], np.zeros((len(heard), 2)),
                               heard, R, 1000.0, 1.0)
        vel = planner.decide(make_observation(view, [])).velocity_xy_m_s
        pos = pos + vel
    # The fitness saturates once every agent is within R, so "covered" is the goal, not "on top".
    assert len(agents_in_range(cluster, pos, R)) == 40


def test_relay_never_breaks_an_existing_link_and_hovers_with_nothing_to_gain():
    from planner.relay import RelayParams, RelayPlanner

    planner = RelayPlanner(RelayParams())
    uav = np.array([500.0, 500.0])
    # Agents lie east, beyond a neighbour that sits west at exactly R: moving east would break it.
    ground = np.array([[500.0, 790.0], [505.0, 795.0]])
    obs = _observation(uav, ground, np.zeros((2, 2)), np.array([[500.0, 200.0]]))
    v = planner.decide(obs).velocity_xy_m_s
    assert v[1] <= 1e-9  # never east, away from the neighbour at the edge of range
    alone = planner.decide(_observation(uav, np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2))))
    np.testing.assert_array_equal(alone.velocity_xy_m_s, [0.0, 0.0])


def test_relay_follows_agents_leaving_its_range_when_free():
    from planner.relay import RelayParams, RelayPlanner

    planner = RelayPlanner(RelayParams())
    uav = np.array([500.0, 500.0])
    ground = np.array([[500.0, 790.0], [505.0, 795.0]])
    eastward = np.array([[0.0, 3.0], [0.0, 3.0]])  # they will be out of range within 5 s
    v = planner.decide(_observation(uav, ground, eastward, np.zeros((0, 2)))).velocity_xy_m_s
    assert v[1] > 0.5  # follows them east


@pytest.mark.parametrize("kind", ["paper-ga", "static", "relay"])
def test_garbled_reports_never_reach_a_planner(kind):
    ground = np.array([[510.0, 500.0], [np.nan, 500.0], [520.0, 505.0], [530.0, 500.0]])
    vel = np.array([[0.0, 1.0], [0.0, 0.0], [np.inf, 0.0], [0.0, 0.0]])
    view = make_local_view(0, 0, 0.0, [500.0, 500.0], [0.0, 0.0], ground, vel, np.arange(4), R, 1000.0, 1.0)
    assert view.ground_ids.tolist() == [0, 3]
    bad = UavBroadcast(1, np.array([np.nan, 0.0]), np.zeros(2), coverage=3)
    good = UavBroadcast(2, np.array([500.0, 700.0]), np.zeros(2), coverage=3)
    obs = make_observation(view, [bad, good])
    assert obs.neighbour_ids.tolist() == [2]
    planner = make_planner(PlannerParams(kind=kind), np.random.default_rng(0))
    for _ in range(12):
        assert np.all(np.isfinite(planner.decide(obs).velocity_xy_m_s))
    with pytest.raises(ValueError, match="not finite"):
        make_local_view(0, 0, 0.0, [np.nan, 500.0], [0.0, 0.0], ground, vel, np.arange(4), R, 1000.0, 1.0)


def test_views_built_at_once_share_no_memory_between_uavs():
    """Each UAV's arrays are its own: nothing reachable from one view (not even through ``.base``)
    holds another UAV's state or agents it did not hear."""
    from groundsim.telemetry import hearing
    from planner.types import make_local_views

    rng = np.random.default_rng(0)
    ground, vel = rng.uniform(0, 1000, (100, 2)), rng.normal(0, 1, (100, 2))
    uavs = np.array([[200.0, 200.0], [800.0, 200.0], [200.0, 800.0], [800.0, 800.0]])
    views = make_local_views(3, 3.0, uavs, np.zeros((4, 2)), ground, vel, hearing(ground, uavs, R), R, 1000.0, 1.0)
    for i, v in enumerate(views):
        arrays = (v.position_xy_m, v.velocity_xy_m_s, v.ground_xy_m, v.ground_velocity_xy_m_s, v.ground_ids)
        # everything a view can reach is its own values: own state and the agents it heard, no more
        own = np.concatenate([v.position_xy_m, v.velocity_xy_m_s, v.ground_xy_m.ravel(),
                              v.ground_velocity_xy_m_s.ravel()])
        for a in arrays:
            assert not a.flags.writeable
            reach = a if a.base is None else a.base
            assert not reach.flags.writeable
            if a.dtype == np.float64:
                assert reach.size <= own.size and np.isin(reach.ravel(), own).all()
            else:
                assert reach.size == v.ground_ids.size
        np.testing.assert_array_equal(v.position_xy_m, uavs[i])
        assert np.all(np.hypot(*(v.ground_xy_m - uavs[i]).T) <= R)
