"""One UAV's memory of the shared picture (planner/picture.py explains the model).

Tables are struct-of-arrays indexed by id (ground ids as their telemetry carries them; UAV ids).
A record is replaced only by a newer observation (or an equally new one over fewer hops), so the
picture is the freshest of what this UAV heard itself and what reached it over the radio.
"""

from __future__ import annotations

import numpy as np

from planner._picture_kernels import (
    alive_rows,
    observe_payload_rows,
    observe_rows,
    payload_rows,
    predicted_states,
    put_rows,
    put_rows_at,
    receive_packed,
    receive_rows,
)
from planner.picture import (
    HEADER_FRAME_B,
    PLAN_ENTRY_FRAME_B,
    PicturePayload,
    make_packed_payload,
    make_payload,
    packed_parts,
    predict_track,
)


class _Table:
    """Records by id: ``xy``/``vel (n, 2)``, ``t (n,)`` observation time (-inf = none), ``hops``, ``valid``."""

    def __init__(self) -> None:
        self.xy = np.zeros((0, 2))
        self.vel = np.zeros((0, 2))
        self.t = np.zeros(0)
        self.hops = np.zeros(0, dtype=np.int64)
        self.valid = np.zeros(0, dtype=bool)
        self.sent_s = np.zeros(0)
        self.version = 0  # bumped by every change, so readers can cache what they derive

    def _grow(self, max_id: int) -> None:
        n = len(self.t)
        if max_id < n:
            return
        if max_id > 10_000_000:
            raise ValueError(f"id {max_id} too large for the picture tables")
        extra = max(max_id + 1 - n, n)
        self.xy = np.vstack([self.xy, np.zeros((extra, 2))])
        self.vel = np.vstack([self.vel, np.zeros((extra, 2))])
        self.t = np.concatenate([self.t, np.full(extra, -np.inf)])
        self.hops = np.concatenate([self.hops, np.zeros(extra, dtype=np.int64)])
        self.valid = np.concatenate([self.valid, np.zeros(extra, dtype=bool)])
        self.sent_s = np.concatenate([self.sent_s, np.full(extra, -np.inf)])

    def put(self, ids, xy, vel, t, hops) -> None:
        """Keep each record if newer than what is held (or as new over fewer hops); negative ids are ignored."""
        if type(ids) is not np.ndarray or ids.dtype != np.int64:
            ids = np.asarray(ids, dtype=np.int64)
        if ids.size == 0:
            return
        xy, vel = _rows2(xy), _rows2(vel)
        if np.ndim(t) == 0 and np.ndim(hops) == 0:
            put, args = put_rows_at, (float(t), int(hops))
        else:
            put = put_rows
            args = (np.full(ids.shape, t, dtype=np.float64) if np.ndim(t) == 0 else np.asarray(t, dtype=np.float64),
                    np.full(ids.shape, hops, dtype=np.int64) if np.ndim(hops) == 0 else np.asarray(hops, dtype=np.int64))
        # duplicates within one batch: the last newer one wins, as in arrival order
        top = put(self.xy, self.vel, self.t, self.hops, self.valid, ids, xy, vel, *args)
        if top >= 0:  # an id beyond the table: grow it, then write
            self._grow(top)
            put(self.xy, self.vel, self.t, self.hops, self.valid, ids, xy, vel, *args)
        self.version += 1

    def forget(self, ids) -> None:
        """Invalidate these records (negative information)."""
        self.valid[np.asarray(ids, dtype=np.int64)] = False
        self.version += 1

    def alive(self, now_s: float, max_age_s: float) -> np.ndarray:
        """Ids of valid records no older than ``max_age_s``."""
        return alive_rows(self.valid, self.t, float(now_s), float(max_age_s))


