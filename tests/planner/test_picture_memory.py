"""The shared picture's compiled tables (planner/_picture_kernels.py) hold what the numpy ones held, bit for bit.

The reference below is the numpy SharedPicture the kernels replaced (survnet before issue 23's speed
work). Both are driven through the same random sequence of hearing, payloads (with duplicates,
negative ids, equal times over fewer hops), sender states, payload building and forgetting.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner.picture import (
    ADSB_FRAME_B,
    HEADER_FRAME_B,
    PLAN_ENTRY_FRAME_B,
    UAV_STATE_FRAME_B,
    copy_payload,
    make_payload,
    predict_track,
)
from planner.picture_memory import SharedPicture


class _RefTable:
    def __init__(self) -> None:
        self.xy, self.vel = np.zeros((0, 2)), np.zeros((0, 2))
        self.t, self.hops = np.zeros(0), np.zeros(0, dtype=np.int64)
        self.valid, self.sent_s = np.zeros(0, dtype=bool), np.zeros(0)

    def _grow(self, max_id: int) -> None:
        n = len(self.t)
        if max_id < n:
            return
        extra = max(max_id + 1 - n, n)
        self.xy = np.vstack([self.xy, np.zeros((extra, 2))])
        self.vel = np.vstack([self.vel, np.zeros((extra, 2))])
        self.t = np.concatenate([self.t, np.full(extra, -np.inf)])
        self.hops = np.concatenate([self.hops, np.zeros(extra, dtype=np.int64)])
        self.valid = np.concatenate([self.valid, np.zeros(extra, dtype=bool)])
        self.sent_s = np.concatenate([self.sent_s, np.full(extra, -np.inf)])

    def put(self, ids, xy, vel, t, hops) -> None:
        ids = np.asarray(ids, dtype=np.int64)
        if ids.size == 0:
            return
        if ids.min() < 0:
            keep = ids >= 0
            ids, xy, vel, t, hops = ids[keep], xy[keep], vel[keep], np.asarray(t)[keep], np.asarray(hops)[keep]
            if ids.size == 0:
                return
        self._grow(int(ids.max()))
        t = np.full(ids.shape, t, dtype=np.float64) if np.ndim(t) == 0 else np.asarray(t, dtype=np.float64)
        hops = np.full(ids.shape, hops, dtype=np.int64) if np.ndim(hops) == 0 else np.asarray(hops, dtype=np.int64)
        newer = (t > self.t[ids]) | ((t == self.t[ids]) & (hops < self.hops[ids]) & self.valid[ids])
        i = ids[newer]
        self.xy[i] = np.asarray(xy)[newer]
        self.vel[i] = np.asarray(vel)[newer]
        self.t[i] = t[newer]
        self.hops[i] = hops[newer]
        self.valid[i] = True

    def alive(self, now_s, max_age_s):
        return np.flatnonzero(self.valid & (now_s - self.t <= max_age_s))


class _RefPicture:
    def __init__(self, uav_id, field_m, tau_s) -> None:
        self.uav_id, self.field_m, self.tau_s = uav_id, field_m, tau_s
        self.ground, self.uavs = _RefTable(), _RefTable()

    def observe(self, now_s, own_xy, own_vel, ids, xy, vel, radio_m, clear_margin_m) -> None:
        self.uavs.put([self.uav_id], np.reshape(own_xy, (1, 2)), np.reshape(own_vel, (1, 2)), now_s, 0)
        g = self.ground
        ids = np.asarray(ids, dtype=np.int64)
        old = np.flatnonzero(g.valid & (g.t < now_s))
        if old.size:
            pred = predict_track(g.xy[old], g.vel[old], now_s - g.t[old], self.field_m, self.tau_s)
            d2 = ((pred - np.asarray(own_xy)) ** 2).sum(axis=1)
            inside = old[d2 <= (radio_m - clear_margin_m) ** 2]
            if inside.size:
                heard = np.zeros(max(int(inside.max()), int(ids.max()) if ids.size else 0) + 1, dtype=bool)
                heard[ids[ids >= 0]] = True
                g.valid[inside[~heard[inside]]] = False
        g.put(ids, np.asarray(xy, dtype=np.float64).reshape(-1, 2), np.asarray(vel, dtype=np.float64).reshape(-1, 2),
              now_s, 0)

    def merge(self, p) -> None:
        self.ground.put(p.ground_ids, p.ground_xy_m, p.ground_vel_m_s, p.ground_t_s, p.ground_hops + 1)
        mine = p.uav_ids != self.uav_id
        self.uavs.put(p.uav_ids[mine], p.uav_xy_m[mine], p.uav_vel_m_s[mine], p.uav_t_s[mine], p.uav_hops[mine] + 1)

    def merge_sender_state(self, sender, xy, vel, t_s) -> None:
        self.uavs.put([sender], np.reshape(xy, (1, 2)), np.reshape(vel, (1, 2)), t_s, 1)

    def uav_states(self, now_s, max_age_s):
        u = self.uavs
        ids = u.alive(now_s, max_age_s)
        age = now_s - u.t[ids]
        xy = np.clip(u.xy[ids] + u.vel[ids] * np.minimum(age, 5.0)[:, None], 0.0, self.field_m)
        return ids, xy, age

    def payload(self, now_s, share_age_s, uav_age_s, room_b, plan=None):
        room = room_b - HEADER_FRAME_B
        if plan is not None:
            need = PLAN_ENTRY_FRAME_B * len(plan[2])
            plan = plan if need <= room else None
            room -= need if plan is not None else 0
        u = self.uavs
        uid = np.array([i for i in u.alive(now_s, uav_age_s) if i != self.uav_id], dtype=np.int64)
        uid = uid[: int(max(room, 0) // UAV_STATE_FRAME_B)] if np.isfinite(room) else uid
        room -= UAV_STATE_FRAME_B * len(uid)
        g = self.ground
        gid = g.alive(now_s, share_age_s)
        gid = gid[np.lexsort((gid, -g.t[gid], g.sent_s[gid]))]
        if np.isfinite(room):
            gid = gid[: int(max(room, 0) // ADSB_FRAME_B)]
        g.sent_s[gid] = now_s
        return make_payload((gid, g.xy[gid], g.vel[gid], g.t[gid], g.hops[gid]),
                            (uid, u.xy[uid], u.vel[uid], u.t[uid], u.hops[uid]), plan)


TABLE_FIELDS = ("xy", "vel", "t", "hops", "valid", "sent_s")
PAYLOAD_FIELDS = ("ground_ids", "ground_xy_m", "ground_vel_m_s", "ground_t_s", "ground_hops", "uav_ids", "uav_xy_m",
                  "uav_vel_m_s", "uav_t_s", "uav_hops", "plan_ids", "plan_xy_m")


def _same_tables(a, b) -> None:
    for name in ("ground", "uavs"):
        for f in TABLE_FIELDS:
            x, y = getattr(getattr(a, name), f), getattr(getattr(b, name), f)
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), (name, f)


def _same_payload(p, q) -> None:
    for f in PAYLOAD_FIELDS:
        x, y = getattr(p, f), getattr(q, f)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), f
        assert not x.flags.writeable
    assert (p.plan_leader, p.plan_t_s, p.plan_hops, p.size_bytes) == (q.plan_leader, q.plan_t_s, q.plan_hops,
                                                                     q.size_bytes)


def _random_payload(r, now, n_ids):
    k, m = int(r.integers(0, 25)), int(r.integers(0, 5))
    ids = r.integers(-2, n_ids, k)  # negative ids (dropped) and duplicates on purpose
    t = now - r.integers(0, 4, k).astype(float)
    uid = r.integers(0, 6, m)
    plan = None
    if r.random() < 0.3:
        plan = (int(r.integers(0, 4)), now - 1.0, np.arange(3), r.uniform(0, 1000, (3, 2)), int(r.integers(0, 3)))
    return make_payload((ids, r.uniform(0, 1000, (k, 2)), r.normal(0, 2, (k, 2)), t, r.integers(0, 3, k)),
                        (uid, r.uniform(0, 1000, (m, 2)), r.normal(0, 5, (m, 2)), now - r.integers(0, 8, m), r.integers(0, 2, m)),
                        plan)


@pytest.mark.parametrize("seed", range(8))
def test_compiled_picture_equals_the_numpy_picture(seed):
    r = np.random.default_rng(seed)
    n_ids = int(r.integers(5, 160))
    new, ref = SharedPicture(1, 1000.0, 30.0), _RefPicture(1, 1000.0, 30.0)
    truth = r.uniform(0, 1000, (n_ids, 2))
    for step in range(150):
        now = float(step)
        own = r.uniform(0, 1000, 2)
        heard = np.flatnonzero(np.hypot(*(truth - own).T) <= 300.0)
        vel = r.normal(0, 2, (len(heard), 2))
        for pic in (new, ref):
            pic.observe(now, own, np.zeros(2), heard, truth[heard], vel, 300.0, 40.0)
        for _ in range(int(r.integers(0, 3))):
            pay = _random_payload(r, now, n_ids)
            sender = int(r.integers(0, 6))
            sxy, svel, st = r.uniform(0, 1000, 2), r.normal(0, 3, 2), now - float(r.integers(0, 3))
            if r.random() < 0.5:
                for pic in (new, ref):
                    pic.merge(pay)
                    pic.merge_sender_state(sender, sxy, svel, st)
            else:  # as swarm-ga receives a broadcast: the header's state, then the payload (if any)
                pay = pay if r.random() < 0.8 else None
                new.receive(sender, sxy, svel, st, pay)
                ref.merge_sender_state(sender, sxy, svel, st)
                if pay is not None:
                    ref.merge(pay)
        if step % 7 == 3:  # negative information about UAVs (swarm-ga's rejoin)
            gone = r.integers(0, 6, 2)
            new.uavs.forget(gone)
            ref.uavs.valid[gone] = False
        age = float(r.choice([6.0, 1500.0]))
        for a, b in zip(new.uav_states(now, age), ref.uav_states(now, age)):
            assert a.tobytes() == b.tobytes()
        room = float(r.choice([0.0, 250.0, 2000.0, np.inf]))
        plan = (0, now, np.arange(2), r.uniform(0, 1000, (2, 2)), 0) if r.random() < 0.5 else None
        _same_payload(new.payload(now, 60.0, 6.0, room, plan), ref.payload(now, 60.0, 6.0, room, plan))
        _same_tables(new, ref)
        truth = np.clip(truth + r.normal(0, 3, truth.shape), 0, 1000)


def test_uav_states_are_fresh_arrays_each_call():
    pic = SharedPicture(0, 1000.0)
    pic.observe(0.0, np.array([10.0, 20.0]), np.zeros(2), np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 2)),
                300.0, 40.0)
    ids, xy, _ = pic.uav_states(0.0, 6.0)
    xy[:] = -1.0  # a caller may scribble on what it got ...
    assert pic.uav_states(0.0, 6.0)[1].tolist() == [[10.0, 20.0]]  # ... and the next caller is not affected


def test_receivers_share_a_built_payload_but_copy_one_whose_arrays_are_writable():
    """A payload built by make_payload is frozen through and through, so every receiver may hold
    the same one; a payload made from arrays its maker can still write is copied per receiver."""
    r = np.random.default_rng(0)
    built = _random_payload(r, 10.0, 50)
    assert copy_payload(built) is built
    assert all(not getattr(built, f).flags.writeable for f in PAYLOAD_FIELDS)
    for f in PAYLOAD_FIELDS:  # nor through a reshaped copy's own buffer
        base = getattr(built, f).base
        assert not isinstance(base, np.ndarray) or not base.flags.writeable
    xy = np.zeros((1, 2))
    own = dataclasses.replace(built, ground_ids=np.array([3]), ground_xy_m=xy, ground_vel_m_s=np.zeros((1, 2)),
                              ground_t_s=np.array([1.0]), ground_hops=np.array([0]))
    got = copy_payload(own)
    xy[0] = 7.0  # the maker writes its array after sending: the receiver's copy does not change
    assert got is not own and got.ground_xy_m.tolist() == [[0.0, 0.0]] and not got.ground_xy_m.flags.writeable


def test_a_packed_payload_is_received_as_its_fields_say_and_pickled_without_its_buffers():
    """SharedPicture.payload hands over two packed buffers (the receiver's kernel reads them whole):
    receiving it must write the same tables as receiving a payload of the same fields, and a
    pickled one (a checkpoint) carries its fields only."""
    import pickle

    from planner.picture import packed_parts

    r = np.random.default_rng(3)
    sender = SharedPicture(2, 1000.0, 30.0)
    for step in range(5):
        ids = r.choice(80, 30, replace=False)
        sender.observe(float(step), r.uniform(0, 1000, 2), np.zeros(2), ids, r.uniform(0, 1000, (30, 2)),
                       r.normal(0, 2, (30, 2)), 300.0, 40.0)
        sender.receive(int(r.integers(3, 6)), r.uniform(0, 1000, 2), r.normal(0, 2, 2), float(step), None)
    pay = sender.payload(5.0, 60.0, 6.0, 1500.0)
    assert packed_parts(pay) is not None and len(pay.ground_ids) > 0 and len(pay.uav_ids) > 0
    plain = pickle.loads(pickle.dumps(pay))
    assert packed_parts(plain) is None
    assert all(getattr(plain, f).tobytes() == getattr(pay, f).tobytes() for f in PAYLOAD_FIELDS)
    a, b = SharedPicture(1, 1000.0, 30.0), SharedPicture(1, 1000.0, 30.0)
    a.receive(2, np.array([5.0, 6.0]), np.zeros(2), 5.0, pay)
    b.receive(2, np.array([5.0, 6.0]), np.zeros(2), 5.0, plain)
    _same_tables(a, b)
    assert len(a.ground.alive(5.0, 60.0)) == len(pay.ground_ids)


def test_a_packed_payload_is_cut_to_a_budget_as_its_fields_are():
    """The engine's cut (truncate_payload) of survnet's packed payload, which all fits in one
    comparison, is the cut of a payload of the same fields: the same prefix, itself when it all fits
    (budgets of exactly its size, a byte less, fractional, none)."""
    import pickle

    from planner.picture import truncate_payload

    r = np.random.default_rng(8)
    sender = SharedPicture(2, 1000.0, 30.0)
    for step in range(30):
        ids = r.choice(80, int(r.integers(0, 30)), replace=False)
        sender.observe(float(step), r.uniform(0, 1000, 2), np.zeros(2), ids, r.uniform(0, 1000, (len(ids), 2)),
                       r.normal(0, 2, (len(ids), 2)), 300.0, 40.0)
        sender.receive(int(r.integers(3, 6)), r.uniform(0, 1000, 2), r.normal(0, 2, 2), float(step), None)
        plan = (2, float(step), np.arange(3), r.uniform(0, 1000, (3, 2)), 0) if step % 3 else None
        pay = sender.payload(float(step), 60.0, 6.0, float(r.choice([200.0, 2500.0, np.inf])), plan)
        plain = pickle.loads(pickle.dumps(pay))  # the same fields, not packed
        size = pay.size_bytes
        for budget in (size, size - 1, size + 0.5, size - 0.5, 0.0, 29.0, 95.0, np.inf):
            a, b = truncate_payload(pay, budget), truncate_payload(plain, budget)
            assert (a is pay) == (b is plain), (step, budget)
            _same_payload(a, b)


def test_observe_and_payload_in_one_call_is_observe_then_payload():
    """swarm-ga's broadcast folds its hearing in and builds its payload in one compiled call: the
    same tables, the same tracks marked sent and the same payload as the two calls one after the
    other (tables growing on the way, budgets from none to unlimited, with and without a plan)."""
    r = np.random.default_rng(11)
    one, two = SharedPicture(2, 1000.0, 30.0), SharedPicture(2, 1000.0, 30.0)
    for step in range(40):
        ids = r.choice(60 + 10 * step, int(r.integers(0, 30)), replace=False)
        args = (float(step), r.uniform(0, 1000, 2), r.normal(0, 2, 2), ids, r.uniform(0, 1000, (len(ids), 2)),
                r.normal(0, 2, (len(ids), 2)), 300.0, 40.0)
        sender = (int(r.integers(3, 6)), r.uniform(0, 1000, 2), r.normal(0, 2, 2), float(step), None)
        one.receive(*sender)
        two.receive(*sender)
        room = float(r.choice([0.0, 200.0, 2500.0, np.inf]))
        plan = (2, float(step), np.arange(3), r.uniform(0, 1000, (3, 2)), 0) if step % 3 else None
        together = one.observe_and_payload(*args, 60.0, 6.0, room, plan)
        two.observe(*args)
        _same_payload(together, two.payload(float(step), 60.0, 6.0, room, plan))
        _same_tables(one, two)  # (sent_s too: the tracks marked sent)


def test_receive_all_is_receive_one_at_a_time():
    """swarm-ga takes a step's receptions in one call: the same tables as receiving each in turn,
    with packed payloads (tables growing on the way), unpacked ones (a checkpoint's) and none."""
    import pickle

    r = np.random.default_rng(5)
    senders = [SharedPicture(s, 1000.0, 30.0) for s in (2, 3, 7)]
    one, two = SharedPicture(1, 1000.0, 30.0), SharedPicture(1, 1000.0, 30.0)
    for step in range(25):
        pays = []
        for s in senders:
            ids = r.choice(50 + 20 * step, int(r.integers(0, 30)), replace=False)
            s.observe(float(step), r.uniform(0, 1000, 2), np.zeros(2), ids, r.uniform(0, 1000, (len(ids), 2)),
                      r.normal(0, 2, (len(ids), 2)), 300.0, 40.0)
            pay = s.payload(float(step), 60.0, 6.0, float(r.choice([200.0, 2500.0, np.inf])))
            pays.append(r.choice([pay, pickle.loads(pickle.dumps(pay)), None], p=[0.6, 0.2, 0.2]))
        ids = [s.uav_id for s in senders]
        xy, vel = r.uniform(0, 1000, (3, 2)), r.normal(0, 2, (3, 2))
        times = [float(step) - 0.5 * k for k in range(3)]
        for k in range(3):
            one.receive(ids[k], xy[k], vel[k], times[k], pays[k])
        two.receive_all(ids, xy, vel, times, tuple(pays))
        _same_tables(one, two)
    assert len(two.ground.t) > 200  # (the tables grew while receiving)
