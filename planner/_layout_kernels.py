"""Compiled core of the layout search (planner/layout_search.py): scoring, the GA and the greedy move.

Why compiled: a `swarm-ga` UAV scores 34 candidate moves every step and runs a 15-generation GA of 40
layouts every ``replan_steps``; in numpy that was about 40 small array calls per generation and 20 per
move, most of a swarm-ga run. These kernels do the same arithmetic in the same order, so the numbers
are numpy's bit for bit (tests/planner/test_layout_search.py checks them against the numpy reference):

* sums over an axis use numpy's pairwise summation (:func:`pairwise_sum`), in its order;
* the random draws are the ones ``planner.ga.next_generation`` and the search made, in their order,
  from the UAV's own Generator (numba's Generator gives numpy's streams bit for bit);
* no ``exp`` here: numpy's and the C library's differ in the last bit, so callers predict tracks in
  numpy (``planner.picture.predict_track``) and pass the positions.

A stack of ground snapshots is passed flat: ``xy (N, 2)``, ``labels (N,)``, ``lost (N,)`` of every
snapshot one after the other with ``noff (S + 1,)`` row offsets, and ``sizes`` with ``koff (S + 1,)``.
The weights ``w`` are :func:`planner.layout_search.score_weights`' array.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from groundsim.layout_eval import _tree_gaps
from groundsim.metrics import _find, _union
from planner.ga import _breed

# indices into the weights array w (planner.layout_search.score_weights)
W_COMPONENTS, W_COVERAGE, W_LOST, W_EXPLORE, W_SPLIT, W_STRETCH, SPLIT_LINK_M = range(7)
SPLIT_OFF, SPLIT_RADIO, SPLIT_BRIDGED = 0, 1, 2


@njit(cache=True)
def _block_sum(a, lo, n):
    """numpy's pairwise sum of a block of at most 128: 8 partial sums, combined as a tree, then the rest."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _half(n):
    n2 = n // 2
    return n2 - n2 % 8


@njit(cache=True)
def pairwise_sum(a, lo, n):
    """``a[lo:lo + n].sum()`` in numpy's pairwise order: blocks of at most 128 (:func:`_block_sum`),
    longer runs split in two halves (a multiple of 8 first) and the halves' sums added.

    The halving is walked with an explicit stack: numba cannot load a self-recursive function
    from its cache (the cached code refers to a symbol that is never defined, and the process aborts).
    """
    if n <= 128:
        return _block_sum(a, lo, n)
    los = np.empty(64, dtype=np.int64)
    ns = np.empty(64, dtype=np.int64)
    state = np.zeros(64, dtype=np.int64)  # 0: not started, 1: left half running, 2: right half running
    left = np.empty(64)
    top = 0
    los[0], ns[0], state[0] = lo, n, 0
    while True:
        if ns[top] > 128:  # descend into the left half
            state[top] = 1
            los[top + 1], ns[top + 1], state[top + 1] = los[top], _half(ns[top]), 0
            top += 1
            continue
        ret = _block_sum(a, los[top], ns[top])
        top -= 1
        while top >= 0:
            if state[top] == 1:  # the left half is done: keep it, run the right half
                left[top] = ret
                state[top] = 2
                h = _half(ns[top])
                los[top + 1], ns[top + 1], state[top + 1] = los[top] + h, ns[top] - h, 0
                top += 1
                break
            ret = left[top] + ret  # both halves done
            top -= 1
        if top < 0:
            return ret


@njit(cache=True)
def explore_value(layouts, centres, staleness, r2, per_circle):
    """``(P,)`` exploration value of ``(P, U, 2)`` layouts (planner/explore.py's E)."""
    p, u, c = layouts.shape[0], layouts.shape[1], centres.shape[0]
    out = np.empty(p)
    row = np.empty(c)
    for q in range(p):
        for k in range(c):
            covered = False
            for a in range(u):
                dx = layouts[q, a, 0] - centres[k, 0]
                dy = layouts[q, a, 1] - centres[k, 1]
                if dx * dx + dy * dy <= r2:
                    covered = True
                    break
            row[k] = staleness[k] if covered else 0.0
        out[q] = pairwise_sum(row, 0, c) / per_circle
    return out


