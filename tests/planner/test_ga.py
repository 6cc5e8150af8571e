"""GA operators: pure functions on (P, G) arrays with explicit rng."""

import numpy as np
import pytest

from planner import ga
from planner.mobility import PAPER_BOUNDS


@pytest.fixture
def rng():
    return np.random.default_rng(123)


def test_random_population_within_paper_bounds(rng):
    pop = ga.random_population(PAPER_BOUNDS, 50, rng)
    assert pop.shape == (50, 6)
    assert np.all(pop >= PAPER_BOUNDS[:, 0]) and np.all(pop <= PAPER_BOUNDS[:, 1])
    assert np.all(pop[:, 5] >= 0.5)  # separation weight is never below 0.5


def test_tournament_of_everyone_returns_the_best(rng):
    pop = np.arange(20.0).reshape(10, 2)
    fit = np.array([3, 1, 4, 1, 5, 9, 2, 6, 5, 3], dtype=float)
    sel = ga.sel_tournament(pop, fit, k=200, rng=rng, size=7)
    np.testing.assert_array_equal(sel, np.tile(pop[5], (7, 1)))


def test_tournament_prefers_fitter_individuals(rng):
    pop = np.arange(100.0)[:, None]
    fit = np.arange(100.0)
    sel = ga.sel_tournament(pop, fit, k=3, rng=rng, size=5000)
    assert sel.mean() > 65  # uniform random would give ~49.5; k=3 gives ~74


def test_one_point_crossover_swaps_tails_and_keeps_columns(rng):
    parents = np.vstack([np.zeros(6), np.ones(6)] * 10)
    children = ga.cx_one_point(parents, rng, prob=1.0)
    np.testing.assert_array_equal(children.sum(axis=0), parents.sum(axis=0))
    for a, b in zip(children[0::2], children[1::2]):
        np.testing.assert_array_equal(a + b, np.ones(6))
        cut = int(np.argmax(a != 0))
        assert 1 <= cut <= 5 and np.all(a[cut:] == 1) and np.all(a[:cut] == 0)
    np.testing.assert_array_equal(ga.cx_one_point(parents, rng, prob=0.0), parents)


def test_mutation_respects_bounds_and_probability(rng):
    pop = ga.random_population(PAPER_BOUNDS, 400, rng)
    same = ga.mut_gaussian(pop, PAPER_BOUNDS, rng, sigma=0.5, prob=0.0)
    np.testing.assert_array_equal(same, pop)
    mutated = ga.mut_gaussian(pop, PAPER_BOUNDS, rng, sigma=2.0, prob=0.5)
    assert np.all(mutated >= PAPER_BOUNDS[:, 0]) and np.all(mutated <= PAPER_BOUNDS[:, 1])
    changed = np.mean(mutated != pop)
    assert 0.4 < changed < 0.6


def test_next_generation_keeps_the_elite_first_and_never_mutates_input(rng):
    pop = ga.random_population(PAPER_BOUNDS, 50, rng)
    fit = rng.random(50)
    before = pop.copy()
    new = ga.next_generation(pop, fit, PAPER_BOUNDS, rng, tournament_size=3, elite=2,
                             crossover_prob=0.9, mutation_prob=0.5, mutation_sigma=0.3)
    np.testing.assert_array_equal(pop, before)
    assert new.shape == pop.shape
    order = np.argsort(-fit)
    np.testing.assert_array_equal(new[0], pop[order[0]])
    np.testing.assert_array_equal(new[1], pop[order[1]])


def _next_generation_by_operators(pop, fitness, bounds, rng, *, tournament_size, elite, crossover_prob,
                                  mutation_prob, mutation_sigma):
    """The generation as the composition of the three operators (what the compiled pass must equal)."""
    order = np.argsort(-fitness, kind="stable")
    parents = ga.sel_tournament(pop, fitness, tournament_size, rng, pop.shape[0] - elite)
    offspring = ga.mut_gaussian(ga.cx_one_point(parents, rng, crossover_prob), bounds, rng, mutation_sigma, mutation_prob)
    return np.vstack([pop[order[:elite]], offspring])


@pytest.mark.parametrize("size,elite,k,genes", [(50, 1, 3, 6), (7, 2, 1, 6), (10, 1, 5, 1), (2, 1, 2, 3), (31, 4, 3, 8)])
def test_next_generation_equals_the_operators_composed_bit_for_bit(size, elite, k, genes):
    """Same rng draws, same numbers: the pinned runs and every GA's reproducibility depend on it."""
    for seed in range(20):
        rng = np.random.default_rng(seed)
        bounds = np.sort(rng.uniform(-3.0, 3.0, (genes, 2)), axis=1)
        pop = bounds[:, 0] + (bounds[:, 1] - bounds[:, 0]) * rng.random((size, genes))
        fit = rng.integers(0, 4, size).astype(float)  # ties on purpose
        kw = dict(tournament_size=k, elite=elite, crossover_prob=0.6, mutation_prob=0.4, mutation_sigma=0.8)
        a = ga.next_generation(pop, fit, bounds, np.random.default_rng(seed + 100), **kw)
        b = _next_generation_by_operators(pop, fit, bounds, np.random.default_rng(seed + 100), **kw)
        assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("seed", range(20))
def test_fused_shadow_step_and_command_is_the_two_calls_bit_for_bit(seed):
    """The GA's one-call step must move the shadows and command the UAV exactly as the two calls do."""
    from planner import mobility

    r = np.random.default_rng(seed)
    p, k, m = int(r.integers(2, 60)), int(r.integers(0, 40)), int(r.integers(0, 5))
    pos, vel = r.uniform(0, 1000, (p, 2)), r.uniform(-10, 10, (p, 2))
    genes = ga.random_population(PAPER_BOUNDS, p, r)
    g_xy, g_vel = r.uniform(0, 1000, (k, 2)), r.uniform(-3, 3, (k, 2))
    n_xy, n_vel, n_cov = r.uniform(0, 1000, (m, 2)), r.uniform(-10, 10, (m, 2)), r.integers(0, 50, m)
    own, active, distinct = r.uniform(-10, 1000, 4), int(r.integers(p)), bool(seed % 2)
    args = (g_xy, g_vel, n_xy, n_vel, n_cov, 300.0, 30.0, 1.0, distinct)
    pos2, vel2 = pos.copy(), vel.copy()
    fitness = r.uniform(0, 50, p)
    fitness2 = fitness.copy()
    cmd, active_genes = mobility.shadow_step_and_command(pos, vel, genes, active, own[:2], own[2:], *args, fitness)
    fitness2 += mobility.shadow_step(pos2, vel2, genes, *args)
    cmd2 = mobility.uav_velocity(own[:2], own[2:], genes[active], g_xy, g_vel, n_xy, n_vel, 300.0, 30.0)
    assert fitness.tobytes() == fitness2.tobytes() and cmd.tobytes() == cmd2.tobytes()
    assert active_genes.tobytes() == genes[active].tobytes() and active_genes.base is not genes
    assert pos.tobytes() == pos2.tobytes() and vel.tobytes() == vel2.tobytes()
