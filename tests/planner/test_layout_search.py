"""The compiled layout search (planner/_layout_kernels.py) gives the numpy reference's numbers bit for bit.

The references below are the numpy implementations the kernels replaced (survnet before issue 23's
speed work): every swarm-ga and oracle run's reproducibility across versions depends on them being
equal, random draws included.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from groundsim.layout_eval import evaluate_layouts, uav_links, uav_links_bridged
from planner import ga
from planner._layout_kernels import next_generation_drawn, pairwise_sum
from planner.explore import SeenGrid
from planner.layout_search import (
    SearchParams,
    greedy_velocity,
    make_snapshot,
    score_layouts,
    search_layout,
    step_candidates,
)

# -- numpy references ------------------------------------------------------------------------------


def _explore_ref(grid: SeenGrid, layouts):
    d2 = ((layouts[:, :, None, :] - grid.centres[None, None, :, :]) ** 2).sum(axis=3)
    covered = (d2 <= grid.r2).any(axis=1)
    return (covered * grid.staleness[None, :]).sum(axis=1) / grid.per_circle


def _score_ref(snaps, layouts, radio_m, p, explore=None, split_rows=None):
    lay = np.ascontiguousarray(layouts, dtype=np.float64)
    total = np.zeros(lay.shape[0])
    for s in snaps:
        comps, largest, cov, lost = evaluate_layouts(s.xy, s.labels, s.sizes, s.lost, lay, float(radio_m))
        total += largest - p.w_components * comps + p.w_coverage * cov + p.w_lost * lost
    total /= max(len(snaps), 1)
    if explore is not None and p.w_explore > 0.0:
        total += p.w_explore * _explore_ref(explore, lay)
    if (p.w_split > 0.0 or p.w_stretch > 0.0) and lay.shape[1] > 1:
        rows = np.arange(lay.shape[1], dtype=np.int64) if split_rows is None else np.asarray(split_rows, dtype=np.int64)
        link = float(radio_m) - p.split_margin_m
        if p.split_bridged and snaps:
            s0 = snaps[0]
            comps, excess = uav_links_bridged(s0.xy, s0.labels, len(s0.sizes), s0.lost <= 0.0, lay, float(radio_m),
                                              link, rows)
        else:
            comps, excess = uav_links(lay, link, rows)
        total -= p.w_split * (comps - 1) + p.w_stretch * excess
    return total


def _assemble_ref(genomes, base, free):
    lay = np.repeat(base[None, :, :], genomes.shape[0], axis=0)
    lay[:, free, :] = genomes.reshape(genomes.shape[0], len(free), 2)
    return lay


def _search_ref(snaps, base_xy, free, seeds_xy, radio_m, field_m, p, rng, explore=None, split_rows=None):
    base = np.asarray(base_xy, dtype=np.float64)
    free = np.asarray(free, dtype=np.int64)
    g = 2 * len(free)
    if g == 0:
        return base.copy(), float(_score_ref(snaps, base[None], radio_m, p, explore, split_rows)[0])
    bounds = np.tile([[0.0, field_m]], (g, 1))
    starts = [base[free].reshape(-1)] + [np.asarray(s, dtype=np.float64)[free].reshape(-1) for s in seeds_xy]
    targets = np.vstack([s.xy for s in snaps[:1]]) if snaps and len(snaps[0].xy) else np.full((1, 2), field_m / 2)
    n_rand = max(p.population - len(starts), 0)
    pop = np.vstack(starts + [base[free].reshape(-1) + rng.normal(0, p.mutation_sigma * field_m, (n_rand, g))])
    pop = np.clip(pop[: p.population], 0.0, field_m)

    def move_cost(gen):
        return p.w_move * np.hypot(*(gen.reshape(len(gen), -1, 2) - base[free][None]).transpose(2, 0, 1)).sum(axis=1)

    fit = _score_ref(snaps, _assemble_ref(pop, base, free), radio_m, p, explore, split_rows) - move_cost(pop)
    for _ in range(p.generations):
        pop = ga.next_generation(pop, fit, bounds, rng, tournament_size=3, elite=2, crossover_prob=0.7,
                                 mutation_prob=p.mutation_prob, mutation_sigma=p.mutation_sigma)
        jump = rng.random((len(pop), len(free))) < p.jump_prob
        jump[:2] = False
        picks = targets[rng.integers(0, len(targets), size=jump.shape)] + rng.normal(0, 60.0, jump.shape + (2,))
        view = pop.reshape(len(pop), len(free), 2)
        view[jump] = np.clip(picks[jump], 0.0, field_m)
        fit = _score_ref(snaps, _assemble_ref(pop, base, free), radio_m, p, explore, split_rows) - move_cost(pop)
    best = int(np.argmax(fit))
    return _assemble_ref(pop[best : best + 1], base, free)[0], float(fit[best])


def _greedy_ref(snap, layout_xy, me, target_xy, cands_m_s, dt_s, radio_m, field_m, p, split_rows=None):
    own = np.asarray(layout_xy[me], dtype=np.float64)
    to_target = np.asarray(target_xy, dtype=np.float64) - own
    dist = float(np.hypot(*to_target))
    vmax = float(np.hypot(*cands_m_s[1]))
    direct = to_target / dt_s if dist <= vmax * dt_s else to_target / dist * vmax
    cands = np.vstack([cands_m_s, direct[None]])
    nxt = np.clip(own[None] + cands * dt_s, 0.0, field_m)
    lay = np.repeat(np.asarray(layout_xy, dtype=np.float64)[None], len(cands), axis=0)
    lay[:, me, :] = nxt
    score = _score_ref([snap], lay, radio_m, p, split_rows=split_rows)
    progress = dist - np.hypot(*(np.asarray(target_xy)[None] - nxt).T)
    value = score + p.progress_weight * progress
    best = int(np.argmax(value + 1e-9 * (np.arange(len(cands)) == len(cands) - 1)))
    return (nxt[best] - own) / dt_s


# -- cases -------------------------------------------------------------------------------------------

VARIANTS = [
    {},
    {"w_split": 4.0, "w_stretch": 0.01},
    {"w_split": 3.0, "split_bridged": True, "split_margin_m": 20.0},
    {"w_explore": 2.0, "w_lost": 0.7},
    {"w_explore": 1.0, "w_split": 2.0, "w_stretch": 0.02, "split_bridged": True, "population": 9, "generations": 4},
]


def _world(seed: int):
    """A random picture: clumped and uniform agents (some on a grid, so links at exactly L/R occur),
    2-3 snapshots, lost weights, a seen grid with mixed staleness, U UAVs."""
    r = np.random.default_rng(seed)
    n = int(r.integers(0, 130))
    xy = np.vstack([r.uniform(0, 1000, (n // 2, 2)), r.normal(r.uniform(200, 800, 2), 40.0, (n - n // 2, 2))])
    if seed % 3 == 0:
        xy = np.round(xy / 10.0) * 10.0
    lost = (r.random(n) < 0.3).astype(np.float64)
    snaps = [make_snapshot(np.clip(xy + r.normal(0, 15.0 * h, xy.shape), 0, 1000), 30.0 + 20.0 * (seed % 3), lost)
             for h in range(int(r.integers(1, 4)))]
    u = int(r.integers(1, 12))
    base = r.uniform(0, 1000, (u, 2))
    grid = SeenGrid(1000.0, 100.0, 300.0, 300.0)
    grid.see(r.uniform(0, 1000, (6, 2)), r.uniform(0, 400, 6))
    grid.update(450.0)
    return r, snaps, base, grid


@pytest.mark.parametrize("variant", range(len(VARIANTS)))
def test_score_layouts_equals_the_numpy_reference(variant):
    p = dataclasses.replace(SearchParams(), **VARIANTS[variant])
    for seed in range(25):
        r, snaps, base, grid = _world(seed)
        layouts = np.clip(base[None] + r.normal(0, 200.0, (30,) + base.shape), 0, 1000)
        rows = np.sort(r.choice(len(base), size=int(r.integers(1, len(base) + 1)), replace=False)) if seed % 2 else None
        for s in (snaps, snaps[:1], []):
            a = score_layouts(s, layouts, 300.0, p, explore=grid, split_rows=rows)
            b = _score_ref(s, layouts, 300.0, p, explore=grid, split_rows=rows)
            assert a.tobytes() == b.tobytes(), (seed, len(s))


def test_one_moving_uav_scores_equal_the_numpy_reference():
    """The greedy move's scoring (one free UAV, candidates within a step of it: the compiled path
    that counts the roots it joins and tests only the agents within R of its box) gives the
    reference's numbers bit for bit: clumped UAVs (links among them), weights that are not all 0/1
    (the path that scans every agent), UAVs on an agent grid at exactly R."""
    from planner import _layout_kernels as kernels
    from planner.layout_search import _flat, score_weights

    p = SearchParams()
    w = score_weights(p, 300.0)
    for seed in range(40):
        r, snaps, base, _grid = _world(seed)
        if seed % 4 == 1:  # UAVs close together: the moving one joins others' components
            base = np.clip(base[:1] + r.normal(0, 150.0, base.shape), 0, 1000)
        if seed % 4 == 2 and len(snaps[0].xy):  # weighted agents: the full scan
            snaps = [dataclasses.replace(s, lost=r.uniform(0, 2, len(s.xy))) for s in snaps]
        if seed % 8 == 4:  # sparse: a UAV joining one lone agent (a component of size 1)
            xy = np.array([[100.0, 100.0], [900.0, 900.0], [100.0, 900.0]])
            snaps = [make_snapshot(xy, 30.0, np.array([0.0, 1.0, 0.0]))]
            base = np.array([[150.0, 100.0], [500.0, 500.0]])
        me = int(r.integers(len(base)))
        lay = np.repeat(base[None], 34, axis=0)
        lay[:, me] = np.clip(base[me] + r.uniform(-5, 5, (34, 2)), 0, 1000)
        lay[0, me] = base[me]
        if seed % 4 == 3 and len(snaps[0].xy):  # the moving UAV exactly R from an agent, the others farther
            me, base[0] = 0, np.array([snaps[0].xy[0, 0] + 300.0, snaps[0].xy[0, 1]])
            lay[:, :] = base[None]
            lay[:, 0, 0] += r.uniform(0, 5, 34)
            lay[0, 0] = base[0]
        for s in (snaps, snaps[:1]):
            a = kernels.score_core(*_flat(s), lay, 300.0, w, False, np.zeros((0, 2)), np.zeros(0), 0.0, 1.0,
                                   kernels.SPLIT_OFF, np.zeros(0, dtype=np.int64), base, np.array([me]))
            b = _score_ref(s, lay, 300.0, p)
            assert a.tobytes() == b.tobytes(), seed


@pytest.mark.parametrize("variant", range(len(VARIANTS)))
def test_search_layout_equals_the_numpy_reference_draw_for_draw(variant):
    p = dataclasses.replace(SearchParams(), **VARIANTS[variant])
    for seed in range(12):
        r, snaps, base, grid = _world(seed)
        free = np.flatnonzero(r.random(len(base)) < 0.7)
        seeds = [np.clip(base + r.normal(0, 100.0, base.shape), 0, 1000) for _ in range(int(r.integers(0, 3)))]
        rows = np.arange(len(base)) if seed % 2 else None
        rng_a, rng_b = np.random.default_rng(seed + 50), np.random.default_rng(seed + 50)
        best_a, score_a = search_layout(snaps, base, free, seeds, 300.0, 1000.0, p, rng_a, explore=grid, split_rows=rows)
        best_b, score_b = _search_ref(snaps, base, free, seeds, 300.0, 1000.0, p, rng_b, explore=grid, split_rows=rows)
        assert best_a.tobytes() == best_b.tobytes() and score_a == score_b, seed
        assert rng_a.random() == rng_b.random()  # the stream is left where numpy left it


@pytest.mark.parametrize("variant", range(3))
def test_greedy_velocity_equals_the_numpy_reference(variant):
    p = dataclasses.replace(SearchParams(), **VARIANTS[variant])
    cands = step_candidates(5.0)
    for seed in range(40):
        r, snaps, base, _grid = _world(seed)
        me = int(r.integers(len(base)))
        # targets near (the direct move is exact), far, and on the UAV itself
        target = base[me] + (r.normal(0, [2.0, 50.0, 0.0][seed % 3], 2))
        rows = np.arange(len(base)) if seed % 2 else None
        a = greedy_velocity(snaps[0], base, me, target, cands, 1.0, 300.0, 1000.0, p, split_rows=rows)
        b = _greedy_ref(snaps[0], base, me, target, cands, 1.0, 300.0, 1000.0, p, split_rows=rows)
        assert a.tobytes() == b.tobytes(), seed


def test_compiled_generation_equals_next_generation_draw_for_draw():
    for seed in range(30):
        r = np.random.default_rng(seed)
        size, genes = int(r.integers(3, 50)), int(r.integers(1, 12))
        pop = r.uniform(0, 1000, (size, genes))
        fit = r.integers(0, 5, size).astype(float)  # ties: the elites' stable order matters
        low, high = np.zeros(genes), np.full(genes, 1000.0)
        kw = dict(tournament_size=3, elite=2, crossover_prob=0.7, mutation_prob=0.3, mutation_sigma=0.05)
        ra, rb = np.random.default_rng(seed), np.random.default_rng(seed)
        a = next_generation_drawn(pop, fit, low, high, ra, 3, 2, 0.7, 0.3, 0.05)
        b = ga.next_generation(pop, fit, np.column_stack([low, high]), rb, **kw)
        assert a.tobytes() == b.tobytes() and ra.random() == rb.random()


def test_pairwise_sum_is_numpys_sum():
    r = np.random.default_rng(0)
    for n in [*range(0, 140), 255, 256, 257, 1000, 4099]:
        a = r.standard_normal(n) * 10.0 ** r.uniform(-4, 4, n)
        assert pairwise_sum(a, 0, n) == a.sum()
