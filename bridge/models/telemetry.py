"""Ground telemetry: what each UAV hears of the ground swarm, as the world sends it.

The model (:class:`GroundTelemetryModel`, no I/O) is shared by both engines: every report period it
selects, for each UAV, the ground agents within that UAV's radio range (groundsim's range filter on
true positions), drops each report with probability ``loss``, adds Gaussian position/velocity noise
and delivers the batch ``latency_s`` later. The SITL engine sends each batch as ADSB_VEHICLE
messages (one per agent, ICAO_address = agent id, so ids past 255 work) followed by a SYSTEM_TIME
marker; the in-process engine hands the same batch through :func:`bridge.models.wire.ground_wire`.

Why ADSB_VEHICLE: it is the standard message for "another vehicle's position and velocity" that
stock ground stations (MAVProxy, Mission Planner, QGroundControl) already draw; its address is
32-bit; it decodes with stock pymavlink; its degE7 / cm/s resolution (~1 cm, 1 cm/s) is far below
the swarm's scales.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from groundsim.checks import check_fields
from groundsim.telemetry import hearing

_EPS_S = 1e-9


@dataclass(frozen=True)
class GroundTelemetryParams:
    """``sitl.ground_telemetry:`` keys.

    Attributes:
        rate_hz: report rate per agent (Hz). Batches go out on step boundaries, every
            ``max(1, round(1 / (rate_hz * dt_s)))`` steps.
        position_noise_m: std of Gaussian noise on each reported coordinate (m).
        velocity_noise_m_s: std of Gaussian noise on each reported velocity component (m/s).
        latency_s: delay from measurement to delivery (s).
        loss: probability that one agent's report to one UAV is lost.
    """

    rate_hz: float = field(default=1.0, metadata={"min": 1e-3})
    position_noise_m: float = field(default=0.0, metadata={"min": 0.0})
    velocity_noise_m_s: float = field(default=0.0, metadata={"min": 0.0})
    latency_s: float = field(default=0.0, metadata={"min": 0.0})
    loss: float = field(default=0.0, metadata={"min": 0.0, "max": 1.0})

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class GroundBatch:
    """Reports for one UAV measured at ``time_s``: ``ids (k,)``, ``xy_m (k, 2)``, ``vel_m_s (k, 2)``."""

    uav: int
    time_s: float
    deliver_s: float
    ids: np.ndarray
    xy_m: np.ndarray
    vel_m_s: np.ndarray


class GroundTelemetryModel:
    """The world side of the ground telemetry (state between steps: the delivery queue).

    Args:
        params: rate, noise, latency, loss.
        n_uavs: number of listeners.
        dt_s: seconds per step.
        rng: this component's own stream (draws only when noise or loss is on).
    """

    def __init__(self, params: GroundTelemetryParams, n_uavs: int, dt_s: float, rng: np.random.Generator) -> None:
        self.params = params
        self.n_uavs = n_uavs
        self.every_steps = max(1, int(round(1.0 / (params.rate_hz * dt_s))))
        self._rng = rng
        self._queue: deque[GroundBatch] = deque()

    def measure(self, step: int, time_s: float, ground_xy_m, ground_vel_m_s, uav_xy_m, range_m: float,
                alive=None) -> None:
        """Queue this step's reports (if the step is a report step) for every live UAV.

        Args:
            ground_xy_m, ground_vel_m_s: ``(N, 2)`` true ground state.
            uav_xy_m: ``(U, 2)`` true UAV positions (the range filter's centres).
            alive: ``(U,)`` bool, listeners that exist (a lost UAV hears nothing); default all.
        """
        if step % self.every_steps:
            return
        p = self.params
        g_xy = np.asarray(ground_xy_m, dtype=np.float64)
        g_vel = np.asarray(ground_vel_m_s, dtype=np.float64)
        heard = hearing(g_xy, np.asarray(uav_xy_m, dtype=np.float64), range_m)
        for i in range(self.n_uavs):
            if alive is not None and not alive[i]:
                continue
            idx = heard[i].nonzero()[0]
            if p.loss > 0.0:
                idx = idx[self._rng.random(idx.shape[0]) >= p.loss]
            xy = g_xy[idx]  # (fancy indexing copies)
            vel = g_vel[idx]
            if p.position_noise_m > 0.0:
                xy += self._rng.normal(0.0, p.position_noise_m, xy.shape)
            if p.velocity_noise_m_s > 0.0:
                vel += self._rng.normal(0.0, p.velocity_noise_m_s, vel.shape)
            self._queue.append(GroundBatch(i, time_s, time_s + p.latency_s, idx, xy, vel))

    def deliver(self, time_s: float) -> list[GroundBatch]:
        """Pop every batch due at ``time_s`` (in measurement order)."""
        out = []
        keep: deque[GroundBatch] = deque()
        while self._queue:
            b = self._queue.popleft()
            (out if b.deliver_s <= time_s + _EPS_S else keep).append(b)
        self._queue = keep
        return out
