"""One UAV's memory of the shared picture (planner/picture.py explains the model).

Tables are struct-of-arrays indexed by id (ground ids as their telemetry carries them; UAV ids).
A record is replaced only by a newer observation (or an equally new one over fewer hops), so the
picture is the freshest of what this UAV heard itself and what reached it over the radio.
"""

from __future__ import annotations

import numpy as np

from planner.picture import (
    ADSB_FRAME_B,
    HEADER_FRAME_B,
    PLAN_ENTRY_FRAME_B,
    UAV_STATE_FRAME_B,
    PicturePayload,
    make_payload,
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
        """Keep each record if newer than what is held (or as new over fewer hops)."""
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
        # duplicates within one batch: the last newer one wins, as in arrival order
        i = ids[newer]
        self.xy[i] = np.asarray(xy)[newer]
        self.vel[i] = np.asarray(vel)[newer]
        self.t[i] = t[newer]
        self.hops[i] = hops[newer]
        self.valid[i] = True

    def alive(self, now_s: float, max_age_s: float) -> np.ndarray:
        """Ids of valid records no older than ``max_age_s``."""
        return np.flatnonzero(self.valid & (now_s - self.t <= max_age_s))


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

    def observe(self, now_s: float, own_xy, own_vel, ids, xy, vel, radio_m: float, clear_margin_m: float) -> None:
        """Fold in own hearing (hop 0) and drop tracks predicted well inside R but not heard now."""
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

    def merge(self, p: PicturePayload) -> None:
        """Fold in one received payload: every record one hop further than the sender had it."""
        self.ground.put(p.ground_ids, p.ground_xy_m, p.ground_vel_m_s, p.ground_t_s, p.ground_hops + 1)
        mine = p.uav_ids != self.uav_id
        self.uavs.put(p.uav_ids[mine], p.uav_xy_m[mine], p.uav_vel_m_s[mine], p.uav_t_s[mine], p.uav_hops[mine] + 1)

    def merge_sender_state(self, sender: int, xy, vel, t_s: float) -> None:
        """The sender's own state from its broadcast header (hop 1 for us)."""
        self.uavs.put([sender], np.reshape(xy, (1, 2)), np.reshape(vel, (1, 2)), t_s, 1)

    def tracks(self, now_s: float, drop_age_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``ids (k,)``, predicted ``xy (k, 2)`` at ``now_s`` and ``age (k,)`` s of tracks younger than ``drop_age_s``."""
        g = self.ground
        ids = g.alive(now_s, drop_age_s)
        age = now_s - g.t[ids]
        return ids, predict_track(g.xy[ids], g.vel[ids], age, self.field_m, self.tau_s), age

    def uav_states(self, now_s: float, max_age_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``ids``, positions predicted to ``now_s`` (constant velocity, at most 5 s) and ages of known UAVs."""
        u = self.uavs
        ids = u.alive(now_s, max_age_s)
        age = now_s - u.t[ids]
        xy = np.clip(u.xy[ids] + u.vel[ids] * np.minimum(age, 5.0)[:, None], 0.0, self.field_m)
        return ids, xy, age

    def payload(self, now_s: float, share_age_s: float, uav_age_s: float, room_b: float, plan=None) -> PicturePayload:
        """A broadcast payload: the plan, other UAVs' states, then ground tracks least recently sent first.

        Only what fits ``room_b`` bytes is included (the sitl/in-process engines cut the rest anyway);
        the chosen tracks are marked as sent at ``now_s``.
        """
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
        gid = gid[np.lexsort((gid, -g.t[gid], g.sent_s[gid]))]  # least recently sent, then freshest
        if np.isfinite(room):
            gid = gid[: int(max(room, 0) // ADSB_FRAME_B)]
        g.sent_s[gid] = now_s
        return make_payload((gid, g.xy[gid], g.vel[gid], g.t[gid], g.hops[gid]),
                            (uid, u.xy[uid], u.vel[uid], u.t[uid], u.hops[uid]), plan)
