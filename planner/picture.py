"""The shared picture: what one UAV knows of the ground and of the other UAVs, and how it travels.

Every UAV keeps a :class:`SharedPicture`: one track per ground agent ever heard (position,
velocity, the time it was observed, and how many radio hops the observation travelled) and one
state per other UAV. Its own observations enter with hop 0; everything else arrives only inside
neighbours' broadcasts (:class:`PicturePayload`, carried in
:attr:`planner.types.UavBroadcast.payload`), which the engine's radio delivers within R, with its
latency and loss. A UAV re-broadcasts what it has heard, so knowledge moves one hop per step and
never faster: there is no other path between UAVs.

Memory: a track not heard again is predicted forward (:func:`predict_track`, a damped
constant-velocity model) with an uncertainty growing with its age, ``sigma = sigma0 + v_max age``;
it is dropped at ``drop_age_s`` or when this UAV flies over its predicted position and does not
hear it (negative information).

Radio budget: each broadcast's payload is sized as the standard MAVLink 2 frames the sitl engine
sends (docs/MODEL.md): one ADSB_VEHICLE (38-byte payload, 50-byte frame) per ground track, one
forwarded LOCAL_POSITION_NED (28, 40) per other UAV's state, one SET_POSITION_TARGET_LOCAL_NED
(53, 65) per UAV of a relayed plan, and a NAMED_VALUE_INT 'pic' header (18, 30) in front of a
non-empty payload. A token bucket (:class:`RadioBudget`) refills at
``budget_bytes_s`` and holds at most ``burst_s`` seconds of it; the engine applies the same bucket
and cuts whatever a payload carries beyond it (:func:`enforce_budget`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

ADSB_FRAME_B = 50  # ADSB_VEHICLE: 10-byte MAVLink 2 header + 38-byte payload + 2-byte CRC
UAV_STATE_FRAME_B = 40  # LOCAL_POSITION_NED forwarded with its sender's sysid: 10 + 28 + 2
PLAN_ENTRY_FRAME_B = 65  # SET_POSITION_TARGET_LOCAL_NED addressed to one member: 10 + 53 + 2
HEADER_FRAME_B = 30  # NAMED_VALUE_INT 'pic' (how many payload frames follow): 10 + 18 + 2, if any
UNLIMITED_B_S = 1e9  # a budget this large is "unlimited"


def _ro(a, tail=(), dtype=np.float64, copy: bool = True) -> np.ndarray:
    if not copy and type(a) is np.ndarray and a.dtype == dtype and a.shape[1:] == tail and a.ndim == len(tail) + 1:
        a.setflags(write=False)  # a fresh array of the right form: frozen in place
        return a
    arr = np.array(a, dtype=dtype, copy=True) if copy else np.asarray(a, dtype=dtype)
    if arr.ndim != len(tail) + 1 or arr.shape[1:] != tail:
        arr = arr.reshape((-1, *tail))
    if copy and isinstance(arr.base, np.ndarray):  # a reshaped copy: its own buffer frozen too
        arr.base.setflags(write=False)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class PicturePayload:
    """What one broadcast carries besides the sender's own state (read-only arrays).

    Ground tracks: ``ground_ids (k,)``, ``ground_xy_m``/``ground_vel_m_s (k, 2)``, ``ground_t_s (k,)``
    (time of observation, s), ``ground_hops (k,)`` (hops so far: 0 = the sender heard it itself).
    UAV states: ``uav_ids (m,)``, ``uav_xy_m``/``uav_vel_m_s (m, 2)``, ``uav_t_s``, ``uav_hops``.
    Plan: ``plan_leader`` (-1 = none), ``plan_t_s`` (when it was made), ``plan_ids (g,)``,
    ``plan_xy_m (g, 2)`` target positions, ``plan_hops``.
    """

    ground_ids: np.ndarray
    ground_xy_m: np.ndarray
    ground_vel_m_s: np.ndarray
    ground_t_s: np.ndarray
    ground_hops: np.ndarray
    uav_ids: np.ndarray
    uav_xy_m: np.ndarray
    uav_vel_m_s: np.ndarray
    uav_t_s: np.ndarray
    uav_hops: np.ndarray
    plan_leader: int = -1
    plan_t_s: float = 0.0
    plan_ids: np.ndarray = None  # type: ignore[assignment]
    plan_xy_m: np.ndarray = None  # type: ignore[assignment]
    plan_hops: int = 0

    def __getstate__(self) -> dict:
        """Pickled without the packed buffers (an unpickled payload's fields are arrays of their own)."""
        _unpack(self)
        state = dict(self.__dict__)
        state.pop(_PACKED, None)
        return state

    def __getattr__(self, name: str):
        """Only reached for a field missing from the instance: a packed payload's track and UAV
        arrays, made on first use (most payloads are only ever read whole, through packed_parts)."""
        if name in _LAZY_FIELDS and _PACKED in self.__dict__:
            _unpack(self)
            return self.__dict__[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def size_bytes(self) -> int:
        """Encoded size on the radio, bytes (the MAVLink frames of the module doc)."""
        packed = self.__dict__.get(_PACKED)  # survnet's own: frozen, sized once when built
        if packed is not None:
            return packed[4]
        g = 0 if self.plan_leader < 0 or self.plan_ids is None else len(self.plan_ids)
        return _size_bytes(len(self.ground_ids), len(self.uav_ids), g)


def _size_bytes(k: int, m: int, g: int) -> int:
    """Bytes of a payload of k tracks, m UAV states and a plan for g UAVs (the module doc's frames)."""
    body = ADSB_FRAME_B * k + UAV_STATE_FRAME_B * m + PLAN_ENTRY_FRAME_B * g
    return body + HEADER_FRAME_B if body else 0


_PAYLOAD_FIELDS = tuple(f.name for f in fields(PicturePayload))
_ARRAY_FIELDS = tuple(name for name in _PAYLOAD_FIELDS if name not in ("plan_leader", "plan_t_s", "plan_hops"))
_LAZY_FIELDS = _PAYLOAD_FIELDS[:10]  # the track and UAV arrays, views of a packed payload's buffers
_SEALED = "_survnet_sealed"  # not a field: equality, replace() and the codecs ignore it
_PACKED = "_survnet_packed"  # not a field either: make_packed_payload's (ints, floats, k, m, size_bytes), never pickled
# read-only, so one instance of each serves every empty part of every payload (copied when asked to)
_EMPTY = tuple(_ro(np.zeros((0, *tail), dtype), tail, dtype) for tail, dtype in
               (((), np.int64), ((2,), np.float64), ((2,), np.float64), ((), np.float64), ((), np.int64)))


def make_payload(ground=None, uavs=None, plan=None, copy: bool = True) -> PicturePayload:
    """Frozen payload from tuples ``ground=(ids, xy, vel, t, hops)``, ``uavs=(...)``, ``plan=(leader, t, ids, xy, hops)``.

    ``copy=False``: the ground and UAV arrays are fresh ones nobody else holds (e.g. fancy-indexed
    from a table) and are frozen in place instead of copied; the plan is always copied.
    """
    c = copy
    g = _EMPTY if ground is None else ground
    u = _EMPTY if uavs is None else uavs
    leader, t, ids, xy, hops = (-1, 0.0, _EMPTY[0], _EMPTY[1], 0) if plan is None else plan
    # the dataclass's own __init__ sets its 15 fields one object.__setattr__ at a time (a payload
    # per UAV per step and per receiver): the same object, built directly
    obj = object.__new__(PicturePayload)
    obj.__dict__.update(zip(_PAYLOAD_FIELDS, (
        _ro(g[0], (), np.int64, c), _ro(g[1], (2,), copy=c), _ro(g[2], (2,), copy=c), _ro(g[3], copy=c),
        _ro(g[4], (), np.int64, c), _ro(u[0], (), np.int64, c), _ro(u[1], (2,), copy=c), _ro(u[2], (2,), copy=c),
        _ro(u[3], copy=c), _ro(u[4], (), np.int64, c),
        int(leader), float(t), _ro(ids, (), np.int64), _ro(xy, (2,)), int(hops),
    )))
    obj.__dict__[_SEALED] = True  # every array is survnet's own and frozen (copy_payload may share it)
    return obj


def make_packed_payload(ints: np.ndarray, floats: np.ndarray, k: int, m: int, plan=None) -> PicturePayload:
    """:func:`make_payload` of k tracks and m UAV states packed in two fresh buffers nobody else
    holds (``planner._picture_kernels.payload_rows``' layout: ints = ids, hops of the tracks, then
    of the UAVs; floats = xy, vel, t of the tracks, then of the UAVs). Both are frozen and every
    field is a read-only view of them: the same values and dtypes, without a copy or a check per
    field (a payload per UAV per step). The track and UAV fields are made when first read (most
    payloads are only read whole, by a receiver's kernel through :func:`packed_parts`)."""
    ints.setflags(write=False)
    floats.setflags(write=False)
    leader, t, ids, xy, hops = (-1, 0.0, _EMPTY[0], _EMPTY[1], 0) if plan is None else plan
    obj = object.__new__(PicturePayload)
    d = obj.__dict__
    d["plan_leader"], d["plan_t_s"], d["plan_hops"] = int(leader), float(t), int(hops)
    d["plan_ids"] = _EMPTY[0] if plan is None else _ro(ids, (), np.int64)
    d["plan_xy_m"] = _EMPTY[1] if plan is None else _ro(xy, (2,))
    d[_SEALED] = True
    # sized once: its fields' lengths are fixed
    d[_PACKED] = (ints, floats, k, m, _size_bytes(k, m, len(d["plan_ids"]) if leader >= 0 else 0))
    return obj


def _unpack(p: PicturePayload) -> None:
    """Make a packed payload's track and UAV fields (read-only views of its buffers), if not yet."""
    d = p.__dict__
    packed = d.get(_PACKED)
    if packed is None or _LAZY_FIELDS[0] in d:
        return
    ints, floats, k, m, _ = packed
    a, b = 2 * k, 5 * k
    d.update(zip(_LAZY_FIELDS, (
        ints[:k], floats[:a].reshape(k, 2), floats[a : 2 * a].reshape(k, 2), floats[2 * a : b], ints[k:a],
        ints[a : a + m], floats[b : b + 2 * m].reshape(m, 2), floats[b + 2 * m : b + 4 * m].reshape(m, 2),
        floats[b + 4 * m : b + 5 * m], ints[a + m : a + 2 * m],
    )))


def packed_parts(p: PicturePayload) -> tuple | None:
    """``(ints, floats, k, m)`` of a payload :func:`make_packed_payload` built (its fields are views
    of these frozen buffers: a receiver's kernel may read them whole), else None."""
    packed = p.__dict__.get(_PACKED)
    if packed is None or packed[0].flags.writeable or packed[1].flags.writeable:
        return None
    return packed[:4]


def _take(p: PicturePayload, n_ground: int, n_uav: int, plan: bool) -> PicturePayload:
    gs, us = slice(0, n_ground), slice(0, n_uav)
    return make_payload(
        (p.ground_ids[gs], p.ground_xy_m[gs], p.ground_vel_m_s[gs], p.ground_t_s[gs], p.ground_hops[gs]),
        (p.uav_ids[us], p.uav_xy_m[us], p.uav_vel_m_s[us], p.uav_t_s[us], p.uav_hops[us]),
        (p.plan_leader, p.plan_t_s, p.plan_ids, p.plan_xy_m, p.plan_hops) if plan and p.plan_leader >= 0 else None,
    )


def truncate_payload(p: PicturePayload, max_bytes: float) -> PicturePayload:
    """The longest prefix that fits ``max_bytes``: the plan (whole or not at all), UAV states, ground tracks."""
    packed = p.__dict__.get(_PACKED)
    if packed is not None and 0 < packed[4] <= max_bytes:  # survnet's own, all of it fits: itself, as below
        return p
    room = float(max_bytes) - HEADER_FRAME_B
    plan_b = PLAN_ENTRY_FRAME_B * (len(p.plan_ids) if p.plan_leader >= 0 else 0)
    plan = p.plan_leader >= 0 and plan_b <= room
    room -= plan_b if plan else 0
    n_uav = int(min(len(p.uav_ids), room // UAV_STATE_FRAME_B))
    room -= n_uav * UAV_STATE_FRAME_B
    n_ground = int(min(len(p.ground_ids), room // ADSB_FRAME_B))
    if plan == (p.plan_leader >= 0) and n_uav == len(p.uav_ids) and n_ground == len(p.ground_ids):
        return p
    return _take(p, n_ground, n_uav, plan)


class RadioBudget:
    """Token bucket of one radio: ``rate_b_s`` bytes/s, at most ``burst_s`` seconds saved (bytes)."""

    def __init__(self, rate_b_s: float, burst_s: float = 2.0) -> None:
        self.rate = float(rate_b_s)
        self.cap = self.rate * max(burst_s, 1.0)
        self.tokens = 0.0
        self.last_s: float | None = None

    def allowance(self, time_s: float) -> float:
        """Bytes that may be sent at ``time_s`` (refills first; idempotent for one time)."""
        if self.rate >= UNLIMITED_B_S:
            return math.inf
        if self.last_s is None or time_s > self.last_s:
            dt = 1.0 if self.last_s is None else time_s - self.last_s
            self.tokens = min(self.cap, self.tokens + self.rate * dt)
            self.last_s = time_s
        return self.tokens

    def spend(self, n_bytes: float) -> None:
        """Take ``n_bytes`` from the bucket (after :meth:`allowance` at the same time)."""
        if self.rate < UNLIMITED_B_S:
            self.tokens = max(0.0, self.tokens - n_bytes)


def enforce_budget(payload: PicturePayload | None, budget: RadioBudget, time_s: float) -> PicturePayload | None:
    """Engine side: cut ``payload`` to the sender's bucket at ``time_s`` and spend what is sent."""
    if payload is None:
        return None
    cut = truncate_payload(payload, budget.allowance(time_s))
    budget.spend(cut.size_bytes)
    return cut


def track_damping(age_s, tau_s: float) -> np.ndarray:
    """``1 - exp(-age / tau)``: the fraction of ``v tau`` a track has moved after ``age_s`` (the compiled
    picture kernels compute it per row with the C library's exp: planner/_picture_kernels.py)."""
    return 1.0 - np.exp(-np.asarray(age_s, dtype=np.float64) / tau_s)


def predict_track(xy_m, vel_m_s, age_s, field_m: float, tau_s: float) -> np.ndarray:
    """Damped constant velocity ``xy + v tau (1 - exp(-age/tau))``, folded into the field (bounce-back)."""
    p = np.asarray(xy_m, dtype=np.float64) + np.asarray(vel_m_s) * tau_s * track_damping(age_s, tau_s)[..., None]
    p = np.mod(p, 2.0 * field_m)
    return np.where(p > field_m, 2.0 * field_m - p, p)


def copy_payload(p: PicturePayload) -> PicturePayload:
    """A read-only copy for one receiver: ``p`` itself when :func:`make_payload` built it and all
    its arrays are still frozen (nobody can change them: every receiver may hold the same one),
    else a fresh copy (e.g. a user's planner built the payload from arrays it may still write)."""
    d = p.__dict__
    if packed_parts(p) is not None and not (d["plan_ids"].flags.writeable or d["plan_xy_m"].flags.writeable):
        return p  # its other arrays are views made read-only of the two frozen buffers: 4 flags, not 12
    if d.get(_SEALED) and not any(getattr(p, name).flags.writeable for name in _ARRAY_FIELDS):
        return p
    return make_payload((p.ground_ids, p.ground_xy_m, p.ground_vel_m_s, p.ground_t_s, p.ground_hops),
                        (p.uav_ids, p.uav_xy_m, p.uav_vel_m_s, p.uav_t_s, p.uav_hops),
                        (p.plan_leader, p.plan_t_s, p.plan_ids, p.plan_xy_m, p.plan_hops) if p.plan_leader >= 0 else None)
