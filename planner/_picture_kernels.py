"""Compiled loops of the shared picture (planner/picture_memory.py): the same records, the same numbers.

Why compiled: a swarm-ga UAV folds its hearing and every payload it receives into its tables and
builds a payload every step; in numpy each of those was 15-40 calls on arrays of a few to a hundred
rows, most of a swarm-ga step. Each kernel here does what the numpy it replaced did, in its order
(tests/test_picture_memory.py checks them against it):

* :func:`put_rows`: "newer" is judged against the table as it was before the batch, then the rows
  are written in order (a later duplicate wins), as numpy's fancy-index assignment did;
* no ``exp`` (numpy's and the C library's differ in the last bit): a track's damping factor
  ``1 - exp(-age / tau)`` comes in from :func:`planner.picture.track_damping`.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def put_rows(txy, tvel, tt, thops, tvalid, ids, xy, vel, t, hops):
    """Keep each record ``k`` if newer than the table's (or as new over fewer hops); in place.

    ``ids (k,)`` must index the table (non-negative, grown already); ``t``/``hops`` are ``(k,)``.
    """
    n = ids.shape[0]
    newer = np.empty(n, dtype=np.bool_)
    for k in range(n):
        i = ids[k]
        newer[k] = t[k] > tt[i] or (t[k] == tt[i] and hops[k] < thops[i] and tvalid[i])
    for k in range(n):
        if newer[k]:
            i = ids[k]
            txy[i, 0], txy[i, 1] = xy[k, 0], xy[k, 1]
            tvel[i, 0], tvel[i, 1] = vel[k, 0], vel[k, 1]
            tt[i] = t[k]
            thops[i] = hops[k]
            tvalid[i] = True


@njit(cache=True)
def _predicted(x, v, tau_s, damp, field_m):
    """One coordinate of :func:`planner.picture.predict_track` given its damping factor."""
    p = x + v * tau_s * damp
    p = np.mod(p, 2.0 * field_m)
    return 2.0 * field_m - p if p > field_m else p


@njit(cache=True)
def drop_unheard(gxy, gvel, gt, gvalid, damp, now_s, own_x, own_y, clear2, field_m, tau_s, heard_ids):
    """Negative information: invalidate the older tracks predicted within ``sqrt(clear2)`` of the UAV
    that it does not hear now (``heard_ids``); ``damp (n,)`` per table row."""
    n = gt.shape[0]
    heard = np.zeros(n, dtype=np.bool_)
    for k in range(heard_ids.shape[0]):
        if 0 <= heard_ids[k] < n:
            heard[heard_ids[k]] = True
    for i in range(n):
        if gvalid[i] and gt[i] < now_s and not heard[i]:
            dx = _predicted(gxy[i, 0], gvel[i, 0], tau_s, damp[i], field_m) - own_x
            dy = _predicted(gxy[i, 1], gvel[i, 1], tau_s, damp[i], field_m) - own_y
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
def share_order(gid, gt, gsent):
    """``gid`` ordered least recently sent first, then freshest, then by id (numpy's lexsort of
    ``(gid, -t, sent)``; ids are unique, so the order is total)."""
    k = gid.shape[0]
    order = np.arange(k)
    # insertion sort: a few hundred rows at most, already nearly in order from step to step
    for a in range(1, k):
        cur = order[a]
        b = a - 1
        while b >= 0 and _before(gid[cur], gid[order[b]], gt, gsent):
            order[b + 1] = order[b]
            b -= 1
        order[b + 1] = cur
    return gid[order]


@njit(cache=True)
def _before(i, j, gt, gsent):
    if gsent[i] != gsent[j]:
        return gsent[i] < gsent[j]
    if gt[i] != gt[j]:
        return gt[i] > gt[j]
    return i < j
