"""Fast exact evaluation of many UAV layouts against one ground snapshot.

The survivability metric of :mod:`groundsim.metrics` (components over ground agents, UAVs as relays)
splits into a part that depends on the ground only and a part that depends on the UAVs:

1. ground-only clusters: agents linked within ``ground_link_range_m`` (union-find, once per snapshot,
   :func:`ground_clusters`);
2. per layout: a UAV *touches* a cluster if any member is within R of it; two UAVs join when they
   are within R of each other or touch a common cluster; a component is a set of clusters joined
   through UAVs (:func:`evaluate_layouts`).

Both steps together equal :func:`groundsim.metrics.step_metrics` exactly (inclusive distances, same
float64 arithmetic); tests/groundsim/test_layout_eval.py checks it on thousands of random layouts. Step 2
costs ``O(U N + U^2)`` per layout, so a GA can score thousands of layouts per millisecond.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from groundsim.metrics import _find, _union, union_links  # the one union-find (numba), shared with the metrics


@njit(cache=True)
def ground_clusters(ground_xy, link_m):
    """Ground-only clusters.

    Args:
        ground_xy: ``(N, 2)`` float64 ground positions, metres.
        link_m: ground-ground link range L, metres (inclusive).

    Returns:
        ``labels (N,)`` cluster index of each agent in ``0..K-1`` (numbered by first member) and
        ``sizes (K,)`` agents per cluster.
    """
    n = ground_xy.shape[0]
    parent = np.arange(n)
    union_links(parent, ground_xy, link_m)  # a cell grid: the all-pairs partition (and numbering)
    labels = np.empty(n, dtype=np.int64)
    index = -np.ones(n, dtype=np.int64)
    k = 0
    for i in range(n):
        r = _find(parent, i)
        if index[r] < 0:
            index[r] = k
            k += 1
        labels[i] = index[r]
    sizes = np.zeros(k, dtype=np.int64)
    for i in range(n):
        sizes[labels[i]] += 1
    return labels, sizes


@njit(cache=True)
def _one_layout(ground_xy, labels, sizes, weights, uav_xy, radio_m, out_touch):
    """(components, largest, coverage, weighted coverage) of one ``(U, 2)`` layout."""
    n = ground_xy.shape[0]
    k = sizes.shape[0]
    u = uav_xy.shape[0]
    r2 = radio_m * radio_m
    parent = np.arange(k + u)
    covered = 0
    wcov = 0.0
    for c in range(k):
        for a in range(u):
            out_touch[a, c] = False
    for i in range(n):
        hit = False
        for a in range(u):
            dx = uav_xy[a, 0] - ground_xy[i, 0]
            dy = uav_xy[a, 1] - ground_xy[i, 1]
            if dx * dx + dy * dy <= r2:
                hit = True
                if not out_touch[a, labels[i]]:
                    out_touch[a, labels[i]] = True
                    _union(parent, labels[i], k + a)
        if hit:
            covered += 1
            wcov += weights[i]
    for a in range(u):
        for b in range(a + 1, u):
            dx = uav_xy[a, 0] - uav_xy[b, 0]
            dy = uav_xy[a, 1] - uav_xy[b, 1]
            if dx * dx + dy * dy <= r2:
                _union(parent, k + a, k + b)
    comp_size = np.zeros(k + u, dtype=np.int64)
    for c in range(k):
        comp_size[_find(parent, c)] += sizes[c]
    components = 0
    largest = 0
    for c in range(k + u):
        if comp_size[c] > 0:
            components += 1
            if comp_size[c] > largest:
                largest = comp_size[c]
    return components, largest, covered, wcov


@njit(cache=True)
def evaluate_layouts(ground_xy, labels, sizes, weights, layouts, radio_m):
    """Exact metrics of ``P`` layouts against one ground snapshot.

    Args:
        ground_xy: ``(N, 2)`` ground positions, metres; ``labels``, ``sizes``: from :func:`ground_clusters`.
        weights: ``(N,)`` per-agent weight for the weighted coverage (e.g. 1 for lost agents, else 0).
        layouts: ``(P, U, 2)`` UAV positions, metres.
        radio_m: R, metres (ground-UAV and UAV-UAV links, inclusive).

    Returns:
        ``components (P,)``, ``largest (P,)``, ``coverage (P,)`` (ints, as in
        :func:`groundsim.metrics.step_metrics`) and ``weighted (P,)`` (sum of weights of covered agents).
    """
    p = layouts.shape[0]
    u = layouts.shape[1]
    comps = np.empty(p, dtype=np.int64)
    largest = np.empty(p, dtype=np.int64)
    cov = np.empty(p, dtype=np.int64)
    wcov = np.empty(p)
    touch = np.zeros((u, max(sizes.shape[0], 1)), dtype=np.bool_)
    for q in range(p):
        c, lg, cv, w = _one_layout(ground_xy, labels, sizes, weights, layouts[q], radio_m, touch)
        comps[q] = c
        largest[q] = lg
        cov[q] = cv
        wcov[q] = w
    return comps, largest, cov, wcov


def layout_metrics(ground_xy_m: np.ndarray, uav_xy_m: np.ndarray, ground_link_range_m: float,
                   radio_range_m: float) -> tuple[int, int, int]:
    """``(components, largest, coverage)`` of one layout via clusters (equals ``step_metrics``)."""
    g = np.ascontiguousarray(ground_xy_m, dtype=np.float64).reshape(-1, 2)
    lay = np.ascontiguousarray(uav_xy_m, dtype=np.float64).reshape(1, -1, 2)
    labels, sizes = ground_clusters(g, float(ground_link_range_m))
    c, lg, cv, _ = evaluate_layouts(g, labels, sizes, np.zeros(len(g)), lay, float(radio_range_m))
    return int(c[0]), int(lg[0]), int(cv[0])



@njit(cache=True)
def uav_links(layouts, link_m, rows):
    """Radio components and link shortfall among ``rows`` of each layout (UAV-UAV links within ``link_m``).

    On the minimum spanning tree of the counted UAVs' distances, ``components - 1`` is the number of
    tree edges longer than ``link_m`` and ``excess`` the metres by which they are longer (a smooth
    measure of how far the UAVs are from one radio group).

    Args:
        layouts: ``(P, U, 2)`` UAV positions, metres; rows: ``(k,)`` int64 indices of the UAVs counted.

    Returns:
        ``components (P,)`` int64 and ``excess (P,)`` metres.
    """
    p = layouts.shape[0]
    k = rows.shape[0]
    comps = np.ones(p, dtype=np.int64)
    excess = np.zeros(p)
    if k < 2:
        return comps, excess
    d2m = np.empty((k, k))
    for q in range(p):
        for a in range(k):
            for b in range(a + 1, k):
                dx = layouts[q, rows[a], 0] - layouts[q, rows[b], 0]
                dy = layouts[q, rows[a], 1] - layouts[q, rows[b], 1]
                d2m[a, b] = d2m[b, a] = dx * dx + dy * dy
        comps[q], excess[q] = _tree_gaps(d2m, link_m)
    return comps, excess


@njit(cache=True)
def uav_links_bridged(ground_xy, labels, n_clusters, fresh, layouts, radio_m, link_m, rows):
    """:func:`uav_links` where two UAVs touching a common ground cluster also count as linked.

    Only agents with ``fresh[i]`` touch (a cluster the picture can vouch for now); a UAV touches a
    cluster if a fresh member is within ``radio_m`` of it.
    """
    p = layouts.shape[0]
    k = rows.shape[0]
    n = ground_xy.shape[0]
    comps = np.ones(p, dtype=np.int64)
    excess = np.zeros(p)
    if k < 2:
        return comps, excess
    r2 = radio_m * radio_m
    touch = np.zeros((k, max(n_clusters, 1)), dtype=np.bool_)
    d2m = np.empty((k, k))
    for q in range(p):
        touch[:, :] = False
        for i in range(n):
            if not fresh[i]:
                continue
            for a in range(k):
                dx = layouts[q, rows[a], 0] - ground_xy[i, 0]
                dy = layouts[q, rows[a], 1] - ground_xy[i, 1]
                if dx * dx + dy * dy <= r2:
                    touch[a, labels[i]] = True
        for a in range(k):
            for b in range(a + 1, k):
                dx = layouts[q, rows[a], 0] - layouts[q, rows[b], 0]
                dy = layouts[q, rows[a], 1] - layouts[q, rows[b], 1]
                d2 = dx * dx + dy * dy
                for c in range(n_clusters):
                    if touch[a, c] and touch[b, c]:
                        d2 = 0.0
                        break
                d2m[a, b] = d2m[b, a] = d2
        comps[q], excess[q] = _tree_gaps(d2m, link_m)
    return comps, excess


@njit(cache=True)
def _tree_gaps(d2m, link_m):
    """Prim's minimum spanning tree over squared distances ``d2m (k, k)``: ``(1 + edges longer than
    link_m, metres by which they are longer)``."""
    k = d2m.shape[0]
    best = np.full(k, np.inf)
    done = np.zeros(k, dtype=np.bool_)
    best[0] = 0.0
    comps, excess = 1, 0.0
    for _ in range(k):
        m = -1
        for a in range(k):
            if not done[a] and (m < 0 or best[a] < best[m]):
                m = a
        done[m] = True
        d = np.sqrt(best[m])
        if d > link_m:
            comps += 1
            excess += d - link_m
        for a in range(k):
            if not done[a] and d2m[m, a] < best[a]:
                best[a] = d2m[m, a]
    return comps, excess


def uav_components(layouts, link_m, rows) -> np.ndarray:
    """``(P,)`` number of radio components among ``rows`` (:func:`uav_links`)."""
    lay = np.ascontiguousarray(layouts, dtype=np.float64)
    return uav_links(lay, float(link_m), np.ascontiguousarray(rows, dtype=np.int64))[0]
