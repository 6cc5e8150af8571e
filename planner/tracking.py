"""A planner's picture of the ground swarm: one constant-velocity Kalman filter per agent it hears.

Each ground agent heard over the ground telemetry gets a track on first contact; every report
(position and velocity, field metres and m/s) updates it; a track not heard for ``timeout_s`` is
dropped. Between reports a track coasts on its velocity, so the planner's Observation (and the
GA's prediction) use these estimates, never the truth.

Model (state ``[x, y, vx, vy]``, filterpy's conventions):

- predict: ``x = F x``, ``P = F P F' + Q`` with ``F = [[I, dt I], [0, I]]`` and
  ``Q = filterpy.common.Q_discrete_white_noise(2, dt, accel_std^2, block_size=2, order_by_dim=False)``;
- update: ``z = [x, y, vx, vy]`` (ADSB_VEHICLE carries both), ``H = I``, ``R = diag(sp^2, sp^2, sv^2, sv^2)``,
  Kalman gain and filterpy's Joseph-form covariance update.

Two backends compute the same filter: ``"filterpy"`` keeps one ``filterpy.kalman.KalmanFilter``
per agent (the reference), ``"batched"`` (default) runs all tracks as ``(k, 4)``/``(k, 4, 4)``
arrays, because a Python object per agent costs ~50 us per agent per step and the SITL benchmark
budget is ~10 ms per step for four UAVs; its step is one compiled call (planner/_track_kernel.py,
numpy's numbers bit for bit: tests/planner/test_tracking_kernel.py). tests/planner/test_tracking.py checks
the two backends agree.
"""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass, field

import numpy as np

from groundsim.checks import check_fields
from planner._track_kernel import NEED_PREDICTED, NEED_UPDATED, clean_reports, track_step, within

TRACKER_BACKENDS = ("batched", "filterpy")


@dataclass(frozen=True)
class TrackerParams:
    """Settings of the ground-agent tracker.

    Attributes:
        accel_std_m_s2: process noise, white acceleration std (m/s^2).
        position_std_m: measurement std of a reported position (m); also the initial position std.
        velocity_std_m_s: measurement std of a reported velocity (m/s); also the initial one.
        timeout_s: a track not heard for longer than this is dropped (s).
        backend: ``"batched"`` (fast, default) or ``"filterpy"`` (one KalmanFilter per agent).
    """

    accel_std_m_s2: float = field(default=0.3, metadata={"min": 1e-6})
    position_std_m: float = field(default=0.5, metadata={"min": 1e-6})
    velocity_std_m_s: float = field(default=0.2, metadata={"min": 1e-6})
    timeout_s: float = field(default=3.0, metadata={"min": 0.0})
    backend: str = field(default="batched", metadata={"choices": TRACKER_BACKENDS})

    def __post_init__(self) -> None:
        check_fields(self)


def transition(dt_s: float) -> np.ndarray:
    """``(4, 4)`` constant-velocity transition over ``dt_s`` seconds."""
    f = np.eye(4)
    f[0, 2] = f[1, 3] = dt_s
    return f


def process_noise(dt_s: float, accel_std_m_s2: float) -> np.ndarray:
    """``(4, 4)`` discrete white-noise acceleration Q for ``[x, y, vx, vy]``: filterpy's
    ``Q_discrete_white_noise(dim=2, dt, var, block_size=2, order_by_dim=False)``, the same operations
    in the same order (bit for bit: tests/planner/test_tracking_kernel.py), written out because importing filterpy
    (and the scipy.stats it loads) took about 0.9 s of every survnet command."""
    dt = dt_s
    q = np.array([[.25 * dt**4, .5 * dt**3], [.5 * dt**3, dt**2]])
    return np.kron(q, np.eye(2)) * accel_std_m_s2**2


def measurement_noise(p: TrackerParams) -> np.ndarray:
    """``(4, 4)`` R for a ``[x, y, vx, vy]`` report."""
    return np.diag([p.position_std_m**2] * 2 + [p.velocity_std_m_s**2] * 2)


