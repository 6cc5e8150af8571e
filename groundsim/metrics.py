"""Survivability metrics of the ground network (the paper's "Measuring Survivability").

The network's nodes are the N ground agents and the U UAVs. Links (all distances inclusive, so the
paper's 300 x 300 initial square with R = 300 is a connected airborne network):

* ground-ground within ``ground_link_range_m`` (the paper does not give one; see docs/MODEL.md),
* ground-UAV within the radio range R,
* UAV-UAV within R.

UAVs are relays: components are counted over ground agents only, and a component's size is its
number of ground agents.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass(frozen=True)
class StepMetrics:
    """Metrics of one step: number of components, top-3 component sizes, and coverage."""

    components: int
    largest: int
    second: int
    third: int
    coverage: int


def coverage(ground_xy_m: np.ndarray, uav_xy_m: np.ndarray, radio_range_m: float) -> int:
    """Number of ground agents within R of at least one UAV.

    Args:
        ground_xy_m: ``(N, 2)`` ground positions, metres.
        uav_xy_m: ``(U, 2)`` UAV positions, metres.
        radio_range_m: R, metres.
    """
    if len(uav_xy_m) == 0 or len(ground_xy_m) == 0:
        return 0
    d2 = ((ground_xy_m[:, None, :] - uav_xy_m[None, :, :]) ** 2).sum(axis=2)
    return int(np.count_nonzero((d2 <= radio_range_m**2).any(axis=1)))


@njit(cache=True)
def _find(parent, i):
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:  # path compression
        nxt = parent[i]
        parent[i] = root
        i = nxt
    return root


@njit(cache=True)
def _union(parent, a, b):
    ra = _find(parent, a)
    rb = _find(parent, b)
    if ra != rb:
        if ra < rb:
            parent[rb] = ra
        else:
            parent[ra] = rb


#: a cell this much narrower than ``link_m / sqrt(2)`` holds only mutually linked rows, whatever
#: the rounding of the cell index and of the squared distance (both are ~1e-16 relative)
_WHOLE_MARGIN = 1e-9


@njit(cache=True)
def union_links(parent, xy, link_m):
    """Union every pair of rows of ``xy (N, 2)`` within ``link_m`` (inclusive), metres, in ``parent``.

    A cell grid instead of all N^2 pairs. Where the rows are dense enough, the cells are
    ``link_m / sqrt(2)`` wide (a little less), so any two rows of one cell are linked: a cell is
    joined in one pass without a distance, and two cells need only one link between them, found by
    scanning their pairs until the first (none if the union-find already holds them together). A
    dense 10,000-agent swarm then costs about one check per cell pair instead of one per agent pair
    (the earlier all-neighbours grid was most of a 10,000-agent step). Where rows are sparse the
    cells are wider (at most ~4N of them) and every pair of neighbouring rows is checked.

    The partition is the all-pairs one, and :func:`_union` makes each root its set's smallest index
    whatever the order, so the labels are too. A non-finite position links to nothing (every
    comparison with it fails).
    """
    n = xy.shape[0]
    l2 = link_m * link_m
    lo_x, lo_y, hi_x, hi_y = np.inf, np.inf, -np.inf, -np.inf
    for i in range(n):
        x, y = xy[i, 0], xy[i, 1]
        if np.isfinite(x) and np.isfinite(y):
            lo_x, lo_y, hi_x, hi_y = min(lo_x, x), min(lo_y, y), max(hi_x, x), max(hi_y, y)
    if not hi_x >= lo_x:  # no finite position
        return
    per_axis = 2 * int(np.sqrt(n)) + 1  # at most ~4N cells, whatever link_m is
    span = max(hi_x - lo_x, hi_y - lo_y)
    half = link_m / np.sqrt(2.0) * (1.0 - _WHOLE_MARGIN)
    cell = max(half, span / per_axis)
    if not cell > 0.0:
        cell = 1.0
    nx_free, ny_free = int((hi_x - lo_x) / cell) + 1, int((hi_y - lo_y) / cell) + 1
    nx, ny = min(nx_free, per_axis + 1), min(ny_free, per_axis + 1)
    # whole cells: every two rows of a cell linked (no row was clamped into a cell it is not in)
    whole = link_m > 0.0 and cell <= half and nx == nx_free and ny == ny_free
    reach = 1 if not cell < link_m else int(np.ceil(link_m / cell))  # cells a link may span
    cell_of = np.full(n, -1, dtype=np.int64)
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        x, y = xy[i, 0], xy[i, 1]
        if np.isfinite(x) and np.isfinite(y):
            c = min(int((x - lo_x) / cell), nx - 1) * ny + min(int((y - lo_y) / cell), ny - 1)
            cell_of[i] = c
            start[c + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    members = np.empty(start[nx * ny], dtype=np.int64)
    sx = np.empty(start[nx * ny])  # the members' coordinates in cell order (contiguous reads)
    sy = np.empty(start[nx * ny])
    fill = start[:-1].copy()
    for i in range(n):
        c = cell_of[i]
        if c >= 0:
            members[fill[c]], sx[fill[c]], sy[fill[c]] = i, xy[i, 0], xy[i, 1]
            fill[c] += 1
    for c in range(nx * ny):  # within each cell
        a0, a1 = start[c], start[c + 1]
        for a in range(a0, a1):
            if whole:
                if a > a0:
                    _union(parent, members[a0], members[a])
                continue
            for b in range(a + 1, a1):
                dx, dy = sx[a] - sx[b], sy[a] - sy[b]
                if dx * dx + dy * dy <= l2:
                    _union(parent, members[a], members[b])
    # between cells: each unordered pair of cells once (the half of the stencil after the cell)
    slack = 1.0 - 4.0 * _WHOLE_MARGIN  # a cell pair farther apart than the link range (with margin) is skipped
    for c in range(nx * ny):
        a0, a1 = start[c], start[c + 1]
        if a0 == a1:
            continue
        cx, cy = c // ny, c % ny
        for ox in range(0, reach + 1):
            if cx + ox >= nx:
                break
            for oy in range(-reach, reach + 1):
                if (ox == 0 and oy <= 0) or cy + oy < 0 or cy + oy >= ny:
                    continue
                gx, gy = max(ox - 1, 0) * cell * slack, max(abs(oy) - 1, 0) * cell * slack
                if gx * gx + gy * gy > l2:
                    continue
                d = (cx + ox) * ny + cy + oy
                b0, b1 = start[d], start[d + 1]
                if b0 == b1 or (whole and _find(parent, members[a0]) == _find(parent, members[b0])):
                    continue
                linked = False
                for a in range(a0, a1):
                    for b in range(b0, b1):
                        dx, dy = sx[a] - sx[b], sy[a] - sy[b]
                        if dx * dx + dy * dy <= l2:
                            _union(parent, members[a], members[b])
                            linked = whole  # whole cells: one link joins them, the rest changes nothing
                            if linked:
                                break
                    if linked:
                        break


@njit(cache=True)
def component_labels(ground_xy, uav_xy, ground_link_m, radio_m):
    """Union-find over ground agents (0..N-1) and UAVs (N..N+U-1); returns (N+U,) root labels."""
    n = ground_xy.shape[0]
    u = uav_xy.shape[0]
    parent = np.arange(n + u)
    r2 = radio_m * radio_m
    union_links(parent, ground_xy, ground_link_m)
    for a in range(u):
        for b in range(a + 1, u):
            dx = uav_xy[a, 0] - uav_xy[b, 0]
            dy = uav_xy[a, 1] - uav_xy[b, 1]
            if dx * dx + dy * dy <= r2:
                _union(parent, n + a, n + b)
        for i in range(n):
            dx = uav_xy[a, 0] - ground_xy[i, 0]
            dy = uav_xy[a, 1] - ground_xy[i, 1]
            if dx * dx + dy * dy <= r2:
                _union(parent, i, n + a)
    for i in range(n + u):
        parent[i] = _find(parent, i)
    return parent


@njit(cache=True)
def _metrics_kernel(ground_xy, uav_xy, ground_link_m, radio_m):
    n = ground_xy.shape[0]
    labels = component_labels(ground_xy, uav_xy, ground_link_m, radio_m)
    sizes = np.zeros(labels.shape[0], dtype=np.int64)
    for i in range(n):
        sizes[labels[i]] += 1
    components = 0
    top = np.zeros(3, dtype=np.int64)
    for s in sizes:
        if s > 0:
            components += 1
            if s > top[0]:
                top[2] = top[1]
                top[1] = top[0]
                top[0] = s
            elif s > top[1]:
                top[2] = top[1]
                top[1] = s
            elif s > top[2]:
                top[2] = s
    r2 = radio_m * radio_m
    covered = 0
    for i in range(n):
        for a in range(uav_xy.shape[0]):
            dx = uav_xy[a, 0] - ground_xy[i, 0]
            dy = uav_xy[a, 1] - ground_xy[i, 1]
            if dx * dx + dy * dy <= r2:
                covered += 1
                break
    return components, top[0], top[1], top[2], covered


def step_metrics(
    ground_xy_m: np.ndarray, uav_xy_m: np.ndarray, ground_link_range_m: float, radio_range_m: float
) -> StepMetrics:
    """Connected components over ground agents (UAVs as relays), top-3 sizes, and coverage.

    Args:
        ground_xy_m: ``(N, 2)`` ground positions, metres.
        uav_xy_m: ``(U, 2)`` UAV positions, metres (U may be 0).
        ground_link_range_m: ground-ground link range, metres.
        radio_range_m: R, for ground-UAV and UAV-UAV links, metres.
    """
    g = np.ascontiguousarray(ground_xy_m, dtype=np.float64).reshape(-1, 2)
    u = np.ascontiguousarray(uav_xy_m, dtype=np.float64).reshape(-1, 2)
    c, a, b, d, cov = _metrics_kernel(g, u, float(ground_link_range_m), float(radio_range_m))
    return StepMetrics(int(c), int(a), int(b), int(d), int(cov))


def step_metrics_networkx(
    ground_xy_m: np.ndarray, uav_xy_m: np.ndarray, ground_link_range_m: float, radio_range_m: float
) -> StepMetrics:
    """Reference implementation of :func:`step_metrics` with networkx, for tests."""
    import networkx as nx  # noqa: PLC0415 - 0.2 s, for this test reference only

    n, u = len(ground_xy_m), len(uav_xy_m)
    graph = nx.Graph()
    graph.add_nodes_from(range(n + u))
    nodes = np.vstack([np.reshape(ground_xy_m, (-1, 2)), np.reshape(uav_xy_m, (-1, 2))])
    for i in range(n + u):
        for j in range(i + 1, n + u):
            d2 = float(((nodes[i] - nodes[j]) ** 2).sum())
            limit = ground_link_range_m if (i < n and j < n) else radio_range_m
            if d2 <= limit**2:
                graph.add_edge(i, j)
    sizes = sorted(
        (sum(1 for v in comp if v < n) for comp in nx.connected_components(graph)), reverse=True
    )
    sizes = [s for s in sizes if s > 0] + [0, 0, 0]
    return StepMetrics(
        components=sum(1 for s in sizes if s > 0),
        largest=sizes[0],
        second=sizes[1],
        third=sizes[2],
        coverage=coverage(np.reshape(ground_xy_m, (-1, 2)), np.reshape(uav_xy_m, (-1, 2)), radio_range_m),
    )


def paper_statistics(components: np.ndarray, largest: np.ndarray, n_ground: int) -> dict[str, float]:
    """The statistics the paper's claims are stated in, over the steps of a run.

    Args:
        components: ``(T,)`` number of components per step.
        largest: ``(T,)`` largest component size per step.
        n_ground: N, the number of ground agents (the paper: 100, so 90% of N is "> 90").

    Returns:
        Fractions of steps (0..1) and the median number of components.
    """
    components = np.asarray(components)
    largest = np.asarray(largest)
    if components.size == 0:
        return {}
    return {
        "frac_one_component": float(np.mean(components == 1)),
        "frac_largest_gt_90pct": float(np.mean(largest > 0.9 * n_ground)),
        "frac_all_in_one_component": float(np.mean(largest == n_ground)),
        "frac_components_lt_20": float(np.mean(components < 20)),
        "frac_largest_gt_70pct": float(np.mean(largest > 0.7 * n_ground)),
        "median_components": float(np.median(components)),
        "mean_components": float(np.mean(components)),
        "mean_largest": float(np.mean(largest)),
    }
