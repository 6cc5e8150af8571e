"""The batched tracker's per-step arithmetic as one compiled call (planner/tracking.py owns the model).

Why compiled: a step of one planner's tracker is a dozen tiny array operations, and numpy's
per-call overhead, not the arithmetic, was most of the in-process multicopter run. The numbers
must stay the ones numpy gave, bit for bit (pinned runs, tests/test_pinned.py), so every
expression here repeats numpy's own order of operations:

- predict ``x @ F.T`` with ``dt == 1``: each element is ``x_i + x_j * 1`` plus exact zeros, the same
  in any summation order; other step lengths stay with numpy (OpenBLAS fuses the multiply-add
  there, which plain compiled code does not), see :func:`planner.tracking.GroundTracker._step_batched`;
- update ``x + einsum("kij,kj->ki", K, z - x)``: numpy's einsum sums a 4-term row as
  ``(a0 + a2) + (a1 + a3)``; tests/planner/test_tracking_kernel.py checks that against numpy on random input.

The covariances are not touched here: they live in the tracker's memo table as ids, and this kernel
only looks ids up; when an entry is missing it returns which, the tracker computes them with numpy
(planner/tracking.py ``_CovarianceTable``) and calls again.
"""

from __future__ import annotations

import numpy as np
from numba import njit

OK, NEED_PREDICTED, NEED_UPDATED = 0, 1, 2


@njit(cache=True)
def clean_reports(ids, xy, vel):
    """Reports as ``(ids (m,) ascending unique, z (m, 4))``: non-finite rows dropped, and for a
    repeated id the last report kept (what ``np.unique`` on the reversed order gives)."""
    n = ids.shape[0]
    keep = np.empty(n, dtype=np.bool_)
    m = 0
    for i in range(n):
        s = xy[i, 0] + xy[i, 1] + vel[i, 0] + vel[i, 1]
        ok = np.isfinite(s) or (np.isfinite(xy[i, 0]) and np.isfinite(xy[i, 1])
                                and np.isfinite(vel[i, 0]) and np.isfinite(vel[i, 1]))
        keep[i] = ok
        m += ok
    rows = np.empty(m, dtype=np.int64)
    j = 0
    for i in range(n):
        if keep[i]:
            rows[j] = i
            j += 1
    ascending = True
    for j in range(1, m):
        if ids[rows[j]] <= ids[rows[j - 1]]:
            ascending = False
            break
    if not ascending:
        order = np.argsort(ids[rows], kind="mergesort")  # stable: equal ids stay in arrival order
        sorted_rows = rows[order]
        last = np.empty(m, dtype=np.bool_)
        for j in range(m):
            last[j] = j == m - 1 or ids[sorted_rows[j + 1]] != ids[sorted_rows[j]]
        rows = sorted_rows[last]
        m = rows.shape[0]
    out_ids = np.empty(m, dtype=np.int64)
    z = np.empty((m, 4))
    for j in range(m):
        r = rows[j]
        out_ids[j] = ids[r]
        z[j, 0] = xy[r, 0]
        z[j, 1] = xy[r, 1]
        z[j, 2] = vel[r, 0]
        z[j, 3] = vel[r, 1]
    return out_ids, z


@njit(cache=True)
def _missing(ids, table):
    """Ascending unique ``ids`` whose ``table`` entry is unknown (-1)."""
    n = 0
    for i in ids:
        if table[i] < 0:
            n += 1
    out = np.empty(n, dtype=np.int64)
    if n == 0:
        return out  # the usual case: no pass over the (large) table
    j = 0
    for i in ids:
        if table[i] < 0:
            out[j] = i
            j += 1
    return np.unique(out)