@njit(cache=True)
def _split_penalty(xy, labels, lost, noff, koff, layouts, radio_m, w, split_mode, rows):
    """``(components (P,), excess (P,))`` of the radio links among ``rows`` (layout_eval.uav_links*)."""
    p, k = layouts.shape[0], rows.shape[0]
    comps = np.ones(p, dtype=np.int64)
    excess = np.zeros(p)
    if k < 2:
        return comps, excess
    link = w[SPLIT_LINK_M]
    d2m = np.empty((k, k))
    bridged = split_mode == SPLIT_BRIDGED  # only with a snapshot (the caller's rule)
    n0, n1 = (noff[0], noff[1]) if bridged else (0, 0)
    n_clusters = koff[1] - koff[0] if bridged else 0
    touch = np.zeros((k, max(n_clusters, 1)), dtype=np.bool_)
    r2 = radio_m * radio_m
    for q in range(p):
        if bridged:  # snapshot 0's fresh clusters bridge the UAVs touching them
            touch[:, :] = False
            for i in range(n0, n1):
                if not lost[i] <= 0.0:
                    continue
                for a in range(k):
                    dx = layouts[q, rows[a], 0] - xy[i, 0]
                    dy = layouts[q, rows[a], 1] - xy[i, 1]
                    if dx * dx + dy * dy <= r2:
                        touch[a, labels[i]] = True
        for a in range(k):
            for b in range(a + 1, k):
                dx = layouts[q, rows[a], 0] - layouts[q, rows[b], 0]
                dy = layouts[q, rows[a], 1] - layouts[q, rows[b], 1]
                d2 = dx * dx + dy * dy
                if bridged:
                    for c in range(n_clusters):
                        if touch[a, c] and touch[b, c]:
                            d2 = 0.0
                            break
                d2m[a, b] = d2m[b, a] = d2
        comps[q], excess[q] = _tree_gaps(d2m, link)
    return comps, excess


@njit(cache=True)
def _fixed_part(g, lab, k, base, free_mask, r2):
    """What the UAVs outside the genome contribute to every layout of one snapshot: ``(covered (n,),
    parent (k + U,))``, the agents they cover and the union-find of clusters and UAVs they link."""
    n, u = g.shape[0], base.shape[0]
    parent = np.arange(k + u)
    cov = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        for a in range(u):
            if not free_mask[a]:
                dx = base[a, 0] - g[i, 0]
                dy = base[a, 1] - g[i, 1]
                if dx * dx + dy * dy <= r2:
                    cov[i] = True
                    _union(parent, lab[i], k + a)
    for a in range(u):
        for b in range(a + 1, u):
            if not free_mask[a] and not free_mask[b]:
                dx = base[a, 0] - base[b, 0]
                dy = base[a, 1] - base[b, 1]
                if dx * dx + dy * dy <= r2:
                    _union(parent, k + a, k + b)
    return cov, parent


@njit(cache=True)
def _free_box(layouts, free):
    """``(4,)`` x0, y0, x1, y1 (m): the box holding every free UAV of every layout (NaN: unknown).

    The greedy move's 34 candidates lie within one step of the UAV: a box a few metres wide, and
    only the agents within R of it can change between them (the GA's layouts span the field)."""
    box = np.array([np.inf, np.inf, -np.inf, -np.inf])
    for q in range(layouts.shape[0]):
        for a in free:
            x, y = layouts[q, a, 0], layouts[q, a, 1]
            if not (x == x and y == y):  # NaN: no box (every agent is scanned)
                box[:] = np.nan
                return box
            box[0], box[1] = min(box[0], x), min(box[1], y)
            box[2], box[3] = max(box[2], x), max(box[3], y)
    return box


