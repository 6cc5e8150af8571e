"""Compiled loops of the shared picture (planner/picture_memory.py): the same records, the same numbers.

Why compiled: a swarm-ga UAV folds its hearing and every payload it receives into its tables and
builds a payload every step; in numpy each of those was 15-40 calls on arrays of a few to a hundred
rows, most of a swarm-ga step. Each kernel here does what the numpy it replaced did, in its order
(tests/planner/test_picture_memory.py checks them against it):

* :func:`put_rows`: "newer" is judged against the table as it was before the batch, then the rows
  are written in order (a later duplicate wins), as numpy's fancy-index assignment did;
* a track's damping factor ``1 - exp(-age / tau)`` (:func:`planner.picture.track_damping`) is
  computed here, per row read, with the C library's ``exp``: numpy's float64 ``exp`` is the C
  library's except on a CPU with AVX512F, where numpy runs SIMD code of its own that differs in
  the last bit (on such a CPU the tracks' predictions moved by that bit when this moved here; on
  an AVX2 machine both are the same numbers, and every reference run's metrics stayed equal).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from groundsim.layout_eval import ground_clusters
from planner._layout_kernels import greedy_core
from planner.picture import ADSB_FRAME_B, UAV_STATE_FRAME_B


@njit(cache=True)
def put_rows(txy, tvel, tt, thops, tvalid, ids, xy, vel, t, hops):
    """Keep each record ``k`` if newer than the table's (or as new over fewer hops); in place.

    Negative ids are skipped. ``t``/``hops`` are ``(k,)``. Returns -1 when done, or the largest id
    if it is beyond the table (nothing written: grow the table, then call again).
    """
    n = ids.shape[0]
    top = -1
    for k in range(n):
        top = max(top, ids[k])
    if top >= tt.shape[0]:
        return top
    newer = np.zeros(n, dtype=np.bool_)
    for k in range(n):
        i = ids[k]
        if i >= 0:
            newer[k] = t[k] > tt[i] or (t[k] == tt[i] and hops[k] < thops[i] and tvalid[i])
    for k in range(n):
        if newer[k]:
            i = ids[k]
            txy[i, 0], txy[i, 1] = xy[k, 0], xy[k, 1]
            tvel[i, 0], tvel[i, 1] = vel[k, 0], vel[k, 1]
            tt[i] = t[k]
            thops[i] = hops[k]
            tvalid[i] = True
    return -1


@njit(cache=True)
def put_rows_at(txy, tvel, tt, thops, tvalid, ids, xy, vel, t, hops):
    """:func:`put_rows` with one time ``t`` (s) and hop count ``hops`` for every record."""
    n = ids.shape[0]
    return put_rows(txy, tvel, tt, thops, tvalid, ids, xy, vel, np.full(n, t), np.full(n, hops, dtype=np.int64))


@njit(cache=True)
def _damping(age_s, tau_s):
    """:func:`planner.picture.track_damping` of one age (s), the same operations in its order."""
    return 1.0 - np.exp(-age_s / tau_s)


@njit(cache=True)
def _predicted(x, v, tau_s, damp, field_m):
    """One coordinate of :func:`planner.picture.predict_track` given its damping factor."""
    p = x + v * tau_s * damp
    p = np.mod(p, 2.0 * field_m)
    return 2.0 * field_m - p if p > field_m else p


@njit(cache=True)
def drop_unheard(gxy, gvel, gt, gvalid, now_s, own_x, own_y, clear2, field_m, tau_s, heard_ids):
    """Negative information: invalidate the older tracks predicted within ``sqrt(clear2)`` of the UAV
    that it does not hear now (``heard_ids``)."""
    n = gt.shape[0]
    heard = np.zeros(n, dtype=np.bool_)
    for k in range(heard_ids.shape[0]):
        if 0 <= heard_ids[k] < n:
            heard[heard_ids[k]] = True
    for i in range(n):
        if gvalid[i] and gt[i] < now_s and not heard[i]:
            damp = _damping(now_s - gt[i], tau_s)
            dx = _predicted(gxy[i, 0], gvel[i, 0], tau_s, damp, field_m) - own_x
            dy = _predicted(gxy[i, 1], gvel[i, 1], tau_s, damp, field_m) - own_y
            if dx * dx + dy * dy <= clear2:
                gvalid[i] = False


@njit(cache=True)
def alive_rows(valid, t, now_s, max_age_s):
    """Indices of valid records no older than ``max_age_s`` (ascending)."""
    n = t.shape[0]
    out = np.empty(n, dtype=np.int64)
    k = 0
    for i in range(n):
        if valid[i] and now_s - t[i] <= max_age_s:
            out[k] = i
            k += 1
    return out[:k]


@njit(cache=True)
def predicted_states(uxy, uvel, ut, ids, now_s, field_m):
    """``(xy (k, 2), age (k,))`` of UAV records ``ids``: constant velocity for at most 5 s, in the field."""
    k = ids.shape[0]
    xy = np.empty((k, 2))
    age = np.empty(k)
    for j in range(k):
        i = ids[j]
        age[j] = now_s - ut[i]
        m = min(age[j], 5.0)
        for c in range(2):
            xy[j, c] = min(max(uxy[i, c] + uvel[i, c] * m, 0.0), field_m)
    return xy, age


@njit(cache=True)
def known_layout_rows(uxy, uvel, ut, uvalid, now_s, keep_s, field_m, plan_t, plan_xy):
    """``(ids (k,), xy (k, 2))``: the UAV records no older than ``keep_s`` (ascending), each at its
    :func:`predicted_states` position, or at ``plan_xy[id]`` where ``plan_t[id]`` (the newest held
    plan naming it, s; -inf: none) is newer than its record: the UAV flies that plan's target.
    One call for :func:`alive_rows`, :func:`predicted_states` and the plan test, in their order."""
    ids = alive_rows(uvalid, ut, now_s, keep_s)
    xy, age = predicted_states(uxy, uvel, ut, ids, now_s, field_m)
    for j in range(ids.shape[0]):
        u = ids[j]
        if u < plan_t.shape[0] and plan_t[u] > now_s - age[j]:
            xy[j, 0], xy[j, 1] = plan_xy[u, 0], plan_xy[u, 1]
    return ids, xy


@njit(cache=True)
def share_order(gid, gt, gsent):
    """``gid`` (ascending) ordered least recently sent first, then freshest, then by id: numpy's
    ``lexsort((gid, -t, sent))`` as two stable sorts (ids are unique, so the order is total)."""
    by_t = gid[np.argsort(-gt[gid], kind="mergesort")]
    return by_t[np.argsort(gsent[by_t], kind="mergesort")]


@njit(cache=True)
def payload_rows(gxy, gvel, gt, ghops, gvalid, gsent, uxy, uvel, ut, uhops, uvalid, me, now_s, share_age_s,
                 uav_age_s, room_b):
    """The records a payload carries with ``room_b`` bytes (inf: no limit) after the header and plan:
    other UAVs' states in id order, then ground tracks in :func:`share_order`; the tracks taken are
    marked as sent at ``now_s``. Returns ``(ints, floats, k, m)`` for k tracks and m UAV states,
    packed in two fresh buffers (two arrays to hand back to Python instead of ten, a payload per
    UAV-step): ``ints`` = gid, ghops, uid, uhops; ``floats`` = gxy, gvel (k x 2 each), gt, uxy,
    uvel (m x 2 each), ut (:func:`planner.picture.make_packed_payload` views them)."""
    uid = alive_rows(uvalid, ut, now_s, uav_age_s)
    uid = uid[uid != me]
    room = room_b
    if np.isfinite(room):
        uid = uid[: int(max(room, 0.0) // UAV_STATE_FRAME_B)]
    room -= UAV_STATE_FRAME_B * uid.shape[0]
    gid = share_order(alive_rows(gvalid, gt, now_s, share_age_s), gt, gsent)
    if np.isfinite(room):
        gid = gid[: int(max(room, 0.0) // ADSB_FRAME_B)]
    for i in gid:
        gsent[i] = now_s
    k, m = gid.shape[0], uid.shape[0]
    ints = np.empty(2 * k + 2 * m, dtype=np.int64)
    floats = np.empty(5 * k + 5 * m)
    for j in range(k):
        i = gid[j]
        ints[j], ints[k + j] = i, ghops[i]
        floats[2 * j], floats[2 * j + 1] = gxy[i, 0], gxy[i, 1]
        floats[2 * k + 2 * j], floats[2 * k + 2 * j + 1] = gvel[i, 0], gvel[i, 1]
        floats[4 * k + j] = gt[i]
    a, b = 2 * k, 5 * k
    for j in range(m):
        i = uid[j]
        ints[a + j], ints[a + m + j] = i, uhops[i]
        floats[b + 2 * j], floats[b + 2 * j + 1] = uxy[i, 0], uxy[i, 1]
        floats[b + 2 * m + 2 * j], floats[b + 2 * m + 2 * j + 1] = uvel[i, 0], uvel[i, 1]
        floats[b + 4 * m + j] = ut[i]
    return ints, floats, k, m


@njit(cache=True)
def _beyond(ids, skip, first, n):
    """The largest of ``first`` and of ``ids`` other than ``skip`` if a table of ``n`` rows cannot hold
    it, else -1 (negative ids never need room)."""
    top = first
    for k in range(ids.shape[0]):
        if ids[k] != skip:
            top = max(top, ids[k])
    return top if top >= n else -1


@njit(cache=True)
def observe_rows(uxy, uvel, ut, uhops, uvalid, me, own, own_vel, gxy, gvel, gt, ghops, gvalid, now_s, clear2,
                 field_m, tau_s, ids, xy, vel):
    """:meth:`planner.picture_memory.SharedPicture.observe` in one call: own state into the UAV
    table (hop 0), the negative-information drop, the heard tracks
    into the ground table (hop 0). Returns ``(-1, -1)`` when done, or nothing is written and the
    tables must first hold ids up to ``(uav id, ground id)`` (-1: that table is big enough)."""
    grow_u = me if me >= ut.shape[0] else -1
    grow_g = _beyond(ids, -1, -1, gt.shape[0])
    if grow_u >= 0 or grow_g >= 0:
        return grow_u, grow_g
    mine = np.full(1, me, dtype=np.int64)
    put_rows(uxy, uvel, ut, uhops, uvalid, mine, own.reshape(1, 2), own_vel.reshape(1, 2), np.full(1, now_s),
             np.zeros(1, dtype=np.int64))
    drop_unheard(gxy, gvel, gt, gvalid, now_s, own[0], own[1], clear2, field_m, tau_s, ids)
    n = ids.shape[0]
    put_rows(gxy, gvel, gt, ghops, gvalid, ids, xy, vel, np.full(n, now_s), np.zeros(n, dtype=np.int64))
    return -1, -1


@njit(cache=True)
def observe_payload_rows(uxy, uvel, ut, uhops, uvalid, me, own, own_vel, gxy, gvel, gt, ghops, gvalid, gsent, now_s,
                         clear2, field_m, tau_s, ids, xy, vel, share_age_s, uav_age_s, room_b):
    """A broadcast's picture work in one call: :func:`observe_rows`, then :func:`payload_rows` of
    the tables it left. Returns ``(grow_u, grow_g, ints, floats, k, m)``: ``(-1, -1)`` and the
    payload's rows when done, or nothing is written (no track marked sent either) and the tables
    must first hold ids up to ``(grow_u, grow_g)``, as :func:`observe_rows` says."""
    grow_u, grow_g = observe_rows(uxy, uvel, ut, uhops, uvalid, me, own, own_vel, gxy, gvel, gt, ghops, gvalid, now_s,
                                  clear2, field_m, tau_s, ids, xy, vel)
    if grow_u >= 0 or grow_g >= 0:
        return grow_u, grow_g, np.zeros(0, dtype=np.int64), np.zeros(0), 0, 0
    ints, floats, k, m = payload_rows(gxy, gvel, gt, ghops, gvalid, gsent, uxy, uvel, ut, uhops, uvalid, me, now_s,
                                      share_age_s, uav_age_s, room_b)
    return -1, -1, ints, floats, k, m


@njit(cache=True)
def receive_rows(uxy, uvel, ut, uhops, uvalid, gxy, gvel, gt, ghops, gvalid, me, sender, sxy, svel, st,
                 gid, gxy_in, gvel_in, gt_in, ghops_in, uid, uxy_in, uvel_in, ut_in, uhops_in):
    """One received broadcast in one call: the sender's own state into the UAV table (hop 1; none if
    ``sender`` < 0), then the payload's ground tracks and its UAV states other than ``me``, each
    one hop further than the sender had it (:func:`put_rows` per batch, in that order). Returns
    ``(-1, -1)`` when done, or nothing is written and the tables must first hold ids up to
    ``(uav id, ground id)`` (-1: that table is big enough)."""
    grow_u = _beyond(uid, me, sender, ut.shape[0])
    grow_g = _beyond(gid, -1, -1, gt.shape[0])
    if grow_u >= 0 or grow_g >= 0:
        return grow_u, grow_g
    if sender >= 0:
        put_rows(uxy, uvel, ut, uhops, uvalid, np.full(1, sender, dtype=np.int64), sxy.reshape(1, 2),
                 svel.reshape(1, 2), np.full(1, st), np.ones(1, dtype=np.int64))
    put_rows(gxy, gvel, gt, ghops, gvalid, gid, gxy_in, gvel_in, gt_in, ghops_in + 1)
    rows = np.nonzero(uid != me)[0]
    put_rows(uxy, uvel, ut, uhops, uvalid, uid[rows], uxy_in[rows], uvel_in[rows], ut_in[rows], uhops_in[rows] + 1)
    return -1, -1


@njit(cache=True)
def receive_packed(uxy, uvel, ut, uhops, uvalid, gxy, gvel, gt, ghops, gvalid, me, sender, sxy, svel, st,
                   ints, floats, k, m):
    """:func:`receive_rows` of a payload of k tracks and m UAV states packed as :func:`payload_rows`
    returns them (views, no copy): 4 arguments to hand over instead of 10 arrays."""
    a, b = 2 * k, 5 * k
    return receive_rows(uxy, uvel, ut, uhops, uvalid, gxy, gvel, gt, ghops, gvalid, me, sender, sxy, svel, st,
                        ints[:k], floats[:a].reshape((k, 2)), floats[a : 2 * a].reshape((k, 2)), floats[2 * a : b],
                        ints[k:a], ints[a : a + m], floats[b : b + 2 * m].reshape((m, 2)),
                        floats[b + 2 * m : b + 4 * m].reshape((m, 2)), floats[b + 4 * m : b + 5 * m],
                        ints[a + m : a + 2 * m])


@njit(cache=True)
def track_snapshot(gxy, gvel, gt, gvalid, now_s, drop_age_s, lost_age_s, h_s, tau_s, field_m, extra_xy, link_m):
    """The ground picture ``h_s`` ahead, as ``planner.layout_search.make_snapshot`` of the tracks
    alive within ``drop_age_s`` predicted to their age ``(now_s - t) + h_s`` (then the rows
    ``extra_xy`` as they are): ``(xy (k + e, 2), labels, sizes, lost (k + e,))``, ``lost`` 1 for a
    track older than ``lost_age_s``, else 0."""
    ids = alive_rows(gvalid, gt, now_s, drop_age_s)
    k, e = ids.shape[0], extra_xy.shape[0]
    xy = np.empty((k + e, 2))
    lost = np.zeros(k + e)
    for j in range(k):
        i = ids[j]
        damp = _damping((now_s - gt[i]) + h_s, tau_s)
        for c in range(2):
            xy[j, c] = _predicted(gxy[i, c], gvel[i, c], tau_s, damp, field_m)
        if now_s - gt[i] > lost_age_s:
            lost[j] = 1.0
    for j in range(e):
        xy[k + j, 0], xy[k + j, 1] = extra_xy[j, 0], extra_xy[j, 1]
    labels, sizes = ground_clusters(xy, link_m)
    return xy, labels, sizes, lost


@njit(cache=True)
def greedy_on_tracks(gxy, gvel, gt, gvalid, now_s, drop_age_s, lost_age_s, h_s, tau_s, picture_field_m, extra_xy,
                     link_m, layout, moving, plan_xy, vmax, me, target, cands, dt_s, radio_m, field_m, w,
                     progress_weight, split_mode, rows):
    """swarm-ga's per-step move in one call: the others' expected positions next step (rows
    ``moving`` of ``layout`` fly towards ``plan_xy`` at ``vmax`` m/s, arriving if within one step;
    in place), the tracks' :func:`track_snapshot` one step ahead, then
    ``planner.layout_search.greedy_velocity`` on it (its kernel, the same numbers). Returns
    ``(3,)``: the velocity (m/s), then its speed (``np.hypot``, the C library's as numpy's). One call
    instead of three, and no snapshot handed back to Python."""
    step_m = vmax * dt_s
    for j in range(layout.shape[0]):
        if moving[j]:
            dx, dy = plan_xy[j, 0] - layout[j, 0], plan_xy[j, 1] - layout[j, 1]
            n = np.hypot(dx, dy)
            if n <= step_m:
                layout[j, 0], layout[j, 1] = plan_xy[j, 0], plan_xy[j, 1]
            else:  # (d / n * vmax * dt, left to right, as the numpy it replaced)
                layout[j, 0] = layout[j, 0] + dx / n * vmax * dt_s
                layout[j, 1] = layout[j, 1] + dy / n * vmax * dt_s
    xy, labels, sizes, lost = track_snapshot(gxy, gvel, gt, gvalid, now_s, drop_age_s, lost_age_s, h_s, tau_s,
                                             picture_field_m, extra_xy, link_m)
    noff = np.array([0, xy.shape[0]], dtype=np.int64)
    koff = np.array([0, sizes.shape[0]], dtype=np.int64)
    vel = greedy_core(xy, labels, lost, noff, sizes, koff, layout, me, target, cands, dt_s, radio_m, field_m, w,
                      progress_weight, split_mode, rows)
    out = np.empty(3)
    out[0], out[1], out[2] = vel[0], vel[1], np.hypot(vel[0], vel[1])
    return out
