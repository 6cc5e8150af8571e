"""The engines' batched observations (planner.types.make_observations) are make_observation's, one by one."""

from __future__ import annotations

import numpy as np
import pytest

from planner.picture import make_payload
from planner.types import (
    UavBroadcast,
    make_local_view,
    make_observation,
    make_observations,
    make_observations_batched,
)

FIELDS = ("neighbour_ids", "neighbours_xy_m", "neighbours_velocity_xy_m_s", "neighbours_coverage",
          "neighbours_time_s")


def _same(a, b) -> None:
    assert a.local is b.local
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), f
        assert not x.flags.writeable
    assert len(a.neighbour_payloads) == len(b.neighbour_payloads)
    for p, q in zip(a.neighbour_payloads, b.neighbour_payloads):
        assert (p is None) == (q is None)
        if p is not None:
            assert p.ground_xy_m.tobytes() == q.ground_xy_m.tobytes() and p.plan_leader == q.plan_leader


def _views(r, u: int) -> list:
    return [make_local_view(i, 3, 3.0, r.uniform(0, 1000, 2), r.normal(0, 1, 2), np.zeros((0, 2)), np.zeros((0, 2)),
                            np.zeros(0, np.int64), 300.0, 1000.0, 1.0) for i in range(u)]


def _cast(r, i: int) -> UavBroadcast:
    """UAV ``i``'s broadcast: float64 or float32, sometimes garbled (NaN, inf), payload or none."""
    xy = r.uniform(0, 1000, 2).astype(r.choice([np.float64, np.float32]))
    if r.random() < 0.15:
        xy[int(r.integers(0, 2))] = r.choice([np.nan, np.inf])
    pay = make_payload((np.arange(3), r.uniform(0, 1000, (3, 2)), np.zeros((3, 2)), np.zeros(3), np.zeros(3, np.int64)),
                       None, None) if r.random() < 0.5 else None
    return UavBroadcast(i, xy, r.normal(0, 2, 2), int(r.integers(0, 50)), 3.0, pay)


@pytest.mark.parametrize("seed", range(12))
def test_batched_observations_equal_the_one_by_one_ones(seed):
    """Random radios: a UAV hearing itself, nobody, everybody, garbled broadcasts (NaN, inf),
    payloads or none, float32 positions; each receiver's list in its own order."""
    r = np.random.default_rng(seed)
    u = int(r.integers(1, 12))
    views = _views(r, u)
    casts = [_cast(r, i) for i in range(u)]
    received = [[casts[j] for j in r.permutation(u) if r.random() < 0.7] for _ in range(u)]
    for a, b in zip(make_observations(views, received), [make_observation(v, h) for v, h in zip(views, received)]):
        _same(a, b)


def test_an_observation_holds_only_what_its_receiver_heard():
    """Two receivers of one step: what only the other heard is in no array of this one's."""
    views = [make_local_view(i, 0, 0.0, np.zeros(2), np.zeros(2), np.zeros((0, 2)), np.zeros((0, 2)),
                             np.zeros(0, np.int64), 300.0, 1000.0, 1.0) for i in range(3)]
    casts = [UavBroadcast(i, np.full(2, 100.0 * (i + 1)), np.zeros(2), i, 0.0, None) for i in range(3)]
    obs = make_observations(views, [[casts[1]], [casts[0], casts[2]], []])
    assert obs[0].neighbour_ids.tolist() == [1] and obs[0].neighbours_xy_m.tolist() == [[200.0, 200.0]]
    assert obs[1].neighbour_ids.tolist() == [0, 2] and obs[2].n_neighbours == 0
    assert obs[0].neighbours_xy_m.base is not obs[1].neighbours_xy_m.base


@pytest.mark.parametrize("few", [0, 10**6])  # who heard what as the (U, K) matrix, or as lists
@pytest.mark.parametrize("seed", range(12))
def test_observations_from_a_radio_delivery_equal_the_one_by_one_ones(seed, few, monkeypatch):
    """The in-process radio's form (each delivered broadcast with its receivers, some delivered
    twice as a latency queue can, to receivers that include the sender): every receiver's
    observation is make_observation of what it heard, in delivery order."""
    monkeypatch.setattr("planner.types._FEW_PAIRS", few)
    r = np.random.default_rng(100 + seed)
    u = int(r.integers(1, 12))
    views = _views(r, u)
    delivered, receivers = [], []
    for i in list(range(u)) + [int(x) for x in r.integers(0, u, 3)]:
        delivered.append(_cast(r, i))
        receivers.append(sorted(int(j) for j in np.flatnonzero(r.random(u) < 0.7)))
    heard = [[b for b, rs in zip(delivered, receivers) if i in rs] for i in range(u)]
    for a, b in zip(make_observations_batched(views, delivered, receivers),
                    [make_observation(v, h) for v, h in zip(views, heard)]):
        _same(a, b)