@njit(cache=True)
def _reachable(g, wt, cov0, box, radio_m):
    """``(scan, covered, weight)``: the agents a free UAV in ``box`` may reach (ascending), and the
    count and weight of the others the fixed part covers (the same for every layout).

    Only when every weight is 0 or 1: then every partial sum of the weighted coverage is an integer
    (exact in float64), so adding the others' part first gives the agent-order sum bit for bit;
    otherwise (and without a box) every agent is scanned, in agent order, from 0. The reach is R
    plus a relative 1e-9 (and 1e-9 m): far above float rounding, so no agent the exact
    ``dx*dx + dy*dy <= R*R`` test would take is left out."""
    n = g.shape[0]
    every = np.arange(n)
    if not box[0] == box[0]:
        return every, 0, 0.0
    for i in range(n):
        if not (wt[i] == 0.0 or wt[i] == 1.0):
            return every, 0, 0.0
    reach = radio_m * (1.0 + 1e-9) + 1e-9
    reach2 = reach * reach
    scan = np.empty(n, dtype=np.int64)
    m, cov_base, w_base = 0, 0, 0.0
    for i in range(n):
        dx = max(box[0] - g[i, 0], 0.0, g[i, 0] - box[2])
        dy = max(box[1] - g[i, 1], 0.0, g[i, 1] - box[3])
        if not dx * dx + dy * dy > reach2:  # (NaN agents are scanned: the exact test refuses them)
            scan[m] = i
            m += 1
        elif cov0[i]:
            cov_base += 1
            w_base += wt[i]
    return scan[:m], cov_base, w_base


@njit(cache=True)
def _fixed_roots(parent0, sz, k):
    """The fixed part's partition: ``(roots (k + U,) root of each node, size0 (k + U,) agents under
    each root, by_size roots by size descending, components)`` (components: roots holding agents)."""
    n_nodes = parent0.shape[0]
    work = parent0.copy()
    roots = np.empty(n_nodes, dtype=np.int64)
    for x in range(n_nodes):
        roots[x] = _find(work, x)
    size0 = np.zeros(n_nodes, dtype=np.int64)
    for c in range(k):
        size0[roots[c]] += sz[c]
    comps0 = 0
    for x in range(n_nodes):
        if size0[x] > 0:
            comps0 += 1
    return roots, size0, np.argsort(-size0, kind="mergesort"), comps0


@njit(cache=True)
def _one_free_layout(g, lab, wt, lay, a, cov0, r2, scan, cov_base, w_base, roots, size0, by_size, comps0, stamp, mark,
                     k):
    """:func:`_free_layout` of one free UAV ``a`` (the same four numbers, integers but the weighted
    coverage, summed as there): the fixed part's partition with ``a`` joining every root it links
    to (the clusters of the agents it covers, the UAVs within R). Joining roots into one changes the
    components and the largest by counting alone, so no union-find per layout: the merged
    component holds the joined roots' agents, the others are as they were. ``stamp (k + U,)``
    marks the joined roots with ``mark`` (a value no earlier layout used)."""
    u = lay.shape[0]
    ax, ay = lay[a, 0], lay[a, 1]
    covered = cov_base
    wcov = w_base
    merged, joined = 0, 0  # agents in the merged component; roots holding agents joined into it
    for i in scan:
        hit = cov0[i]
        dx = ax - g[i, 0]
        dy = ay - g[i, 1]
        if dx * dx + dy * dy <= r2:
            hit = True
            t = roots[lab[i]]
            if stamp[t] != mark:
                stamp[t] = mark
                if size0[t] > 0:
                    merged += size0[t]
                    joined += 1
        if hit:
            covered += 1
            wcov += wt[i]
    for b in range(u):
        if b != a:
            dx = ax - lay[b, 0]
            dy = ay - lay[b, 1]
            if dx * dx + dy * dy <= r2:
                t = roots[k + b]
                if stamp[t] != mark:
                    stamp[t] = mark
                    if size0[t] > 0:
                        merged += size0[t]
                        joined += 1
    components = comps0 - joined + (1 if merged > 0 else 0)
    largest = merged
    for x in by_size:  # the largest root not joined (descending: the first one not marked)
        if size0[x] <= largest:
            break
        if stamp[x] != mark:
            largest = size0[x]
            break
    return components, largest, covered, wcov


