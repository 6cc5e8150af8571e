"""What both engines do the same way around the relief machine (issue 22): its settings, its radio,
the flight a machine asks for, and the operation's summary. One copy for the in-process engine
(bridge/inprocess/operations.py) and the sitl engine (bridge/sitl/operations.py).

The decisions themselves are :func:`bridge.models.relief.step`'s, per UAV, from what that UAV knows.

Randomness: ``SeedSequence(seed, spawn_key=(5,))`` spawns (losses, relief radio) for either engine.
Units: m, s, m/s, mAh, Wh; positions on the field (x north, y east).
"""

from __future__ import annotations

import math

import numpy as np

from bridge.models import operations as ops
from bridge.models import relief as rl
from bridge.models.radio import RadioModel, RadioParams

#: spawn_key of the operation's streams (losses, relief radio): the sixth child of the run's SeedSequence
OPERATION_STREAMS_KEY = 5
#: how fast a transit closes on its target (1/s): speed min(cruise, gain * distance), no overshoot
APPROACH_1_S = 0.5
#: a UAV's phase once lost (metrics' fleet_phases)
LOST = -1


def relief_params(sc, **engine) -> rl.ReliefParams:
    """The relief machine's settings from the scenario (capacity: ``uav.endurance_min``; inf:
    unlimited); ``engine``: what the engine flying them does differently (e.g. ``descend_m_s``)."""
    u = sc.uav
    cap = math.inf if u.endurance_min is None else rl.capacity_for_endurance_mah(u.endurance_min)
    return rl.ReliefParams(capacity_mah=cap, reserve_pct=u.reserve_pct, base_xy_m=ops.base_xy_m(sc),
                           turnaround_s=u.turnaround_min * 60.0, altitude_m=u.altitude_m, **engine)


def operation_rngs(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """(losses, relief radio) streams of a run with seed ``seed``."""
    loss_seq, radio_seq = np.random.SeedSequence(seed, spawn_key=(OPERATION_STREAMS_KEY,)).spawn(2)
    return np.random.default_rng(loss_seq), np.random.default_rng(radio_seq)


def transit_velocity_m_s(target_xy_m: np.ndarray, xy_m: np.ndarray, p: rl.ReliefParams, dt_s: float) -> np.ndarray:
    """``(2,)`` the horizontal velocity (m/s) of a transit from ``xy_m`` to ``target_xy_m``: ``cruise_m_s``
    (which the home estimate assumes), slowing near the target so it stops there without overshoot."""
    d = np.asarray(target_xy_m, dtype=np.float64) - np.asarray(xy_m, dtype=np.float64)
    dist = float(np.hypot(*d))
    if dist <= 1e-9:
        return np.zeros(2)
    return d / dist * min(p.cruise_m_s, APPROACH_1_S * dist / dt_s + 0.5, dist / dt_s)


def draw_losses(t: int, loss_steps: list[int], rate_per_uav_h: float, airborne: np.ndarray, lost: np.ndarray,
                rng: np.random.Generator, dt_s: float) -> list[int]:
    """UAVs lost at step ``t`` (``faults.uav_loss``): one airborne UAV (any UAV not lost when none is
    airborne) for each given step reached (``loss_steps`` sorted; those reached are taken off it),
    and, with a rate per UAV-hour, each airborne UAV with probability ``1 - exp(-rate dt)``."""
    live = np.flatnonzero(np.asarray(airborne, dtype=bool) & ~np.asarray(lost, dtype=bool))
    down: list[int] = []
    while loss_steps and loss_steps[0] <= t:
        loss_steps.pop(0)
        pool = [i for i in live if i not in down] or [i for i in np.flatnonzero(~lost) if i not in down]
        if pool:
            down.append(int(rng.choice(pool)))
    if rate_per_uav_h > 0.0 and live.size:
        hit = rng.random(live.size) < -math.expm1(-rate_per_uav_h * dt_s / 3600.0)
        down += [int(i) for i in live[hit] if int(i) not in down]
    return down


class ReliefRadio:
    """The relief messages' own radio: ``sitl.radio`` latency and loss, the reach of the UAVs'
    telemetry radios to the base (the whole field: a call must reach a spare waiting at the base;
    the relay radio's R would not), its own stream.

    Args:
        sc: the scenario; n: UAVs in the fleet; rng: the relief radio's stream (:func:`operation_rngs`).
    """

    def __init__(self, sc, n: int, rng: np.random.Generator) -> None:
        r = sc.sitl.radio
        self.model = RadioModel(RadioParams(r.latency_s, r.loss, r.budget_bytes_s, False), n, rng)
        self.range_m = 4.0 * sc.field_size_m
        self.n = n

    def exchange(self, now_s: float, say, xy_m: np.ndarray, live: np.ndarray) -> list[list[rl.ReliefMsg]]:
        """Send what the live UAVs ``say`` (:class:`~bridge.models.relief.ReliefMsg`, any order) and
        return, per UAV, what it hears now."""
        said: dict[int, tuple] = {}
        for m in say:
            if live[m.sender]:
                said.setdefault(int(m.sender), ())
                said[int(m.sender)] += (m,)
        if said:  # (most steps nobody says anything: the radio then has nothing to queue or draw)
            self.model.send_all(now_s, said, np.asarray(xy_m, dtype=np.float64), self.range_m, alive=live)
        inbox: list[list[rl.ReliefMsg]] = [[] for _ in range(self.n)]
        for receiver, _sender, msgs in self.model.deliver(now_s):
            inbox[receiver].extend(msgs)
        return inbox


def operation_summary(sc, p: rl.ReliefParams, handovers: int, lost: np.ndarray, energy_wh: float,
                      landing_pct: list[float], losses: list[str]) -> dict:
    """summary.json ``operations`` (the same keys from either engine)."""
    return {"handovers": int(handovers), "uavs_lost": int(np.sum(lost)), "energy_wh": round(float(energy_wh), 3),
            "min_landing_battery_pct": round(min(landing_pct), 3) if landing_pct else None,
            "landings": len(landing_pct), "fleet": ops.fleet_size(sc), "spares": sc.uav.spares,
            "capacity_mah": None if math.isinf(p.capacity_mah) else round(p.capacity_mah, 3),
            "losses": list(losses)}