def _vec2(a) -> np.ndarray:
    """``(2,)`` float64 C vector (the kernels' layout), without a copy when already so."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.shape == (2,) and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(np.reshape(a, 2), dtype=np.float64)


def _rows2(a) -> np.ndarray:
    """``(k, 2)`` float64 C rows (the kernels' layout), without a copy when already so."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.ndim == 2 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(np.reshape(a, (-1, 2)), dtype=np.float64)


def _ids(a) -> np.ndarray:
    """``(k,)`` int64 C vector (the kernels' layout), without a copy when already so."""
    if type(a) is np.ndarray and a.dtype == np.int64 and a.ndim == 1 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(np.reshape(a, -1), dtype=np.int64)


def _times(a) -> np.ndarray:
    """``(k,)`` float64 C vector, without a copy when already so."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.ndim == 1 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(np.reshape(a, -1), dtype=np.float64)


def _hearing(own_xy, own_vel, ids, xy, vel, radio_m: float, clear_margin_m: float) -> tuple:
    """Own hearing in the kernels' layout: ``own``, ``own_vel (2,)``, ``ids``, ``xy``, ``vel`` and the
    squared radius within which an unheard track is dropped."""
    return (_vec2(own_xy), _vec2(own_vel), np.asarray(ids, dtype=np.int64), _rows2(xy), _rows2(vel),
            (radio_m - clear_margin_m) ** 2)


_EMPTY_PAYLOAD = make_payload()
_NO_VEC = np.zeros(2)
_NO_VEC.setflags(write=False)


class SharedPicture:
    """One UAV's ground tracks and UAV states (module doc).

    Args:
        uav_id: own id; field_m: field side (m); tau_s: damping time of the track prediction (s).
    """

    def __init__(self, uav_id: int, field_m: float, tau_s: float = 30.0) -> None:
        self.uav_id = uav_id
        self.field_m = field_m
        self.tau_s = tau_s
        self.ground = _Table()
        self.uavs = _Table()
        self._states_key: tuple | None = None
        self._states: tuple = ()

    def observe(self, now_s: float, own_xy, own_vel, ids, xy, vel, radio_m: float, clear_margin_m: float) -> None:
        """Fold in own hearing (hop 0) and drop tracks predicted well inside R but not heard now."""
        u, g = self.uavs, self.ground
        own, own_vel, ids, xy, vel, clear2 = _hearing(own_xy, own_vel, ids, xy, vel, radio_m, clear_margin_m)
        self._written(lambda: observe_rows(u.xy, u.vel, u.t, u.hops, u.valid, self.uav_id, own, own_vel, g.xy, g.vel,
                                           g.t, g.hops, g.valid, float(now_s),
                                           clear2, float(self.field_m), float(self.tau_s), ids, xy, vel))

    def observe_and_payload(self, now_s: float, own_xy, own_vel, ids, xy, vel, radio_m: float, clear_margin_m: float,
                            share_age_s: float, uav_age_s: float, room_b: float, plan=None) -> PicturePayload:
        """:meth:`observe`, then :meth:`payload` (the same tables, records and marks), in one compiled call."""
        u, g = self.uavs, self.ground
        own, own_vel, ids, xy, vel, clear2 = _hearing(own_xy, own_vel, ids, xy, vel, radio_m, clear_margin_m)
        room, plan = self._room(room_b, plan)
        rows = self._written(lambda: observe_payload_rows(
            u.xy, u.vel, u.t, u.hops, u.valid, self.uav_id, own, own_vel, g.xy, g.vel, g.t, g.hops, g.valid, g.sent_s,
            float(now_s), clear2, float(self.field_m), float(self.tau_s), ids, xy, vel, float(share_age_s),
            float(uav_age_s), float(room)))
        return make_packed_payload(*rows, plan)

    def receive(self, sender: int, xy, vel, t_s: float, p: PicturePayload | None) -> None:
        """One received broadcast: the sender's own state from its header (hop 1 for us, at ``t_s``),
        then its payload (if any), every record one hop further than the sender had it."""
        self._receive(sender, _vec2(xy), _vec2(vel), float(t_s), _EMPTY_PAYLOAD if p is None else p)

    def receive_all(self, senders: list, xy: np.ndarray, vel: np.ndarray, times: list, payloads: tuple) -> None:
        """:meth:`receive` of each ``senders[k]`` in order (``xy``/``vel (k, 2)`` float64 rows, ``times``
        (s) and ``payloads`` (None: none) as an Observation holds them): the rows made C vectors once
        for the step, not once per reception (a UAV takes a few a step)."""
        npay = len(payloads)
        xy, vel = _rows2(xy), _rows2(vel)  # each row is then a (2,) float64 C vector, as _vec2 gives
        for k, sender in enumerate(senders):
            p = payloads[k] if k < npay else None
            self._receive(sender, xy[k], vel[k], float(times[k]), _EMPTY_PAYLOAD if p is None else p)

    def merge(self, p: PicturePayload) -> None:
        """Fold in one received payload: every record one hop further than the sender had it."""
        self._receive(-1, _NO_VEC, _NO_VEC, 0.0, p)

    def merge_sender_state(self, sender: int, xy, vel, t_s: float) -> None:
        """The sender's own state from its broadcast header (hop 1 for us)."""
        self._receive(int(sender), _vec2(xy), _vec2(vel), float(t_s), _EMPTY_PAYLOAD)

    def _receive(self, sender: int, xy: np.ndarray, vel: np.ndarray, t_s: float, p: PicturePayload) -> None:
        u, g = self.uavs, self.ground
        packed = packed_parts(p)
        if packed is not None:  # survnet's own payload as payload_rows built it: its two buffers
            self._written(lambda: receive_packed(u.xy, u.vel, u.t, u.hops, u.valid, g.xy, g.vel, g.t, g.hops, g.valid,
                                                 self.uav_id, sender, xy, vel, t_s, *packed))
            return
        gp = (_ids(p.ground_ids), _rows2(p.ground_xy_m), _rows2(p.ground_vel_m_s), _times(p.ground_t_s),
              _ids(p.ground_hops))
        up = (_ids(p.uav_ids), _rows2(p.uav_xy_m), _rows2(p.uav_vel_m_s), _times(p.uav_t_s), _ids(p.uav_hops))
        self._written(lambda: receive_rows(u.xy, u.vel, u.t, u.hops, u.valid, g.xy, g.vel, g.t, g.hops, g.valid,
                                           self.uav_id, sender, xy, vel, t_s, *gp, *up))

    def _written(self, call) -> list:
        """``call()`` a kernel writing both tables: one compiled call, twice when a table must first
        grow (the kernel then writes nothing and returns the ids to hold, else ``(-1, -1)``, then
        anything else it hands back); the call reads the tables anew each time. Both tables are then
        marked changed. Returns what the kernel handed back after the two ids."""
        while True:
            grow_u, grow_g, *rest = call()
            if grow_u < 0 and grow_g < 0:
                break
            self.uavs._grow(grow_u)
            self.ground._grow(grow_g)
        self.uavs.version += 1
        self.ground.version += 1
        return rest

    def tracks(self, now_s: float, drop_age_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``ids (k,)``, predicted ``xy (k, 2)`` at ``now_s`` and ``age (k,)`` s of tracks younger than ``drop_age_s``."""
        g = self.ground
        ids = g.alive(now_s, drop_age_s)
        age = now_s - g.t[ids]
        return ids, predict_track(g.xy[ids], g.vel[ids], age, self.field_m, self.tau_s), age

    def uav_states(self, now_s: float, max_age_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``ids``, positions predicted to ``now_s`` (constant velocity, at most 5 s) and ages of known UAVs.

        Fresh arrays each call; the same call on an unchanged table is answered from a cache.
        """
        u = self.uavs
        key = (u.version, now_s, max_age_s)
        if self._states_key != key:
            ids = u.alive(now_s, max_age_s)
            xy, age = predicted_states(u.xy, u.vel, u.t, ids, float(now_s), float(self.field_m))
            self._states_key, self._states = key, (ids, xy, age)
        ids, xy, age = self._states
        return ids.copy(), xy.copy(), age.copy()

    @staticmethod
    def _room(room_b: float, plan) -> tuple:
        """``(bytes left for records, the plan or None)``: the header and, if it fits, the plan first."""
        room = room_b - HEADER_FRAME_B
        if plan is not None:
            need = PLAN_ENTRY_FRAME_B * len(plan[2])
            plan = plan if need <= room else None
            room -= need if plan is not None else 0
        return room, plan

    def payload(self, now_s: float, share_age_s: float, uav_age_s: float, room_b: float, plan=None) -> PicturePayload:
        """A broadcast payload: the plan, other UAVs' states, then ground tracks least recently sent first.

        Only what fits ``room_b`` bytes is included (the sitl/in-process engines cut the rest anyway);
        the chosen tracks are marked as sent at ``now_s``.
        """
        room, plan = self._room(room_b, plan)
        u, g = self.uavs, self.ground
        rows = payload_rows(g.xy, g.vel, g.t, g.hops, g.valid, g.sent_s, u.xy, u.vel, u.t, u.hops, u.valid,
                            self.uav_id, float(now_s), float(share_age_s), float(uav_age_s), float(room))
        return make_packed_payload(*rows, plan)