@njit(cache=True)
def _free_layout(g, lab, sz, wt, lay, free, free_mask, cov0, parent0, r2, parent, touch, comp_size, scan, cov_base,
                 w_base):
    """``groundsim.layout_eval._one_layout`` of ``lay (U, 2)`` whose UAVs outside ``free`` are the
    fixed part's: only the free UAVs are measured. The same components, largest and coverage (they
    depend on the partition and the covered set only), and the weighted coverage summed in agent order.

    Only the agents ``scan`` are tested against the free UAVs; the others' coverage is
    ``cov_base``, ``w_base`` (:func:`_reachable`)."""
    k, u = sz.shape[0], lay.shape[0]
    parent[:] = parent0
    for j in range(free.shape[0]):
        for c in range(k):
            touch[j, c] = False
    covered = cov_base
    wcov = w_base
    for i in scan:
        hit = cov0[i]
        for j in range(free.shape[0]):
            a = free[j]
            dx = lay[a, 0] - g[i, 0]
            dy = lay[a, 1] - g[i, 1]
            if dx * dx + dy * dy <= r2:
                hit = True
                if not touch[j, lab[i]]:
                    touch[j, lab[i]] = True
                    _union(parent, lab[i], k + a)
        if hit:
            covered += 1
            wcov += wt[i]
    for j in range(free.shape[0]):
        a = free[j]
        for b in range(u):
            if b != a and (not free_mask[b] or b > a):
                dx = lay[a, 0] - lay[b, 0]
                dy = lay[a, 1] - lay[b, 1]
                if dx * dx + dy * dy <= r2:
                    _union(parent, k + a, k + b)
    comp_size[:] = 0
    for c in range(k):
        comp_size[_find(parent, c)] += sz[c]
    components = 0
    largest = 0
    for c in range(k + u):
        if comp_size[c] > 0:
            components += 1
            largest = max(largest, comp_size[c])
    return components, largest, covered, wcov


@njit(cache=True)
def score_core(xy, labels, lost, noff, sizes, koff, layouts, radio_m, w, explore_on, centres, staleness, r2_explore,
               per_circle, split_mode, rows, base, free):
    """``(P,)`` scores S of ``(P, U, 2)`` layouts (planner/layout_search.py's module doc).

    Every layout equals ``base (U, 2)`` outside the UAVs ``free``: the others' part of the metric is
    computed once per snapshot (pass every UAV as free when layouts differ everywhere).
    """
    p, u = layouts.shape[0], layouts.shape[1]
    n_snaps = noff.shape[0] - 1
    total = np.zeros(p)
    r2 = radio_m * radio_m
    free_mask = np.zeros(u, dtype=np.bool_)
    for a in free:
        free_mask[a] = True
    k_max = 1
    for s in range(n_snaps):
        k_max = max(k_max, koff[s + 1] - koff[s])
    touch = np.zeros((free.shape[0], k_max), dtype=np.bool_)
    parent = np.empty(k_max + u, dtype=np.int64)
    comp_size = np.empty(k_max + u, dtype=np.int64)
    reach = _free_box(layouts, free)
    for s in range(n_snaps):
        n0, n1, k0, k1 = noff[s], noff[s + 1], koff[s], koff[s + 1]
        g, lab, wt, sz = xy[n0:n1], labels[n0:n1], lost[n0:n1], sizes[k0:k1]
        k = k1 - k0
        cov0, parent0 = _fixed_part(g, lab, k, base, free_mask, r2)
        scan, cov_base, w_base = _reachable(g, wt, cov0, reach, radio_m)
        if free.shape[0] == 1:  # the greedy move: one UAV moves, so only the roots it joins change
            roots, size0, by_size, comps0 = _fixed_roots(parent0, sz, k)
            stamp = np.zeros(k + u, dtype=np.int64)
        for q in range(p):
            if free.shape[0] == 1:
                comps, largest, cov, wlost = _one_free_layout(g, lab, wt, layouts[q], free[0], cov0, r2, scan,
                                                              cov_base, w_base, roots, size0, by_size, comps0,
                                                              stamp, q + 1, k)
            else:
                comps, largest, cov, wlost = _free_layout(g, lab, sz, wt, layouts[q], free, free_mask, cov0, parent0,
                                                          r2, parent[: k + u], touch, comp_size[: k + u], scan,
                                                          cov_base, w_base)
            total[q] += float(largest) - w[W_COMPONENTS] * comps + w[W_COVERAGE] * cov + w[W_LOST] * wlost
    div = max(n_snaps, 1)
    for q in range(p):
        total[q] /= div
    if explore_on:
        ev = explore_value(layouts, centres, staleness, r2_explore, per_circle)
        for q in range(p):
            total[q] += w[W_EXPLORE] * ev[q]
    if split_mode != SPLIT_OFF and u > 1:
        comps, excess = _split_penalty(xy, labels, lost, noff, koff, layouts, radio_m, w, split_mode, rows)
        for q in range(p):
            total[q] -= w[W_SPLIT] * (comps[q] - 1) + w[W_STRETCH] * excess[q]
    return total


