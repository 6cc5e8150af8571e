"""What a UAV's planner may know, and what it may say.

Decentralization is enforced here, by construction: a planner's only inputs are a
:class:`LocalView` (its own state and the ground agents it hears, i.e. within radio range) and an
:class:`Observation` (that view plus the broadcasts it received from UAVs within radio range). Both
hold read-only copies of arrays; neither has a reference to the world, to other planners, or to any
engine object. Engines build them with :func:`make_local_view` and :func:`make_observation`, which
copy and freeze their inputs, so a planner cannot reach or mutate global state even by accident.

Frames: field coordinates, x north and y east, metres from the field's south-west corner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from planner.picture import copy_payload


def _frozen(a, shape_tail: tuple[int, ...], dtype=np.float64) -> np.ndarray:
    """A read-only, contiguous copy with a checked trailing shape (so (0, 2) works for 'none')."""
    arr = np.array(a, dtype=dtype)  # always a copy
    if arr.ndim != len(shape_tail) + 1 or arr.shape[1:] != shape_tail:
        arr = arr.reshape((-1, *shape_tail))
    arr.setflags(write=False)  # (half the cost of assigning flags.writeable)
    return arr


def _adopt(a: np.ndarray) -> np.ndarray:
    """Freeze an array the engine made for this view alone (an indexing result), without a copy."""
    a.setflags(write=False)
    return a


def _finite(*values: float) -> bool:
    """All finite: one scalar test (a NaN or an inf anywhere makes the sum non-finite)."""
    return math.isfinite(sum(values))


@dataclass(frozen=True)
class UavBroadcast:
    """One UAV's radio message to its neighbours: what the fitness needs and nothing else.

    Attributes:
        uav_id: sender's id (0-based).
        position_xy_m: ``(2,)`` sender's position as it knows it, metres.
        velocity_xy_m_s: ``(2,)`` sender's velocity, m/s.
        coverage: number of ground agents the sender hears (within R of it), |N_i| in the paper.
        time_s: when it was sent, simulated seconds.
        payload: optional shared picture (:class:`planner.picture.PicturePayload`: relayed ground
            tracks, UAV states and a plan); the engine cuts it to the sender's radio budget.
    """

    uav_id: int
    position_xy_m: np.ndarray
    velocity_xy_m_s: np.ndarray
    coverage: int
    time_s: float = 0.0
    payload: object | None = None


@dataclass(frozen=True)
class LocalView:
    """A UAV's own knowledge before hearing its neighbours.

    Attributes:
        uav_id: this UAV's id.
        step: step index; time_s: simulated seconds.
        position_xy_m, velocity_xy_m_s: ``(2,)`` own state from its own telemetry.
        ground_xy_m, ground_velocity_xy_m_s: ``(k, 2)`` ground agents heard (within R), metres and m/s.
        ground_ids: ``(k,)`` their ids, as carried by their telemetry.
        radio_range_m: R, metres.
        field_size_m: side of the field, metres (known mission geometry).
        dt_s: seconds per planning step.
        radio_budget_bytes_s: this UAV's radio budget for broadcast payloads, bytes/s (mission
            knowledge, like R; ``planner.picture.UNLIMITED_B_S`` = unlimited).
    """

    uav_id: int
    step: int
    time_s: float
    position_xy_m: np.ndarray
    velocity_xy_m_s: np.ndarray
    ground_xy_m: np.ndarray
    ground_velocity_xy_m_s: np.ndarray
    ground_ids: np.ndarray
    radio_range_m: float
    field_size_m: float
    dt_s: float
    radio_budget_bytes_s: float = 1e9


@dataclass(frozen=True)
class Observation:
    """Everything a planner may use for one decision: its :class:`LocalView` and received broadcasts.

    ``neighbours_*`` arrays have one row per received broadcast (UAVs within R), shape ``(m, 2)``/``(m,)``;
    ``neighbours_time_s (m,)`` is when each was sent and ``neighbour_payloads`` its payload (or None),
    each a copy.
    """

    local: LocalView
    neighbour_ids: np.ndarray
    neighbours_xy_m: np.ndarray
    neighbours_velocity_xy_m_s: np.ndarray
    neighbours_coverage: np.ndarray
    neighbours_time_s: np.ndarray = field(default_factory=lambda: _frozen([], ()))
    neighbour_payloads: tuple = ()

    @property
    def n_neighbours(self) -> int:
        """Number of one-hop UAV neighbours heard this step."""
        return int(self.neighbour_ids.shape[0])


#: The fastest horizontal velocity a :class:`Decision` may ask for (m/s). A multicopter cannot fly
#: it: ArduCopter levels off at 10.3 m/s at its default 30 degree tilt limit (15.2 m/s at 45), and
#: about 30 m/s at the largest tilt it allows (80 degrees); the paper's speed gene stops at 5 m/s.
#: So a setpoint past this bound is not a choice a planner made but a bug (a unit slip, an
#: overflow, a division by a vanishing distance), and the engines treat it as one: the run stops
#: with a PlannerError before any autopilot sees it (bridge.run.core.call_planner).
MAX_SPEED_M_S = 100.0


@dataclass(frozen=True)
class Decision:
    """A planner's output for one step: a horizontal velocity setpoint and its active genes.

    ``velocity_xy_m_s`` must be two finite numbers with a speed of at most :data:`MAX_SPEED_M_S`;
    anything else (NaN, an infinity, 1e6 m/s) ends the run as a planner error, as an exception
    would, and never reaches a vehicle.
    """

    velocity_xy_m_s: np.ndarray
    genes: np.ndarray = field(default_factory=lambda: np.zeros(0))


_FIELDS = {cls: tuple(cls.__dataclass_fields__) for cls in (UavBroadcast, LocalView, Observation, Decision)}


def make_local_view(
    uav_id: int,
    step: int,
    time_s: float,
    position_xy_m,
    velocity_xy_m_s,
    ground_xy_m,
    ground_velocity_xy_m_s,
    ground_ids,
    radio_range_m: float,
    field_size_m: float,
    dt_s: float,
    radio_budget_bytes_s: float = 1e9,
    *,
    copy: bool = True,
) -> LocalView:
    """Build a :class:`LocalView` from copies of the inputs, frozen read-only.

    Ground reports with a non-finite position or velocity are dropped here, so no planner ever
    sees a NaN from a garbled report.

    ``copy=False`` is for engines whose ground arrays were made for this view alone (the result of
    indexing the world's arrays with the agents heard): they are frozen in place, not copied.

    Raises:
        ValueError: own position or velocity is not finite (the caller must hold the last good fix).
    """
    own_xy = np.array(position_xy_m, dtype=np.float64).reshape(2)
    own_vel = np.array(velocity_xy_m_s, dtype=np.float64).reshape(2)
    own_xy.flags.writeable = own_vel.flags.writeable = False
    if not _finite(own_xy[0], own_xy[1], own_vel[0], own_vel[1]):
        raise ValueError(f"UAV {uav_id}: own position/velocity not finite: {own_xy}, {own_vel}")
    if copy:
        g_xy = _frozen(ground_xy_m, (2,))
        g_vel = _frozen(ground_velocity_xy_m_s, (2,))
        g_ids = _frozen(ground_ids, (), dtype=np.int64)
    else:
        g_xy, g_vel, g_ids = _adopt(ground_xy_m), _adopt(ground_velocity_xy_m_s), _adopt(ground_ids)
    # One scalar test on the hot path (any NaN/inf makes the sum non-finite); filter only then.
    if not math.isfinite(float(g_xy.sum()) + float(g_vel.sum())):
        good = np.isfinite(g_xy).all(axis=1) & np.isfinite(g_vel).all(axis=1)
        g_xy, g_vel, g_ids = (_frozen(a[good], a.shape[1:], a.dtype) for a in (g_xy, g_vel, g_ids))
    return _build(LocalView, (int(uav_id), int(step), float(time_s), own_xy, own_vel, g_xy, g_vel, g_ids,
                              float(radio_range_m), float(field_size_m), float(dt_s), float(radio_budget_bytes_s)))


def make_local_views(
    step: int,
    time_s: float,
    own_xy_m,
    own_vel_m_s,
    ground_xy_m: np.ndarray,
    ground_velocity_xy_m_s: np.ndarray,
    heard: np.ndarray,
    radio_range_m: float,
    field_size_m: float,
    dt_s: float,
    radio_budget_bytes_s: float = 1e9,
) -> list[LocalView]:
    """Every UAV's :class:`LocalView` at once (UAV ``i`` is row ``i``), as :func:`make_local_view` gives each.

    The ground arrays are the world's, never handed out: each view gets frozen copies of the rows it
    hears. Checks for non-finite values run once over the whole arrays instead of once per UAV.

    Args:
        own_xy_m, own_vel_m_s: ``(U, 2)`` each UAV's own position (m) and velocity (m/s).
        ground_xy_m, ground_velocity_xy_m_s: ``(N, 2)`` every ground agent (ids are the row numbers).
        heard: ``(U, N)`` bool, agent ``n`` heard by UAV ``i``.

    Raises:
        ValueError: a UAV's own position or velocity is not finite.
    """
    own_xy = _frozen(own_xy_m, (2,))
    own_vel = _frozen(own_vel_m_s, (2,))
    if not math.isfinite(float(own_xy.sum()) + float(own_vel.sum())):
        bad = int(np.flatnonzero(~(np.isfinite(own_xy).all(axis=1) & np.isfinite(own_vel).all(axis=1)))[0])
        raise ValueError(f"UAV {bad}: own position/velocity not finite: {own_xy[bad]}, {own_vel[bad]}")
    if not math.isfinite(float(ground_xy_m.sum()) + float(ground_velocity_xy_m_s.sum())):
        heard = heard & (np.isfinite(ground_xy_m).all(axis=1) & np.isfinite(ground_velocity_xy_m_s).all(axis=1))
    step, time_s = int(step), float(time_s)
    r, field_m, dt_s, budget = float(radio_range_m), float(field_size_m), float(dt_s), float(radio_budget_bytes_s)
    n, u = ground_xy_m.shape[0], own_xy.shape[0]
    # one table of every row a view takes (agents, then the UAVs themselves), so each view is one
    # gather: [own; agents heard] for position and velocity, in a buffer of its own
    table = np.empty((2, n + u, 2))
    table[0, :n], table[1, :n], table[0, n:], table[1, n:] = ground_xy_m, ground_velocity_xy_m_s, own_xy, own_vel
    views = []
    for i in range(u):
        idx = heard[i].nonzero()[0]  # (flatnonzero costs 3x as much)
        if idx.base is not None:  # nonzero's own (k, 1) array: frozen too, nothing writable is reachable
            idx.base.setflags(write=False)
        rows = np.empty(idx.shape[0] + 1, dtype=np.int64)
        rows[0], rows[1:] = n + i, idx
        # the buffer holds this view's values and nothing else (no other UAV's state, no agent it
        # did not hear); frozen before it is sliced, so every slice is read-only too
        buf = _adopt(table.take(rows, axis=1))
        views.append(_build(LocalView, (i, step, time_s, buf[0, 0], buf[1, 0], buf[0, 1:], buf[1, 1:], _adopt(idx),
                                        r, field_m, dt_s, budget)))
    return views


def _build(cls, values: tuple):
    """A frozen dataclass from all its field values in order, without its ``__init__``.

    For the engines' per-step views, observations and broadcasts: a frozen ``__init__`` sets each
    field through ``object.__setattr__`` (1.7 us for a LocalView, about 0.6 us this way). The
    object is the same (fields, equality, pickling); only the values' checks are the caller's.
    """
    obj = object.__new__(cls)
    obj.__dict__.update(zip(_FIELDS[cls], values))
    return obj


def make_observation(local: LocalView, received: list[UavBroadcast]) -> Observation:
    """Combine a view with the broadcasts the radio delivered (copies, frozen).

    The UAV's own message and broadcasts with a non-finite position or velocity are dropped.
    """
    me = local.uav_id
    others = [b for b in received if b.uav_id != me]
    if not others:
        return _build(Observation, (local, _NO_IDS, _NO_XY, _NO_XY, _NO_IDS, _NO_TIMES, ()))
    m = len(others)
    # positions then velocities in one array, this observation's own buffer
    flat = np.array([b.position_xy_m for b in others] + [b.velocity_xy_m_s for b in others], dtype=np.float64)
    if flat.shape != (2 * m, 2):
        flat = flat.reshape(2 * m, 2)  # e.g. (1, 2) rows; a row without two values is refused here
    # rare: drop the garbled ones (a few values: a Python sum beats a ufunc reduction)
    if not math.isfinite(sum(flat.ravel().tolist())):
        good = np.isfinite(flat[:m]).all(axis=1) & np.isfinite(flat[m:]).all(axis=1)
        others = [b for b, ok in zip(others, good.tolist()) if ok]
        flat = np.concatenate((flat[:m][good], flat[m:][good]))
        m = len(others)
    counts = np.array([b.uav_id for b in others] + [b.coverage for b in others], dtype=np.int64)
    times = np.array([b.time_s for b in others], dtype=np.float64)
    for a in (flat, counts, times):
        a.setflags(write=False)  # before slicing: the slices are read-only too
    payloads = [b.payload for b in others]
    return _build(Observation, (local, counts[:m], flat[:m], flat[m:], counts[m:], times,
                                tuple(None if p is None else copy_payload(p) for p in payloads)))


def make_observations(views: list[LocalView], received: list[list[UavBroadcast]]) -> list[Observation]:
    """:func:`make_observation` of ``views[i]`` and ``received[i]`` for every ``i``, the same
    Observations (fields, values, order, read-only buffers of their own), built at once.

    A step's broadcasts are few (one per UAV) but each reaches many receivers: their positions,
    velocities, ids, coverages and times are stacked once, and each observation is a gather of the
    rows it received, instead of a Python pass over every received message. Nothing but what
    ``received[i]`` holds enters observation ``i``. (The in-process engine's radio hands over who
    heard what as a matrix instead: :func:`make_observations_batched`.)
    """
    row: dict[int, int] = {}
    casts: list[UavBroadcast] = []
    for heard in received:
        for b in heard:
            if id(b) not in row:
                row[id(b)] = len(casts)
                casts.append(b)
    stacked = _stack(casts)
    if stacked is None:  # nothing heard, or garbled shapes: one at a time, as ever
        return [make_observation(v, r) for v, r in zip(views, received)]
    good = stacked[3].tolist()  # a garbled broadcast is dropped by every receiver
    rows = [np.array([j for j in (row[id(b)] for b in heard if b.uav_id != v.uav_id) if good[j]], dtype=np.int64)
            for v, heard in zip(views, received)]
    return _gathered(views, casts, stacked, rows)


def make_observations_batched(views: list[LocalView], delivered: list[UavBroadcast],
                              receivers: list[list[int]]) -> list[Observation]:
    """:func:`make_observations` from a radio's delivery: ``delivered[k]`` reached the UAVs
    ``receivers[k]`` (indices into ``views``); each receiver hears its broadcasts in ``delivered``'s
    order. The same Observations as ``make_observations`` of the per-receiver lists, without a
    Python step per (receiver, broadcast) pair: who heard what is one ``(U, K)`` matrix, so 64 UAVs
    in range of each other cost 64 gathers a step, not 4032 list entries.
    """
    stacked = _stack(delivered)
    if stacked is None:  # nothing heard, or garbled shapes: the per-receiver lists, one at a time
        received: list[list[UavBroadcast]] = [[] for _ in views]
        for b, rs in zip(delivered, receivers):
            for r in rs:
                received[r].append(b)
        return [make_observation(v, r) for v, r in zip(views, received)]
    k = len(delivered)
    if sum(len(rs) for rs in receivers) <= _FEW_PAIRS:  # a few pairs: lists beat the matrix's array calls
        good, senders, own = stacked[3].tolist(), stacked[1][:k].tolist(), [v.uav_id for v in views]
        heard: list[list[int]] = [[] for _ in views]
        for j, rs in enumerate(receivers):
            if good[j]:  # garbled, or its own: dropped (each receiver once per broadcast, as in the matrix)
                for r in rs:
                    if own[r] != senders[j] and (not heard[r] or heard[r][-1] != j):
                        heard[r].append(j)
        return _gathered(views, delivered, stacked, heard)
    hears = np.zeros((len(views), k), dtype=bool)
    for j, rs in enumerate(receivers):
        hears[rs, j] = True
    own = np.array([v.uav_id for v in views], dtype=np.int64)
    hears &= stacked[3][None, :] & (stacked[1][:k][None, :] != own[:, None])  # garbled, or its own: dropped
    return _gathered(views, delivered, stacked, [h.nonzero()[0] for h in hears])


#: up to this many (receiver, broadcast) pairs a step, make_observations_batched lists who heard
#: what in Python (4 UAVs: a few pairs); beyond, the (U, K) matrix (64 UAVs: 4032 pairs)
_FEW_PAIRS = 48


def _stack(casts: list[UavBroadcast]):
    """``(pv (2K, 2), ints (2K,), times (K,), good (K,))``: the broadcasts' positions then
    velocities, ids then coverages, send times, and which are finite; None if there are none or a
    position or velocity is not two numbers."""
    k = len(casts)
    if k == 0:
        return None
    pv = np.array([b.position_xy_m for b in casts] + [b.velocity_xy_m_s for b in casts], dtype=np.float64)
    if pv.shape != (2 * k, 2):  # e.g. (1, 2) rows or garbled shapes
        return None
    ints = np.array([b.uav_id for b in casts] + [b.coverage for b in casts], dtype=np.int64)
    times = np.array([b.time_s for b in casts], dtype=np.float64)
    if math.isfinite(float(pv.sum())):  # one scalar test: all finite (the usual case)
        return pv, ints, times, np.ones(k, dtype=bool)
    finite = np.isfinite(pv).all(axis=1)
    return pv, ints, times, finite[:k] & finite[k:]


def _gathered(views: list[LocalView], casts: list[UavBroadcast], stacked, rows: list[np.ndarray]) -> list[Observation]:
    """Observation ``i``: ``views[i]`` and the broadcasts ``casts[rows[i]]`` (int64 rows, or a list
    of a few, in that order), gathered from the stacked arrays into buffers of its own."""
    pv, ints, times, _ = stacked
    k = len(casts)
    none = all(b.payload is None for b in casts)  # (the paper's planners: no payloads at all)
    # a payload copy_payload hands back as it is (frozen, survnet's own) is shared by its receivers:
    # asked once per broadcast, not per receiver; any other is copied for each receiver, as ever
    shared = [None] * k if none else [p if (p := b.payload) is None or copy_payload(p) is p else _COPY for b in casts]
    out = []
    for v, r in zip(views, rows):
        m = len(r)
        if not m:
            out.append(_build(Observation, (v, _NO_IDS, _NO_XY, _NO_XY, _NO_IDS, _NO_TIMES, ())))
            continue
        if type(r) is list:  # a few rows: one index array built from the list
            ix = np.array(r + [j + k for j in r], dtype=np.int64)
            flat, counts, t = pv[ix], ints[ix], times[ix[:m]]  # fresh arrays: this observation's own
        else:
            ix = np.concatenate((r, r + k))
            flat, counts, t = pv[ix], ints[ix], times[r]
            r = r.tolist() if not none else r
        for a in (flat, counts, t):
            a.setflags(write=False)  # before slicing: the slices are read-only too
        payloads = (None,) * m if none else tuple(copy_payload(casts[j].payload) if (p := shared[j]) is _COPY else p
                                                  for j in r)
        out.append(_build(Observation, (v, counts[:m], flat[:m], flat[m:], counts[m:], t, payloads)))
    return out


_COPY = object()  # _gathered: this broadcast's payload is copied for each receiver

# read-only, so one instance serves every observation that heard nobody
_NO_IDS = _frozen([], (), dtype=np.int64)
_NO_XY = _frozen([], (2,))
_NO_TIMES = _frozen([], ())


def coverage_broadcast(view: LocalView) -> UavBroadcast:
    """The default radio message: own position, velocity and number of ground agents heard.

    It carries the view's own read-only arrays (no copy needed: nobody can write them, and every
    receiver gets copies, :func:`make_observation`)."""
    return _build(UavBroadcast, (view.uav_id, view.position_xy_m, view.velocity_xy_m_s,
                                 int(view.ground_xy_m.shape[0]), view.time_s, None))


class Planner(Protocol):
    """One UAV's planner. Built from its own config and rng only; sees nothing but its inputs."""

    def broadcast(self, view: LocalView) -> UavBroadcast:
        """The message this UAV sends to its neighbours this step."""
        ...

    def decide(self, obs: Observation) -> Decision:
        """The velocity setpoint for this step."""
        ...