@njit(cache=True)
def track_step(ids, x, cov_id, last_heard, rep_ids, z, time_s, dt, predict_x, predicted, updated, gains,
               p0_id, timeout_s):
    """One tracker step (see planner/tracking.py): predict, update the heard, add the new, drop the silent.

    Args:
        ids ``(k,)`` ascending, x ``(k, 4)``, cov_id ``(k,)``, last_heard ``(k,)`` s: the tracks.
        rep_ids ``(m,)`` ascending unique, z ``(m, 4)``: this step's reports (:func:`clean_reports`).
        time_s: now, s; dt: s since the last step (0: no predict).
        predict_x: predict ``x`` here (``dt == 1``); False when the caller already did.
        predicted ``(T,)``/updated ``(T,)``: covariance id after a predict (for this dt) / an update, -1 unknown.
        gains ``(T, 4, 4)``: the Kalman gain of each covariance id (valid where ``updated`` is known).

    Returns:
        ``(status, missing, ids, x, cov_id, last_heard)``: status OK with the new tracks, or
        NEED_PREDICTED / NEED_UPDATED with the covariance ids whose entry must be computed first
        (then nothing has changed and the track arrays returned are the inputs).
    """
    k = ids.shape[0]
    m = rep_ids.shape[0]
    empty = np.empty(0, dtype=np.int64)
    cid = cov_id
    if dt > 0.0 and k > 0:
        miss = _missing(cov_id, predicted)
        if miss.shape[0]:
            return NEED_PREDICTED, miss, ids, x, cov_id, last_heard
        cid = predicted[cov_id]
    # membership of sorted unique reports in sorted unique tracks (a merge)
    at = np.full(m, -1, dtype=np.int64)
    a = 0
    n_known = 0
    for j in range(m):
        while a < k and ids[a] < rep_ids[j]:
            a += 1
        if a < k and ids[a] == rep_ids[j]:
            at[j] = a
            n_known += 1
    if n_known:
        heard_cid = np.empty(n_known, dtype=np.int64)
        q = 0
        for j in range(m):
            if at[j] >= 0:
                heard_cid[q] = cid[at[j]]
                q += 1
        miss = _missing(heard_cid, updated)
        if miss.shape[0]:
            return NEED_UPDATED, miss, ids, x, cov_id, last_heard
    nx = np.empty((k, 4))
    if dt > 0.0 and k > 0 and predict_x:
        for i in range(k):
            nx[i, 0] = x[i, 0] + x[i, 2] * dt
            nx[i, 1] = x[i, 1] + x[i, 3] * dt
            nx[i, 2] = x[i, 2]
            nx[i, 3] = x[i, 3]
    else:
        nx[:] = x
    ncid = cid.copy()
    nheard = last_heard.copy()
    d = np.empty(4)
    for j in range(m):
        r = at[j]
        if r < 0:
            continue
        g = gains[cid[r]]
        for c in range(4):
            d[c] = z[j, c] - nx[r, c]
        for c in range(4):
            nx[r, c] = nx[r, c] + ((g[c, 0] * d[0] + g[c, 2] * d[2]) + (g[c, 1] * d[1] + g[c, 3] * d[3]))
        ncid[r] = updated[cid[r]]
        nheard[r] = time_s
    # merge the new reports in (both sorted), then drop the tracks silent for too long
    total = k + m - n_known
    out_ids = np.empty(total, dtype=np.int64)
    out_x = np.empty((total, 4))
    out_cid = np.empty(total, dtype=np.int64)
    out_heard = np.empty(total)
    a = 0
    o = 0
    for j in range(m + 1):
        stop = rep_ids[j] if j < m else np.iinfo(np.int64).max
        while a < k and (ids[a] < stop or j == m):
            if time_s - nheard[a] <= timeout_s:
                out_ids[o] = ids[a]
                out_x[o] = nx[a]
                out_cid[o] = ncid[a]
                out_heard[o] = nheard[a]
                o += 1
            a += 1
        if j < m and at[j] < 0:
            out_ids[o] = rep_ids[j]
            out_x[o] = z[j]
            out_cid[o] = p0_id
            out_heard[o] = time_s
            o += 1
    return OK, empty, out_ids[:o].copy(), out_x[:o].copy(), out_cid[:o].copy(), out_heard[:o].copy()


@njit(cache=True)
def within(ids, x, cx, cy, r2):
    """Tracks whose estimated position is within ``sqrt(r2)`` of ``(cx, cy)`` (inclusive), as fresh
    ``(ids (j,), xy (j, 2), vel (j, 2))``; the test is numpy's ``d ** 2`` (a square) summed, ``<= r2``."""
    k = ids.shape[0]
    near = np.empty(k, dtype=np.bool_)
    j = 0
    for i in range(k):
        dx = x[i, 0] - cx
        dy = x[i, 1] - cy
        near[i] = dx * dx + dy * dy <= r2
        j += near[i]
    out_ids = np.empty(j, dtype=np.int64)
    xy = np.empty((j, 2))
    vel = np.empty((j, 2))
    j = 0
    for i in range(k):
        if near[i]:
            out_ids[j] = ids[i]
            xy[j, 0], xy[j, 1] = x[i, 0], x[i, 1]
            vel[j, 0], vel[j, 1] = x[i, 2], x[i, 3]
            j += 1
    return out_ids, xy, vel