@njit(cache=True)
def _assemble(genomes, base, free):
    """``(P, U, 2)`` layouts: ``base`` with the free UAVs' rows from ``genomes (P, 2F)``."""
    p, u, f = genomes.shape[0], base.shape[0], free.shape[0]
    lay = np.empty((p, u, 2))
    for q in range(p):
        lay[q] = base
        for j in range(f):
            lay[q, free[j], 0] = genomes[q, 2 * j]
            lay[q, free[j], 1] = genomes[q, 2 * j + 1]
    return lay


@njit(cache=True)
def _move_cost(genomes, base, free, w_move):
    """``(P,)`` ``w_move`` x metres the free UAVs travel to each genome's layout."""
    p, f = genomes.shape[0], free.shape[0]
    out = np.empty(p)
    d = np.empty(f)
    for q in range(p):
        for j in range(f):
            d[j] = np.hypot(genomes[q, 2 * j] - base[free[j], 0], genomes[q, 2 * j + 1] - base[free[j], 1])
        out[q] = w_move * pairwise_sum(d, 0, f)
    return out


@njit(cache=True)
def next_generation_drawn(pop, fitness, low, high, rng, tournament_size, elite, crossover_prob, mutation_prob,
                          mutation_sigma):
    """``planner.ga.next_generation`` with the same draws from ``rng`` in the same order (tested equal)."""
    size, n_genes = pop.shape
    order = np.argsort(-fitness, kind="mergesort")
    n_off = size - elite
    contenders = rng.integers(0, size, size=(n_off, tournament_size))
    n_pairs = n_off // 2
    if n_pairs > 0 and n_genes >= 2:
        cross = rng.random(n_pairs) < crossover_prob
        cuts = rng.integers(1, n_genes, size=n_pairs)
    else:
        cross, cuts = np.zeros(0, dtype=np.bool_), np.zeros(0, dtype=np.int64)
    mask = rng.random((n_off, n_genes)) < mutation_prob
    z = rng.normal(0.0, 1.0, size=(n_off, n_genes))
    return _breed(pop, fitness, order, elite, contenders, cross, cuts, mask, z, mutation_sigma * (high - low), low, high)


