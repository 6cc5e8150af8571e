"""The tracker's compiled step gives numpy's numbers bit for bit (the pinned runs depend on it).

The reference below is the tracker's step as it was written in numpy before it was compiled
(planner/_track_kernel.py says which numpy orders of operation the kernel repeats).
"""

import numpy as np
import pytest

from planner.tracking import GroundTracker, TrackerParams, gain_and_covariance, measurement_noise, process_noise, transition


class NumpyTracker:
    """The batched tracker in plain numpy, covariances computed per track (no memo)."""

    def __init__(self, p: TrackerParams) -> None:
        self.p, self.r = p, measurement_noise(p)
        self.p0 = np.diag([p.position_std_m**2] * 2 + [p.velocity_std_m_s**2] * 2)
        self.ids, self.x, self.cov, self.heard = np.zeros(0, np.int64), np.zeros((0, 4)), np.zeros((0, 4, 4)), np.zeros(0)
        self.time_s = None

    def step(self, time_s, ids, xy, vel):
        ids = np.asarray(ids, dtype=np.int64)
        z = np.concatenate([np.asarray(xy, float).reshape(-1, 2), np.asarray(vel, float).reshape(-1, 2)], axis=1)
        ok = np.all(np.isfinite(z), axis=1)
        ids, z = ids[ok], z[ok]
        uniq, first_rev = np.unique(ids[::-1], return_index=True)
        ids, z = uniq, z[::-1][first_rev]
        dt = 0.0 if self.time_s is None else max(time_s - self.time_s, 0.0)
        self.time_s = time_s if self.time_s is None else max(time_s, self.time_s)
        if dt > 0.0 and len(self.ids):
            f, q = transition(dt), process_noise(dt, self.p.accel_std_m_s2)
            self.x = self.x @ f.T
            self.cov = np.array([f @ c @ f.T + q for c in self.cov]).reshape(-1, 4, 4)
        known = np.isin(ids, self.ids)
        rows = np.searchsorted(self.ids, ids[known])
        for r, zz in zip(rows, z[known]):
            gain, cov = gain_and_covariance(self.cov[r][None], self.r)
            self.x[r] = self.x[r] + np.einsum("kij,kj->ki", gain, (zz - self.x[r])[None])[0]
            self.cov[r] = cov[0]
            self.heard[r] = self.time_s
        new = ~known
        self.ids = np.concatenate([self.ids, ids[new]])
        self.x = np.concatenate([self.x, z[new]])
        self.cov = np.concatenate([self.cov, np.repeat(self.p0[None], new.sum(), axis=0)])
        self.heard = np.concatenate([self.heard, np.full(new.sum(), self.time_s)])
        order = np.argsort(self.ids, kind="stable")
        keep = (self.time_s - self.heard[order]) <= self.p.timeout_s
        order = order[keep]
        self.ids, self.x, self.cov, self.heard = self.ids[order], self.x[order], self.cov[order], self.heard[order]
        return self.ids.copy(), self.x[:, :2].copy(), self.x[:, 2:].copy()


def _reports(rng, truth, vel, t):
    ids = np.flatnonzero(rng.random(truth.shape[0]) > 0.4)
    xy = truth[ids] + rng.normal(0, 0.5, (ids.size, 2))
    v = vel[ids] + rng.normal(0, 0.2, (ids.size, 2))
    if t % 7 == 3 and ids.size > 2:  # a garbled report
        xy[1, 0] = np.nan
    if t % 5 == 2 and ids.size > 3:  # two batches in one step: repeated ids, not sorted
        ids = np.concatenate([ids, ids[:3][::-1]])
        xy = np.concatenate([xy, xy[:3][::-1] + 1.0])
        v = np.concatenate([v, v[:3][::-1]])
    return ids, xy, v


@pytest.mark.parametrize("clock", ["lockstep-1s", "lockstep-0.25s", "jittery"])
def test_compiled_step_equals_numpy_bit_for_bit(clock):
    rng = np.random.default_rng(11)
    params = TrackerParams(timeout_s=2.5)
    fast, ref = GroundTracker(params), NumpyTracker(params)
    truth, vel = rng.uniform(0, 500, (40, 2)), rng.normal(0, 2, (40, 2))
    t = 0.0
    for k in range(120):
        t += {"lockstep-1s": 1.0, "lockstep-0.25s": 0.25, "jittery": rng.uniform(0.05, 1.5)}[clock]
        truth = truth + vel
        ids, xy, v = _reports(rng, truth, vel, k)
        if k % 17 in (5, 6, 7):  # silence: tracks coast, then time out
            ids, xy, v = ids[:0], xy[:0], v[:0]
        a, b = fast.step(t, ids, xy, v), ref.step(t, ids, xy, v)
        for x, y in zip(a, b):
            assert x.tobytes() == y.tobytes(), (clock, k)
    assert len(fast) > 0


def test_einsum_sums_a_row_as_the_kernel_does():
    """numpy's einsum adds a 4-term row as (a0 + a2) + (a1 + a3); the kernel relies on it."""
    rng = np.random.default_rng(2)
    g, d = rng.normal(size=(20000, 4, 4)), rng.normal(size=(20000, 4)) * rng.uniform(0, 1e3, (20000, 1))
    pair = (g[:, :, 0] * d[:, None, 0] + g[:, :, 2] * d[:, None, 2]) + (g[:, :, 1] * d[:, None, 1] + g[:, :, 3] * d[:, None, 3])
    assert np.einsum("kij,kj->ki", g, d).tobytes() == pair.tobytes()


def test_within_is_the_numpy_range_filter():
    rng = np.random.default_rng(4)
    tr = GroundTracker()
    xy = rng.uniform(0, 1000, (300, 2))
    xy[:4] = [[800.0, 500.0], [500.0, 800.0], [500.0 + 300.0 / np.sqrt(2), 500.0 + 300.0 / np.sqrt(2)], [200.0, 500.0]]
    tr.step(0.0, np.arange(300), xy, rng.normal(0, 1, (300, 2)))
    ids, est, vel = tr.step(1.0, [], np.zeros((0, 2)), np.zeros((0, 2)))
    for centre in ([500.0, 500.0], [0.0, 0.0], [999.9, 1.0]):
        d = est - np.asarray(centre)
        near = d[:, 0] ** 2 + d[:, 1] ** 2 <= 300.0**2
        got = tr.within(centre, 300.0)
        assert all(a.tobytes() == b.tobytes() for a, b in zip(got, (ids[near], est[near], vel[near])))


def test_trackers_share_a_memo_only_within_a_thread():
    """Two runs in two threads of one process (a Dask worker) must not intern into one table."""
    import threading

    here = [GroundTracker(), GroundTracker()]
    there = []
    t = threading.Thread(target=lambda: there.append(GroundTracker()))
    t.start()
    t.join()
    assert here[0]._table is here[1]._table
    assert there[0]._table is not here[0]._table


def test_process_noise_is_filterpys_bit_for_bit():
    """Q is written out (filterpy's import is slow); it must stay filterpy's to the last bit."""
    from filterpy.common import Q_discrete_white_noise

    from planner.tracking import process_noise

    rng = np.random.default_rng(7)
    for dt, std in [(1.0, 0.3), (0.25, 0.3), (0.1, 2.0), *zip(rng.uniform(1e-3, 5, 50), rng.uniform(1e-3, 3, 50))]:
        want = Q_discrete_white_noise(dim=2, dt=dt, var=std**2, block_size=2, order_by_dim=False)
        got = process_noise(float(dt), float(std))
        assert got.tobytes() == want.tobytes(), (dt, std)
