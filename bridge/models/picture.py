"""The shared picture after one trip over the radio, computed without MAVLink: a radio model.

A planner's :class:`planner.picture.PicturePayload` goes on the sitl radio as ADSB_VEHICLE,
LOCAL_POSITION_NED and SET_POSITION_TARGET_LOCAL_NED frames (``bridge/sitl/picture_codec.py``).
:func:`payload_wire` is what a receiver decodes of them (degE7, cm/s, whole-second ages, float32,
milliseconds), so the in-process multicopter path (:class:`WirePayloads`) hears the same pictures
as sitl without loading the sitl package.
"""

from __future__ import annotations

import numpy as np

from bridge.models.wire import f32, ground_wire
from mock_autopilot.geodesy import GeoOrigin
from planner.picture import PicturePayload, RadioBudget, enforce_budget, make_payload


def payload_ages(payload: PicturePayload, time_s: float) -> np.ndarray:
    """``(k,)`` each ground track's age at ``time_s`` in whole seconds, 0-255 (ADSB_VEHICLE's tslc)."""
    return np.clip(np.rint(time_s - payload.ground_t_s), 0, 255).astype(np.int64)


def payload_wire(payload: PicturePayload | None, time_s: float, origin: GeoOrigin) -> PicturePayload | None:
    """What a receiver decodes of ``payload`` sent at ``time_s`` (degE7, cm/s, whole-second ages, float32, ms)."""
    if payload is None:
        return None
    ids, xy, vel = ground_wire(payload.ground_ids, payload.ground_xy_m, payload.ground_vel_m_s, origin)
    t = time_s - payload_ages(payload, time_s)
    ms = lambda x: np.rint(np.asarray(x, dtype=np.float64) * 1000.0) / 1000.0  # noqa: E731
    plan = None
    if payload.plan_leader >= 0:
        plan = (payload.plan_leader, float(ms(payload.plan_t_s)), payload.plan_ids, f32(payload.plan_xy_m),
                int(np.float32(payload.plan_hops)))
    return make_payload((ids, xy, vel, t, np.minimum(payload.ground_hops, 65535)),
                        (payload.uav_ids, f32(payload.uav_xy_m), f32(payload.uav_vel_m_s), ms(payload.uav_t_s),
                         np.zeros(len(payload.uav_ids), np.int64)), plan)



class WirePayloads:
    """The in-process multicopter path's equivalent of sending and decoding a picture, per UAV
    (``bridge.sitl.picture_codec.PayloadSender`` + ``decode_payload``), without MAVLink."""

    def __init__(self, n_uavs: int, budget_bytes_s: float, burst_s: float, origin: GeoOrigin) -> None:
        self.budgets = [RadioBudget(budget_bytes_s, burst_s) for _ in range(n_uavs)]
        self.origin = origin

    def __call__(self, sender: int, payload: PicturePayload | None, time_s: float) -> PicturePayload | None:
        """Budget-cut and wire-rounded ``payload`` as the receivers decode it (None if nothing is sent)."""
        cut = enforce_budget(payload, self.budgets[sender], time_s)
        if cut is None or cut.size_bytes == 0:
            return None
        return payload_wire(cut, time_s, self.origin)