@njit(cache=True)
def search_core(xy, labels, lost, noff, sizes, koff, base, free, starts, targets, radio_m, field_m, w, explore_on,
                centres, staleness, r2_explore, per_circle, split_mode, rows, population, generations,
                mutation_sigma, mutation_prob, jump_prob, w_move, rng):
    """The layout GA of ``planner.layout_search.search_layout`` (its doc); returns ``(best (U, 2), score)``."""
    f = free.shape[0]
    g = 2 * f
    n_start = starts.shape[0]
    n_rand = max(population - n_start, 0)
    noise = rng.normal(0.0, mutation_sigma * field_m, (n_rand, g))
    n_pop = min(n_start + n_rand, population)
    pop = np.empty((n_pop, g))
    for i in range(n_pop):
        for j in range(g):
            x = starts[i, j] if i < n_start else base[free[j // 2], j % 2] + noise[i - n_start, j]
            pop[i, j] = min(max(x, 0.0), field_m)
    fit = score_core(xy, labels, lost, noff, sizes, koff, _assemble(pop, base, free), radio_m, w, explore_on, centres,
                     staleness, r2_explore, per_circle, split_mode, rows, base, free) - _move_cost(pop, base, free, w_move)
    low, high = np.zeros(g), np.full(g, field_m)
    n_targets = targets.shape[0]
    for _ in range(generations):
        pop = next_generation_drawn(pop, fit, low, high, rng, 3, 2, 0.7, mutation_prob, mutation_sigma)
        jump = rng.random((n_pop, f)) < jump_prob
        jump[:2] = False  # elites stay
        idx = rng.integers(0, n_targets, size=(n_pop, f))
        pick = rng.normal(0.0, 60.0, (n_pop, f, 2))
        for i in range(n_pop):
            for j in range(f):
                if jump[i, j]:
                    for c in range(2):
                        pop[i, 2 * j + c] = min(max(targets[idx[i, j], c] + pick[i, j, c], 0.0), field_m)
        fit = score_core(xy, labels, lost, noff, sizes, koff, _assemble(pop, base, free), radio_m, w, explore_on,
                         centres, staleness, r2_explore, per_circle, split_mode, rows, base,
                         free) - _move_cost(pop, base, free, w_move)
    best = np.argmax(fit)
    return _assemble(pop[best : best + 1], base, free)[0], fit[best]


@njit(cache=True)
def greedy_core(xy, labels, lost, noff, sizes, koff, layout, me, target, cands, dt_s, radio_m, field_m, w,
                progress_weight, split_mode, rows):
    """``planner.layout_search.greedy_velocity`` (its doc): the chosen ``(2,)`` velocity, m/s."""
    u, n_c = layout.shape[0], cands.shape[0] + 1
    own_x, own_y = layout[me, 0], layout[me, 1]
    tx, ty = target[0] - own_x, target[1] - own_y
    dist = np.hypot(tx, ty)
    vmax = np.hypot(cands[1, 0], cands[1, 1])
    nxt = np.empty((n_c, 2))
    lay = np.empty((n_c, u, 2))
    for c in range(n_c):
        if c < n_c - 1:
            vx, vy = cands[c, 0], cands[c, 1]
        elif dist <= vmax * dt_s:  # the direct move to the target, capped at the top speed
            vx, vy = tx / dt_s, ty / dt_s
        else:
            vx, vy = tx / dist * vmax, ty / dist * vmax
        nxt[c, 0] = min(max(own_x + vx * dt_s, 0.0), field_m)
        nxt[c, 1] = min(max(own_y + vy * dt_s, 0.0), field_m)
        lay[c] = layout
        lay[c, me, 0] = nxt[c, 0]
        lay[c, me, 1] = nxt[c, 1]
    empty = np.zeros((0, 2))
    score = score_core(xy, labels, lost, noff, sizes, koff, lay, radio_m, w, False, empty, np.zeros(0), 0.0, 1.0,
                       split_mode, rows, layout, np.full(1, me, dtype=np.int64))
    best, best_v = 0, -np.inf
    for c in range(n_c):
        progress = dist - np.hypot(target[0] - nxt[c, 0], target[1] - nxt[c, 1])
        v = score[c] + progress_weight * progress + (1e-9 if c == n_c - 1 else 0.0)
        if v > best_v or c == 0:
            best, best_v = c, v
    out = np.empty(2)
    out[0] = (nxt[best, 0] - own_x) / dt_s
    out[1] = (nxt[best, 1] - own_y) / dt_s
    return out

