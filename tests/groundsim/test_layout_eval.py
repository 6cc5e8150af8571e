"""The fast layout evaluator equals groundsim.metrics.step_metrics exactly."""

import numpy as np
import pytest

from groundsim.layout_eval import evaluate_layouts, ground_clusters, layout_metrics
from groundsim.metrics import step_metrics


@pytest.mark.parametrize("link_m", [30.0, 50.0, 100.0])
def test_evaluator_equals_step_metrics_on_random_layouts(link_m):
    rng = np.random.default_rng(7)
    checked = 0
    for trial in range(40):
        n = int(rng.integers(0, 120))
        # mixtures of clumps and uniform agents, on and off grid points, so links at exactly L/R occur
        ground = rng.uniform(0, 1000, (n, 2))
        if trial % 3 == 0 and n:
            ground = np.round(ground / 10.0) * 10.0
        labels, sizes = ground_clusters(ground, link_m)
        u = int(rng.integers(0, 7))
        layouts = rng.uniform(-100, 1100, (50, u, 2))
        if trial % 2 == 0:
            layouts = np.round(layouts / 50.0) * 50.0
        comps, largest, cov, _ = evaluate_layouts(ground, labels, sizes, np.zeros(n), layouts, 300.0)
        for q in range(len(layouts)):
            ref = step_metrics(ground, layouts[q], link_m, 300.0)
            assert (comps[q], largest[q], cov[q]) == (ref.components, ref.largest, ref.coverage)
            checked += 1
    assert checked == 40 * 50


def test_exact_boundary_links_count():
    ground = np.array([[0.0, 0.0], [30.0, 0.0], [330.0, 0.0], [900.0, 900.0]])
    uav = np.array([[330.0, 300.0], [330.0, 600.0]])
    assert layout_metrics(ground, uav, 30.0, 300.0) == tuple(
        getattr(step_metrics(ground, uav, 30.0, 300.0), k) for k in ("components", "largest", "coverage"))


def test_weighted_coverage_counts_weights_of_covered_agents():
    ground = np.array([[0.0, 0.0], [500.0, 500.0], [510.0, 500.0]])
    labels, sizes = ground_clusters(ground, 30.0)
    w = np.array([1.0, 0.5, 0.25])
    _, _, cov, wcov = evaluate_layouts(ground, labels, sizes, w, np.array([[[500.0, 600.0]]]), 300.0)
    assert cov[0] == 2 and wcov[0] == pytest.approx(0.75)
