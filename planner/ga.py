"""GA operators as small pure functions on ``(P, G)`` population arrays with an explicit rng.

Shapes: a population is ``(P, G)`` float64 (P individuals, G genes); fitness is ``(P,)``; bounds are
``(G, 2)`` rows of (low, high). Every function returns new arrays and never touches its inputs.
"""

from __future__ import annotations

import numpy as np


def random_population(bounds: np.ndarray, size: int, rng: np.random.Generator) -> np.ndarray:
    """``(size, G)`` individuals drawn uniformly within ``bounds``."""
    low, high = bounds[:, 0], bounds[:, 1]
    return low + (high - low) * rng.random((size, bounds.shape[0]))


def sel_tournament(
    pop: np.ndarray, fitness: np.ndarray, k: int, rng: np.random.Generator, size: int
) -> np.ndarray:
    """Tournament selection: ``size`` winners, each the fittest of ``k`` drawn with replacement.

    Ties go to the lowest index among the drawn (deterministic for a given rng).

    Returns:
        ``(size, G)`` selected individuals (copies).
    """
    contenders = rng.integers(0, pop.shape[0], size=(size, k))
    best = contenders[np.arange(size), np.argmax(fitness[contenders], axis=1)]
    return pop[best].copy()


def cx_one_point(parents: np.ndarray, rng: np.random.Generator, prob: float = 1.0) -> np.ndarray:
    """One-point crossover of consecutive pairs (0,1), (2,3), ...: swap the tails after a cut.

    With probability ``prob`` a pair is crossed; the cut is uniform in 1..G-1. An odd last
    individual passes unchanged.

    Returns:
        ``(P, G)`` offspring.
    """
    children = parents.copy()
    n_pairs = parents.shape[0] // 2
    n_genes = parents.shape[1]
    if n_pairs == 0 or n_genes < 2:
        return children
    cross = rng.random(n_pairs) < prob
    cuts = rng.integers(1, n_genes, size=n_pairs)
    tail = np.arange(n_genes)[None, :] >= cuts[:, None]
    swap = tail & cross[:, None]
    a = parents[0 : 2 * n_pairs : 2]
    b = parents[1 : 2 * n_pairs : 2]
    children[0 : 2 * n_pairs : 2] = np.where(swap, b, a)
    children[1 : 2 * n_pairs : 2] = np.where(swap, a, b)
    return children


def mut_gaussian(
    pop: np.ndarray, bounds: np.ndarray, rng: np.random.Generator, sigma: float, prob: float
) -> np.ndarray:
    """Gaussian mutation, each gene with probability ``prob``, clipped to ``bounds``.

    Args:
        sigma: standard deviation as a fraction of each gene's range (0.1 = 10% of high - low).
        prob: per-gene mutation probability.
    """
    span = bounds[:, 1] - bounds[:, 0]
    mask = rng.random(pop.shape) < prob
    noise = rng.normal(0.0, 1.0, size=pop.shape) * (sigma * span)[None, :]
    return np.clip(pop + mask * noise, bounds[:, 0], bounds[:, 1])


def next_generation(
    pop: np.ndarray,
    fitness: np.ndarray,
    bounds: np.ndarray,
    rng: np.random.Generator,
    *,
    tournament_size: int,
    elite: int,
    crossover_prob: float,
    mutation_prob: float,
    mutation_sigma: float,
) -> np.ndarray:
    """One generation: keep the ``elite`` best unchanged (best first), then tournament, crossover, mutation.

    Returns:
        ``(P, G)`` new population; row 0 is the best individual of ``pop``.
    """
    size = pop.shape[0]
    order = np.argsort(-fitness, kind="stable")
    elites = pop[order[:elite]].copy()
    parents = sel_tournament(pop, fitness, tournament_size, rng, size - elite)
    offspring = mut_gaussian(cx_one_point(parents, rng, crossover_prob), bounds, rng, mutation_sigma, mutation_prob)
    return np.vstack([elites, offspring])
