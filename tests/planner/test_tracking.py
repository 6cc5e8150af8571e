"""Ground tracker: the batched CV Kalman filter equals filterpy's KalmanFilter per agent."""

import numpy as np
import pytest

from planner.tracking import GroundTracker, TrackerParams


def _feed(tracker, rng, steps=30):
    out = None
    truth = rng.uniform(0, 100, (8, 2))
    vel = rng.normal(0, 1, (8, 2))
    for t in range(steps):
        truth = truth + vel
        heard = rng.random(8) > 0.3
        ids = np.flatnonzero(heard)
        out = tracker.step(float(t), ids, truth[ids] + rng.normal(0, 0.3, (ids.size, 2)),
                           vel[ids] + rng.normal(0, 0.1, (ids.size, 2)))
    return out


def test_batched_equals_filterpy_reference():
    a = _feed(GroundTracker(TrackerParams(backend="batched")), np.random.default_rng(3))
    b = _feed(GroundTracker(TrackerParams(backend="filterpy")), np.random.default_rng(3))
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9)


def test_tracks_created_coast_and_drop_after_silence():
    tr = GroundTracker(TrackerParams(timeout_s=2.0))
    ids, xy, vel = tr.step(0.0, [5, 700], [[0.0, 0.0], [10.0, 10.0]], [[1.0, 0.0], [0.0, 0.0]])
    assert ids.tolist() == [5, 700]
    ids, xy, _ = tr.step(1.0, [700], [[10.0, 10.0]], [[0.0, 0.0]])
    assert ids.tolist() == [5, 700] and xy[0, 0] == pytest.approx(1.0)  # coasting on its velocity
    ids, _, _ = tr.step(3.5, [700], [[10.0, 10.0]], [[0.0, 0.0]])
    assert ids.tolist() == [700]


def test_nan_reports_ignored():
    tr = GroundTracker()
    ids, xy, _ = tr.step(0.0, [1, 2], [[np.nan, 0.0], [1.0, 1.0]], [[0.0, 0.0], [0.0, 0.0]])
    assert ids.tolist() == [2] and np.all(np.isfinite(xy))


def test_covariance_table_starting_afresh_changes_no_number(monkeypatch):
    """The memo of distinct covariances is bounded; emptying it must not change any estimate."""
    import planner.tracking as tracking

    ref = _feed(GroundTracker(), np.random.default_rng(5), steps=60)
    monkeypatch.setattr(tracking, "_TABLE_LIMIT", 3)
    small = _feed(GroundTracker(), np.random.default_rng(5), steps=60)
    for x, y in zip(ref, small):
        assert x.tobytes() == y.tobytes()


def test_a_new_step_length_every_step_keeps_the_memo_bounded():
    """Reports on a real-time clock: every dt differs; the memo must not grow with the run."""
    tr = GroundTracker()
    t = 0.0
    rng = np.random.default_rng(1)
    for _ in range(300):
        t += 1.0 + rng.uniform(-0.05, 0.05)
        tr.step(t, np.arange(5), rng.uniform(0, 100, (5, 2)), np.zeros((5, 2)))
    assert tr._table.n_steps <= 17 and len(tr._fq) <= 17  # noqa: SLF001
