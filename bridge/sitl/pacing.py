"""Real time against external autopilots: how fast their clocks run, and steps paced by those clocks.

A SITL's speed-up is a ceiling, not a promise: on a loaded machine it falls behind (4 ArduCopter
SITLs at ``--speedup 10`` on 2 busy cores measured 7.1x). Each mission step therefore lasts ``dt``
of the *vehicles'* clocks (:func:`wait_for_clocks`), so a slower vehicle makes a slower run, not a
wrong one; start-up measures each vehicle's rate and refuses only a clear mismatch
(:func:`judge_clock_rate`).
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from bridge.sitl.vehicle.errors import VehicleError
from groundsim import boids
from groundsim.metrics import step_metrics

#: An external autopilot's measured clock rate, as a fraction of ``sitl.speedup``, that start-up
#: accepts. Below 1 is a loaded machine (7.1x at 10: 0.71); none runs faster than asked, but the
#: measurement read 1.3-1.4 for a mock at 10x on a loaded machine before its start point was made
#: the freshest sample (VehicleClient._anchor_clock): up to 1.5 is that jitter. Outside the band is
#: a clear mismatch (a SITL at 1x for a scenario at 10x: 0.1; at 10x for 5x: 2; at 2x for 10x: 0.2).
SPEEDUP_BAND = (0.3, 1.5)
#: Below this fraction of ``sitl.speedup`` a vehicle is reported as slow (an event).
SPEEDUP_SLOW = 0.9


def judge_clock_rate(uav: int, rate: float, nominal: float, declared: float | None = None) -> str | None:
    """Judge autopilot ``uav``'s measured clock ``rate`` (a fraction of ``nominal`` = ``sitl.speedup``).

    ``declared`` is the speed-up the SITL says it was started with (ArduPilot's SIM_SPEEDUP; None
    where the firmware has no such parameter, or it did not answer). When it is known, it alone
    decides a mismatch: a vehicle started at the scenario's speed-up that runs slower is a loaded
    machine, however slow (4 SITLs at 10x measured 1.6x at load 15 on 2 cores), never an error.
    Without it, the measured rate outside :data:`SPEEDUP_BAND` is taken as a mismatch.

    Returns:
        The warning event for a slow vehicle (below :data:`SPEEDUP_SLOW`), else None.

    Raises:
        VehicleError: a clear mismatch, naming both rates.
    """
    actual = rate * nominal
    lo, hi = SPEEDUP_BAND
    if declared is not None and abs(declared - nominal) > 0.01 * nominal:
        raise VehicleError(f"autopilot {uav} was started at --speedup {declared:g} (its SIM_SPEEDUP; it runs at "
                           f"{actual:.2g}x real time) but sitl.speedup is {nominal:g}: start it with "
                           f"--speedup {nominal:g} or set sitl.speedup={declared:g}")
    if rate > hi or (declared is None and rate < lo):
        raise VehicleError(f"autopilot {uav} runs at {actual:.2g}x real time but sitl.speedup is {nominal:g} "
                           f"(accepted: {lo * nominal:.2g}x to {hi * nominal:.2g}x): start it with "
                           f"--speedup {nominal:g} or set sitl.speedup={actual:.2g}")
    if rate < SPEEDUP_SLOW:
        return (f"start-up: autopilot {uav} runs at {actual:.2g}x real time, below sitl.speedup {nominal:g} "
                "(a loaded machine?): the mission is paced by the vehicles' own clocks, so it takes longer")
    return None


def wait_for_clocks(pump: Callable[[], None], behind: Callable[[], dict[int, float]], stall_s: float) -> None:
    """Pump until no vehicle's clock lags: ``behind()`` gives ``{uav: clock s}`` of those that have not
    reached the step's end yet.

    A vehicle whose clock stops is left to the watchdog: the wait ends once no lagging clock has
    moved for ``stall_s`` wall seconds, however slowly they run (a fixed wall deadline cut a slow
    vehicle's steps short).
    """
    moved, seen = time.monotonic(), {}
    while True:
        pump()
        lag = behind()
        if not lag:
            return
        if any(c > seen.get(i, -1e18) for i, c in lag.items()):
            moved, seen = time.monotonic(), lag
        elif time.monotonic() - moved > stall_s:
            return
        time.sleep(0.002)


def load_step_kernels(sc) -> None:
    """One ground step and one metrics call on throwaway state (its own generator: the run's streams
    are untouched), so their numba kernels are in memory before any vehicle flies in real time.

    Their first call took ~1 wall s (loaded from their cache), in which no setpoint went out, and
    PX4 left OFFBOARD at the mission's first step (0.5 wall s without setpoints at any speed factor)."""
    rng = np.random.default_rng(0)
    ground = boids.initial_state(sc.ground, rng)
    ground = boids.step(ground, sc.ground, rng)
    step_metrics(ground.position_m, np.zeros((max(sc.uav.n_uavs, 1), 2)), sc.network.ground_link_range_m,
                 sc.uav.radio_range_m)
