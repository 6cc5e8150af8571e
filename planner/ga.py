"""GA operators as small pure functions on ``(P, G)`` population arrays with an explicit rng.

Shapes: a population is ``(P, G)`` float64 (P individuals, G genes); fitness is ``(P,)``; bounds are
``(G, 2)`` rows of (low, high). Every function returns new arrays and never touches its inputs.
"""

from __future__ import annotations

import numpy as np
from numba import njit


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
    size, n_genes = pop.shape
    order = np.argsort(-fitness, kind="stable")
    n_off = size - elite
    # the draws of sel_tournament, cx_one_point and mut_gaussian, in their order; then one compiled
    # pass does what those three do with them (tests/planner/test_ga.py checks it equals the composition)
    contenders = rng.integers(0, size, size=(n_off, tournament_size))
    n_pairs = n_off // 2
    if n_pairs and n_genes >= 2:
        cross = rng.random(n_pairs) < crossover_prob
        cuts = rng.integers(1, n_genes, size=n_pairs)
    else:
        cross, cuts = np.zeros(0, dtype=np.bool_), np.zeros(0, dtype=np.int64)
    mask = rng.random((n_off, n_genes)) < mutation_prob
    z = rng.normal(0.0, 1.0, size=(n_off, n_genes))
    low, high = np.ascontiguousarray(bounds[:, 0]), np.ascontiguousarray(bounds[:, 1])
    return _breed(np.ascontiguousarray(pop, dtype=np.float64), np.ascontiguousarray(fitness, dtype=np.float64),
                  order, elite, contenders, cross, cuts, mask, z, mutation_sigma * (high - low), low, high)


@njit(cache=True)
def _breed(pop, fitness, order, elite, contenders, cross, cuts, mask, z, scale, low, high):
    """Elites, then tournament winners crossed in pairs and mutated, from pre-drawn randomness."""
    size, n_genes = pop.shape
    out = np.empty((size, n_genes))
    for e in range(elite):
        out[e] = pop[order[e]]
    n_off = size - elite
    parents = np.empty((n_off, n_genes))
    for i in range(n_off):
        best = contenders[i, 0]
        for j in range(1, contenders.shape[1]):
            c = contenders[i, j]
            if fitness[c] > fitness[best]:  # ties keep the first drawn, as argmax does
                best = c
        parents[i] = pop[best]
    for i in range(n_off):
        pair, second = i // 2, i % 2
        crossed = pair < cross.shape[0] and cross[pair]
        for g in range(n_genes):
            src = 2 * pair + 1 - second if crossed and g >= cuts[pair] else i  # tails swapped after the cut
            x = parents[src, g] + (1.0 if mask[i, g] else 0.0) * (z[i, g] * scale[g])
            out[elite + i, g] = min(max(x, low[g]), high[g])
    return out