def predict(x: np.ndarray, cov: np.ndarray, f: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched predict: ``x (k, 4)``, ``cov (k, 4, 4)`` -> predicted copies."""
    return x @ f.T, f @ cov @ f.T + q


def update(x: np.ndarray, cov: np.ndarray, z: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched update with ``H = I``: ``z (k, 4)`` reports; Joseph-form covariance like filterpy."""
    gain, cov_new = gain_and_covariance(cov, r)
    return x + np.einsum("kij,kj->ki", gain, z - x), cov_new


def gain_and_covariance(cov: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The covariance half of :func:`update`: ``(gain, updated covariance)``, each ``(k, 4, 4)``.

    It depends on the covariance alone (not on the reports), which is what lets the tracker compute
    it once per distinct covariance.
    """
    s = cov + r
    gain = cov @ np.linalg.inv(s)
    i_kh = np.eye(4) - gain
    return gain, i_kh @ cov @ np.swapaxes(i_kh, 1, 2) + gain @ r @ np.swapaxes(gain, 1, 2)


#: distinct covariances, and distinct step lengths, kept before the table starts afresh (a
#: lockstep run has one step length; a tracker fed on a real-time clock may see a new one each step)
_TABLE_LIMIT = 100_000
_DT_LIMIT = 16
_NO_TABLE = np.zeros(0, dtype=np.int64)


class _CovarianceTable:
    """The distinct track covariances, and where predict and update take each one (memoized).

    With ``H = I`` and fixed F, Q, R the covariance evolves independently of the reports, so the
    tracks of one planner share a few dozen distinct covariances (a fresh track, one update, ...,
    the steady state). Each is computed once, by the same numpy expressions on a stack of the new
    ones, so the numbers are the ones a per-track computation gives, bit for bit.
    """

    def __init__(self, r: np.ndarray) -> None:
        self._r = r
        self._index: dict[bytes, int] = {}
        # storage grows by doubling (a long run interns tens of thousands: copying on every
        # intern was quadratic); rows past len(self) are unused, their table entries -1
        self._covs = np.zeros((0, 4, 4))
        self._gains = np.zeros((0, 4, 4))
        self._updated = np.zeros(0, dtype=np.int64)  # id -> id after an update, -1 unknown
        self._predicted: dict[float, np.ndarray] = {}  # dt -> (id -> id after a predict)

    def __len__(self) -> int:
        return len(self._index)

    @property
    def n_steps(self) -> int:
        """Distinct step lengths (dt) with a predict table."""
        return len(self._predicted)

    @property
    def covs(self) -> np.ndarray:
        """``(T, 4, 4)`` the covariance of each id."""
        return self._covs[: len(self._index)]

    @property
    def gains(self) -> np.ndarray:
        """``(capacity, 4, 4)`` the Kalman gain of each id (valid where :attr:`updated_ids` is known)."""
        return self._gains

    def _grow(self, size: int) -> None:
        cap = max(2 * self._covs.shape[0], size, 64)
        extra = cap - self._covs.shape[0]
        self._covs = np.concatenate([self._covs, np.zeros((extra, 4, 4))])
        self._gains = np.concatenate([self._gains, np.zeros((extra, 4, 4))])
        self._updated = np.concatenate([self._updated, np.full(extra, -1, dtype=np.int64)])
        for dt, table in self._predicted.items():
            self._predicted[dt] = np.concatenate([table, np.full(extra, -1, dtype=np.int64)])

    def intern(self, mats: np.ndarray) -> np.ndarray:
        """``(m,)`` ids of ``mats (m, 4, 4)``, adding the new ones."""
        out = np.empty(mats.shape[0], dtype=np.int64)
        for i, m in enumerate(mats):
            key = m.tobytes()
            j = self._index.get(key)
            if j is None:
                j = len(self._index)
                if j >= self._covs.shape[0]:
                    self._grow(j + 1)
                self._index[key] = j
                self._covs[j] = m
            out[i] = j
        return out

    def predict_table(self, dt: float) -> np.ndarray:
        """``(capacity,)`` id after a predict over ``dt`` of each covariance id, -1 where not yet computed."""
        table = self._predicted.get(dt)
        if table is None:
            table = self._predicted[dt] = np.full(self._covs.shape[0], -1, dtype=np.int64)
        return table

    def predicted(self, ids: np.ndarray, f: np.ndarray, q: np.ndarray, dt: float) -> np.ndarray:
        """Ids of the predicted covariances ``F P F' + Q`` of ``ids``."""
        table = self.predict_table(dt)
        missing = table[ids] < 0
        if missing.any():
            unknown = np.unique(ids[missing])
            cov = self.covs[unknown]
            new = self.intern(f @ cov @ f.T + q)
            table = self._predicted[dt]
            table[unknown] = new
        return table[ids]

    @property
    def updated_ids(self) -> np.ndarray:
        """``(capacity,)`` id after an update of each covariance id, -1 where not yet computed."""
        return self._updated

    def updated(self, ids: np.ndarray) -> np.ndarray:
        """Ids of the covariances after an update of ``ids``; their gains are in :attr:`gains`."""
        missing = self._updated[ids] < 0
        if missing.any():
            unknown = np.unique(ids[missing])
            gain, cov_new = gain_and_covariance(self.covs[unknown], self._r)
            new = self.intern(cov_new)
            self._updated[unknown] = new
            self._gains[unknown] = gain
        return self._updated[ids]


def _clean_reports_numpy(ids: np.ndarray, xy: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reference backend's :func:`planner._track_kernel.clean_reports`: ``(ids, z (m, 4))``."""
    z = np.concatenate([xy, vel], axis=1)
    if not np.isfinite(z.sum()):
        ok = np.all(np.isfinite(z), axis=1)
        ids, z = ids[ok], z[ok]
    # last report per id: unique on the reversed order keeps the last occurrence
    if ids.size > 1 and not (ids[1:] > ids[:-1]).all():
        uniq, first_rev = np.unique(ids[::-1], return_index=True)
        ids, z = uniq, z[::-1][first_rev]
    return ids, z


#: the memo tables in use, by the settings they depend on (weak: a table lives while a tracker holds it)
_TABLES: weakref.WeakValueDictionary = weakref.WeakValueDictionary()


def _shared_table(p: TrackerParams, r: np.ndarray) -> _CovarianceTable:
    """The covariance memo for trackers with these settings, shared by every one alive in this thread.

    The table is a memo of a pure function (the covariance after a predict or an update, from the
    settings alone: it holds no report, track or position), so sharing it between the UAVs'
    trackers tells no planner anything; they just compute each covariance once instead of once
    each (about 0.75 new covariances per step for four UAVs on the paper run, tens of
    microseconds each).
    """
    # per thread: a Dask worker may run two runs at once in one process, and interning is not atomic
    key = (threading.get_ident(), p.position_std_m, p.velocity_std_m_s, p.accel_std_m_s2)
    table = _TABLES.get(key)
    if table is None:
        table = _TABLES[key] = _CovarianceTable(r)
    return table


class GroundTracker:
    """Tracks of the ground agents one planner hears (state between steps only; maths above).

    Args:
        params: tracker settings.
    """

    def __init__(self, params: TrackerParams | None = None) -> None:
        self.params = params or TrackerParams()
        self._r = measurement_noise(self.params)
        self._p0 = np.diag([self.params.position_std_m**2] * 2 + [self.params.velocity_std_m_s**2] * 2)
        self.ids = np.zeros(0, dtype=np.int64)
        self.x = np.zeros((0, 4))
        self._table = _shared_table(self.params, self._r)
        self._p0_id = int(self._table.intern(self._p0[None])[0])
        self.cov_id = np.zeros(0, dtype=np.int64)  # batched backend: each track's covariance, by id
        self._fp_cov = np.zeros((0, 4, 4))  # filterpy backend: the covariances themselves
        self.last_heard_s = np.zeros(0)
        self.time_s: float | None = None
        self._filters: dict = {}  # agent id -> filterpy KalmanFilter
        self._fq: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    @property
    def cov(self) -> np.ndarray:
        """``(k, 4, 4)`` each track's covariance, in ``ids`` order."""
        return self._fp_cov if self.params.backend == "filterpy" else self._table.covs[self.cov_id]

    def _motion(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``(F, Q)`` for a step of ``dt`` s, built once per distinct dt (a run has one or two)."""
        fq = self._fq.get(dt)
        if fq is None:
            if len(self._fq) > _DT_LIMIT:
                self._fq.clear()
            fq = self._fq[dt] = (transition(dt), process_noise(dt, self.params.accel_std_m_s2))
        return fq

    def step(self, time_s: float, ids, xy_m, vel_m_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance every track to ``time_s``, fold in the reports heard since, drop silent tracks.

        Args:
            time_s: now, seconds (monotonic; an older time only updates, never predicts backwards).
            ids: ``(m,)`` agent ids of the reports; xy_m ``(m, 2)`` m; vel_m_s ``(m, 2)`` m/s.
                Non-finite rows are ignored; for a repeated id the last report wins.

        Returns:
            ``(ids (k,), xy (k, 2), vel (k, 2))`` the current estimates, ids ascending.
        """
        self.update(time_s, ids, xy_m, vel_m_s)
        return self.ids.copy(), self.x[:, :2].copy(), self.x[:, 2:].copy()

    def update(self, time_s: float, ids, xy_m, vel_m_s) -> None:
        """:meth:`step` without returning the estimates (:meth:`within` reads them)."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        xy = np.ascontiguousarray(xy_m, dtype=np.float64).reshape(-1, 2)
        vel = np.ascontiguousarray(vel_m_s, dtype=np.float64).reshape(-1, 2)
        dt = 0.0 if self.time_s is None else max(time_s - self.time_s, 0.0)
        self.time_s = time_s if self.time_s is None else max(time_s, self.time_s)
        if self.params.backend == "filterpy":
            self._step_filterpy(dt, *_clean_reports_numpy(ids, xy, vel))
            self._drop_silent()
        else:
            self._step_batched(dt, *clean_reports(ids, xy, vel))  # drops the silent itself

    def within(self, centre_xy_m, range_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The current estimates within ``range_m`` (m) of ``centre_xy_m`` ``(2,)``, as fresh arrays
        ``(ids (j,), xy (j, 2), vel (j, 2))``, ids ascending."""
        c = np.asarray(centre_xy_m, dtype=np.float64).reshape(2)
        return within(self.ids, np.ascontiguousarray(self.x), float(c[0]), float(c[1]), float(range_m) ** 2)

    # -- batched backend -----------------------------------------------------------------------
    def _step_batched(self, dt: float, ids: np.ndarray, z: np.ndarray) -> None:
        if len(self._table) > _TABLE_LIMIT or self._table.n_steps > _DT_LIMIT:  # (a real-time clock)
            covs = self._table.covs[self.cov_id]
            self._table = _CovarianceTable(self._r)
            self._p0_id = int(self._table.intern(self._p0[None])[0])
            self.cov_id = self._table.intern(covs)
        predict_x = dt == 1.0  # other step lengths: numpy's matmul, for its rounding (_track_kernel)
        if dt > 0.0 and len(self):
            f, q = self._motion(dt)
            if not predict_x:
                self.x = self.x @ f.T
        while True:
            t = self._table
            status, missing, ids_, x, cov_id, heard = track_step(
                self.ids, self.x, self.cov_id, self.last_heard_s, ids, z, self.time_s, dt, predict_x,
                t.predict_table(dt) if dt > 0.0 and len(self) else _NO_TABLE, t.updated_ids, t.gains, self._p0_id,
                self.params.timeout_s)
            if status == NEED_PREDICTED:
                t.predicted(missing, f, q, dt)
            elif status == NEED_UPDATED:
                t.updated(missing)
            else:
                break
        self.ids, self.x, self.cov_id, self.last_heard_s = ids_, x, cov_id, heard

    # -- reference backend: one filterpy KalmanFilter per agent -------------------------------
    def _new_filter(self, z: np.ndarray):
        # imported here, not at the top: filterpy loads scipy.stats (~0.9 s), and only this
        # reference backend needs it
        from filterpy.kalman import KalmanFilter  # noqa: PLC0415 - see above

        kf = KalmanFilter(dim_x=4, dim_z=4)
        kf.x = z.reshape(4, 1).copy()
        kf.P = self._p0.copy()
        kf.H = np.eye(4)
        kf.R = self._r.copy()
        return kf

    def _step_filterpy(self, dt: float, ids: np.ndarray, z: np.ndarray) -> None:
        if dt > 0.0:
            f, q = transition(dt), process_noise(dt, self.params.accel_std_m_s2)
            for kf in self._filters.values():
                kf.predict(F=f, Q=q)
        heard = dict(zip(self.ids.tolist(), self.last_heard_s.tolist()))
        for agent, zz in zip(ids.tolist(), z):
            if agent in self._filters:
                self._filters[agent].update(zz.reshape(4, 1))
            else:
                self._filters[agent] = self._new_filter(zz)
            heard[agent] = self.time_s
        order = sorted(self._filters)
        self.ids = np.array(order, dtype=np.int64)
        self.x = np.array([self._filters[a].x.reshape(4) for a in order]).reshape(-1, 4)
        self._fp_cov = np.array([self._filters[a].P for a in order]).reshape(-1, 4, 4)
        self.last_heard_s = np.array([heard[a] for a in order], dtype=np.float64)

    def _drop_silent(self) -> None:
        """The reference backend's drop of silent tracks (the batched kernel does its own)."""
        keep = (self.time_s - self.last_heard_s) <= self.params.timeout_s
        if keep.all():
            return
        for agent in self.ids[~keep].tolist():
            self._filters.pop(agent, None)
        self.ids, self.x, self.last_heard_s = self.ids[keep], self.x[keep], self.last_heard_s[keep]
        self._fp_cov = self._fp_cov[keep]
