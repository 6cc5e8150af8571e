"""Survivability metrics: the union-find fast path agrees with networkx; paper geometry holds."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from groundsim import metrics


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(0, 80),
    u=st.integers(0, 6),
    link=st.floats(0.0, 150.0),
    radio=st.floats(0.0, 400.0),
)
def test_fast_metrics_match_networkx(seed, n, u, link, radio):
    rng = np.random.default_rng(seed)
    ground = rng.uniform(0, 1000, size=(n, 2))
    uavs = rng.uniform(0, 1000, size=(u, 2))
    assert metrics.step_metrics(ground, uavs, link, radio) == metrics.step_metrics_networkx(ground, uavs, link, radio)


def test_initial_square_is_a_connected_relay_network():
    # The paper's 300 x 300 square with R = 300: adjacent UAVs are exactly R apart (inclusive link).
    uavs = np.array([[350.0, 350.0], [350.0, 650.0], [650.0, 650.0], [650.0, 350.0]])
    ground = np.array([[350.0, 60.0], [650.0, 940.0], [60.0, 650.0], [940.0, 350.0]])  # one per UAV, 290 m off
    m = metrics.step_metrics(ground, uavs, 0.0, 300.0)
    assert (m.components, m.largest, m.coverage) == (1, 4, 4)


def test_uncovered_agents_are_separate_components_unless_linked_on_the_ground():
    ground = np.array([[0.0, 0.0], [20.0, 0.0], [500.0, 500.0]])
    no_uav = np.zeros((0, 2))
    assert metrics.step_metrics(ground, no_uav, 30.0, 300.0) == metrics.StepMetrics(2, 2, 1, 0, 0)
    assert metrics.step_metrics(ground, no_uav, 10.0, 300.0).components == 3


def test_paper_statistics_thresholds():
    comps = np.array([1, 1, 2, 30])
    largest = np.array([100, 95, 80, 60])
    s = metrics.paper_statistics(comps, largest, 100)
    assert s["frac_one_component"] == 0.5
    assert s["frac_largest_gt_90pct"] == 0.5
    assert s["frac_all_in_one_component"] == 0.25
    assert s["frac_components_lt_20"] == 0.75
    assert s["frac_largest_gt_70pct"] == 0.75
    assert s["median_components"] == 1.5


def _all_pairs_parent(xy, link):
    """The all-pairs union the cell grid replaced (survnet before issue 23)."""
    parent = np.arange(len(xy))
    for i in range(len(xy)):
        for j in range(i + 1, len(xy)):
            d = xy[i] - xy[j]
            if d[0] * d[0] + d[1] * d[1] <= link * link:
                metrics._union(parent, i, j)
    return np.array([metrics._find(parent, i) for i in range(len(xy))])


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(0, 300), link=st.sampled_from([0.0, 0.5, 7.0, 30.0, 1e4]),
       spread=st.sampled_from([1.0, 100.0, 1000.0, 1e6]))
def test_the_cell_grid_links_exactly_the_pairs_all_pairs_links(seed, n, link, spread):
    """Clustered and spread-out agents, duplicates, links of 0 and wider than the field, NaN and inf
    positions: the grid's labels (each component's smallest index) are the all-pairs ones."""
    r = np.random.default_rng(seed)
    xy = np.round(r.uniform(0, spread, (n, 2)) * r.choice([1.0, 0.001], (n, 1)), 1)  # some near 0, ties
    if n > 3:
        xy[1] = xy[0]
        xy[2, 0], xy[3, 1] = np.nan, np.inf
    parent = np.arange(n)
    metrics.union_links(parent, xy, link)
    assert [metrics._find(parent, i) for i in range(n)] == _all_pairs_parent(xy, link).tolist()


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(500, 2500), link=st.sampled_from([0.0, 3.0, 10.0, 30.0]),
       spread=st.sampled_from([100.0, 400.0]), stretched=st.booleans())
def test_dense_swarms_whose_cells_are_joined_whole_link_exactly_the_all_pairs_components(seed, n, link, spread,
                                                                                         stretched):
    """Dense enough that the grid's cells are narrower than L / sqrt(2) (joined without distances,
    two cells by their first link): positions on a 0.5 m lattice, so many pairs sit at exactly L
    and on cell edges. ``link`` 0: L just wide enough for such cells (a few links per agent, many
    components, so a wrongly joined cell shows). Labels equal the all-pairs components' smallest
    indices (scipy's). ``stretched``: one agent far away widens the cells to 1.5 L (dense cells
    checked pair by pair, every link between two cells counts)."""
    if link == 0.0:
        link = 1.02 * np.sqrt(2.0) * spread / (2 * int(np.sqrt(n)) + 1)
    from scipy.sparse import coo_matrix  # noqa: PLC0415 - test reference only
    from scipy.sparse.csgraph import connected_components  # noqa: PLC0415

    r = np.random.default_rng(seed)
    xy = np.round(r.uniform(0, spread, (n, 2)) * 2.0) / 2.0
    if stretched:
        xy[-1] = np.full(2, (2 * int(np.sqrt(n)) + 1) * 1.5 * link)  # cells 1.5 L wide
    d2 = ((xy[:, None, :] - xy[None, :, :]) ** 2).sum(axis=2)
    i, j = np.nonzero(d2 <= link * link)
    _, comp = connected_components(coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)), directed=False)
    smallest = np.full(comp.max() + 1, n)
    np.minimum.at(smallest, comp, np.arange(n))
    parent = np.arange(n)
    metrics.union_links(parent, xy, link)
    assert [metrics._find(parent, k) for k in range(n)] == smallest[comp].tolist()
