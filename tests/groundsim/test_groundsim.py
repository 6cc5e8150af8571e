"""Ground swarm: cell-grid forces match brute force; boundary, speed and seeding behave."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundsim import _kernels, boids


def _random_swarm(rng, n, field=1000.0, clustered=False):
    if clustered:
        pos = rng.normal(field / 2, 15.0, size=(n, 2)).clip(0, field)
    else:
        pos = rng.uniform(0, field, size=(n, 2))
    vel = rng.normal(0, 1.0, size=(n, 2))
    return pos, vel


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 150),
    neighbourhood=st.sampled_from(["vision", "global"]),
    angle=st.sampled_from([360.0, 270.0, 120.0]),
    vision=st.floats(5.0, 120.0),
    safe=st.floats(0.0, 40.0),
    clustered=st.booleans(),
)
def test_grid_forces_match_bruteforce(seed, n, neighbourhood, angle, vision, safe, clustered):
    rng = np.random.default_rng(seed)
    pos, vel = _random_swarm(rng, n, clustered=clustered)
    params = boids.GroundParams(n_agents=n, neighbourhood=neighbourhood, vision_angle_deg=angle,
                                vision_distance_m=vision, safe_distance_m=safe)
    fast = boids.boids_forces(pos, vel, params)
    slow = boids.boids_forces_bruteforce(pos, vel, params)
    for a, b in zip(fast, slow):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)


def test_cohesion_pulls_isolated_pair_together():
    pos = np.array([[100.0, 100.0], [120.0, 100.0], [900.0, 900.0]])
    vel = np.zeros((3, 2))
    c, a, s = boids.boids_forces(pos, vel, boids.GroundParams(n_agents=3))
    np.testing.assert_allclose(c[0], [20.0, 0.0])
    np.testing.assert_allclose(c[1], [-20.0, 0.0])
    np.testing.assert_allclose(c[2], [0.0, 0.0])  # nobody within v_d = 30
    np.testing.assert_allclose(s, 0.0)  # 20 m apart is beyond SD_G = 10


def test_bounce_back_keeps_agents_on_field_and_reflects_velocity():
    pos = np.array([[0.5, 500.0], [999.5, 500.0], [500.0, 0.2]])
    vel = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0]])
    p, v = boids.integrate(pos, vel, 1.0, 1000.0)
    assert np.all((p >= 0) & (p <= 1000))
    np.testing.assert_allclose(p, [[0.5, 500.0], [999.5, 500.0], [500.0, 0.8]])
    np.testing.assert_allclose(v, -vel)


@pytest.mark.parametrize("model", ["boids", "random_walk"])
@pytest.mark.parametrize("neighbourhood", ["vision", "global"])
def test_many_steps_stay_on_field_and_under_speed_limit(model, neighbourhood):
    params = boids.GroundParams(model=model, neighbourhood=neighbourhood)
    rng = np.random.default_rng(3)
    state = boids.initial_state(params, rng)
    for _ in range(400):
        state = boids.step(state, params, rng)
        speed = np.hypot(*state.velocity_m_s.T)
        assert np.all(speed <= params.max_speed_m_s + 1e-9)
        assert np.all((state.position_m >= 0) & (state.position_m <= params.field_size_m))
    if model == "random_walk":
        np.testing.assert_allclose(speed, params.max_speed_m_s)


def test_global_cohesion_clumps_the_swarm_and_vision_does_not():
    spreads = {}
    for neighbourhood in ("vision", "global"):
        params = boids.GroundParams(neighbourhood=neighbourhood)
        rng = np.random.default_rng(7)
        state = boids.initial_state(params, rng)
        for _ in range(1500):
            state = boids.step(state, params, rng)
        spreads[neighbourhood] = float(np.linalg.norm(state.position_m - state.position_m.mean(0), axis=1).mean())
    assert spreads["global"] < 0.5 * spreads["vision"]


def test_step_is_seeded_and_does_not_mutate_input():
    params = boids.GroundParams(model="random_walk")
    s0 = boids.initial_state(params, np.random.default_rng(11))
    before = s0.position_m.copy()
    a = boids.step(s0, params, np.random.default_rng(5))
    b = boids.step(s0, params, np.random.default_rng(5))
    c = boids.step(s0, params, np.random.default_rng(6))
    np.testing.assert_array_equal(s0.position_m, before)
    np.testing.assert_array_equal(a.position_m, b.position_m)
    assert not np.array_equal(a.position_m, c.position_m)


def test_two_phase_update_is_order_independent():
    params = boids.GroundParams()
    rng = np.random.default_rng(2)
    state = boids.initial_state(params, rng)
    perm = np.random.default_rng(9).permutation(params.n_agents)
    shuffled = dataclasses.replace(state, position_m=state.position_m[perm], velocity_m_s=state.velocity_m_s[perm])
    a = boids.step(state, params, rng)
    b = boids.step(shuffled, params, rng)
    np.testing.assert_allclose(a.position_m[perm], b.position_m, atol=1e-12)


def test_bad_model_name_is_refused():
    with pytest.raises(ValueError, match="model"):
        boids.GroundParams(model="flock")


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 300), speed=st.floats(0.1, 20.0))
def test_fused_boids_move_is_bit_identical_to_velocity_then_integrate(seed, n, speed):
    """The compiled fused step must give the very numbers of the numpy reference (the pinned runs rely
    on it), including agents over the speed limit and agents bouncing off every edge."""
    rng = np.random.default_rng(seed)
    params = boids.GroundParams(n_agents=n, max_speed_m_s=speed)
    pos = rng.uniform(-5.0, params.field_size_m + 5.0, (n, 2)).clip(0.0, params.field_size_m)
    vel = rng.normal(0.0, 2.0 * speed, (n, 2))
    forces = [rng.normal(0.0, 5.0, (n, 2)) for _ in range(3)]
    ref_v = boids.boids_velocity(vel, *forces, params)
    ref_p, ref_v = boids.integrate(pos, ref_v, params.dt_s, params.field_size_m)
    p, v = _kernels.boids_move(pos, vel, *forces, params.cohesion_weight, params.alignment_weight,
                               params.separation_weight, params.max_speed_m_s, params.dt_s, params.field_size_m)
    assert p.tobytes() == ref_p.tobytes() and v.tobytes() == ref_v.tobytes()
