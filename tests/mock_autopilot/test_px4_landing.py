"""The PX4 profile's landing and level flight against what PX4 v1.15.2 SIH does (docs/MODEL.md,
"PX4's landing"; measured from its ulog's groundtruth, 2026-12-24).

PX4 flies on EKF2's estimate, not on the truth: a vertical velocity is flown less the estimate's
vz error, so at OFFBOARD vz = 0 the true height walks by metres, and a landing from 10 m took
13.5-23.3 s to "Landing detected" (8 landings, mean 17.9). Its descent is also slowed by
PositionSmoothing's time stretch while the horizontal estimate is off the land point. The mock
used to land every time in 15.5 s and held its true height exactly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mock_autopilot import MockFleet
from mock_autopilot.px4.modes import NavState
from tests.mock_autopilot.px4_gcs import Px4Gcs

pytestmark = pytest.mark.e2e
AUTO, LAND, LOITER, OFFBOARD = 4, 6, 3, 6


def _at_10_m(seed: int, **params) -> tuple[MockFleet, Px4Gcs]:
    f = MockFleet(1, base_port=0, lockstep=True, firmware="px4", boot="fast",
                  param_overrides={"SIM_SEED": seed, **params})
    f.start()
    g = Px4Gcs(f)
    g.step(0.1)
    g.airborne(10.0)
    g.step(8.0)
    return f, g


def _land(f: MockFleet, g: Px4Gcs) -> dict:
    """NAV_LAND (no location: here) to the disarm; times from the command, vehicle seconds."""
    v = f.vehicles[0]
    t0, n = f.sim_time_s, len(g.msgs)
    assert g.command(21, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result == 0
    out = {"trace": [], "nav_disarmed": set()}
    while v.armed and f.sim_time_s - t0 < 90.0:
        g.step(0.1)
        out["trace"].append((f.sim_time_s - t0, -float(f.state.position_ned_m[0, 2]),
                             float(f.state.velocity_ned_m_s[0, 2])))
        if v.landed and "landed" not in out:
            out["landed"] = f.sim_time_s - t0
    out["disarmed"] = f.sim_time_s - t0
    g.step(2.5)
    out["beats"] = [(x.custom_mode, x.base_mode, x.system_status) for x in g.msgs[n:] if x.get_type() == "HEARTBEAT"]
    out["texts"] = [x.text for x in g.msgs[n:] if x.get_type() == "STATUSTEXT"]
    out["landed_states"] = [x.landed_state for x in g.msgs[n:] if x.get_type() == "EXTENDED_SYS_STATE"]
    return out


def test_landing_from_10_m_slows_below_land_alt1_and_alt2_then_crawls_detects_and_disarms():
    """FlightTaskAuto's schedule on the distance sensor (exact estimate: the speeds themselves):
    MPC_Z_VEL_MAX_DN 1.5 m/s at MPC_LAND_ALT1 10 m, down to MPC_LAND_SPEED 0.7 at ALT2 5 m,
    MPC_LAND_CRWL 0.3 below ALT3 1 m; "Landing detected" LNDMC_TRIG_TIME + the thrust's wind-down
    after touchdown, disarmed COM_DISARM_LAND 2 s later, then AUTO.LOITER STANDBY (the mode after
    a landing) in the very next HEARTBEAT, as PX4's: never AUTO.LAND disarmed."""
    f, g = _at_10_m(0, SIM_HGT_WANDER=0.0, SIM_XY_WANDER=0.0)
    try:
        r = _land(f, g)
    finally:
        f.close()
    tr = np.array(r["trace"])
    def speed(lo, hi):
        sel = (tr[:, 1] > lo) & (tr[:, 1] < hi)
        return float(np.median(tr[sel, 2]))
    # interpolated, 1.1 m/s at 7.5 m, which the vehicle follows a little late (PX4: 1.17 at 7.4 m)
    assert speed(9.0, 9.5) > speed(7.4, 7.6) > 1.0 and speed(7.4, 7.6) < 1.3
    assert speed(1.5, 4.5) == pytest.approx(0.7, abs=0.03)
    assert speed(0.1, 0.6) == pytest.approx(0.3, abs=0.05)              # (decelerating into it)
    touch = tr[np.argmax(tr[:, 1] <= 0.0), 0]
    assert 1.5 <= r["landed"] - touch <= 2.5                            # measured 1.7-2.7 s
    assert r["disarmed"] - r["landed"] == pytest.approx(2.0, abs=0.15)  # COM_DISARM_LAND
    assert [t for t in r["texts"] if "Land" in t or "Disarm" in t] == \
        ["Landing at current position\t", "Landing detected\t", "Disarmed by landing\t"]
    assert r["landed_states"][0] == 4 and r["landed_states"][-1] == 1   # LANDING ... ON_GROUND
    disarmed = [(cm, st) for cm, bm, st in r["beats"] if not bm & 128]
    assert disarmed and all(cm == (AUTO << 16 | LOITER << 24) and st == 3 for cm, st in disarmed)


def test_landing_time_from_10_m_spreads_with_the_estimate_as_px4_sih_s():
    """Real PX4 SIH, 8 landings from ~10 m: "Landing detected" 13.5-23.3 s after the command (mean
    17.9): its vertical velocity estimate is off by up to 0.3 m/s for seconds, and its horizontal
    estimate 0.14-0.45 m off the land point stretches the trajectory's clock to 0.79-0.95. The
    mock landed in 15.5 s whatever the seed."""
    landed = []
    for seed in range(8):
        f, g = _at_10_m(seed)
        try:
            landed.append(_land(f, g)["landed"])
        finally:
            f.close()
    assert max(landed) - min(landed) >= 3.0, landed
    assert 15.5 <= float(np.mean(landed)) <= 21.0, landed
    assert 11.0 <= min(landed) and max(landed) <= 30.0, landed


def test_a_misplaced_estimate_stretches_the_landing_as_positionsmoothing_does():
    """PositionSmoothing::_generateTrajectory runs the trajectory's clock at 1 - error /
    MPC_XY_ERR_MAX: with the horizontal estimate held ~0.5 m off (SIM_XY_WANDER large), the
    descent is slower than with it exact; with MPC_XY_ERR_MAX 0 there is no stretch."""
    def mean_descent(**params) -> float:
        f, g = _at_10_m(1, SIM_HGT_WANDER=0.0, **params)
        try:
            tr = np.array(_land(f, g)["trace"])
        finally:
            f.close()
        sel = (tr[:, 1] > 1.5) & (tr[:, 1] < 4.5)
        return float(np.mean(tr[sel, 2]))
    exact = mean_descent(SIM_XY_WANDER=0.0)
    off = mean_descent(SIM_XY_WANDER=0.6)
    assert exact == pytest.approx(0.7, abs=0.03)
    assert off < 0.85 * exact
    assert mean_descent(SIM_XY_WANDER=0.6, MPC_XY_ERR_MAX=0.0) == pytest.approx(0.7, abs=0.05)


@pytest.mark.slow
def test_offboard_level_velocity_lets_the_true_height_walk_while_the_estimate_follows_it():
    """PX4 SIH, 180 s of OFFBOARD vz = 0 velocity setpoints from 10.2 m: the true height (ulog
    groundtruth) wandered 5.4-11.0 m, the estimate within 1.4 m of it. The velocity loop holds
    the estimate's vz, whose error it flies, so nothing holds the height: survnet's height hold
    on PX4 (bridge/sitl/vehicle/offboard.py) is needed. The mock held its true height exactly."""
    spans = []
    for seed in range(3):
        f, g = _at_10_m(seed)
        try:
            g.streaming = (0.0, 0.0, 0.0)
            g.step(1.5)
            assert g.set_mode(OFFBOARD).result == 0
            true_h, gap = [], []
            for _ in range(180):
                g.step(1.0)
                h = -float(f.state.position_ned_m[0, 2])
                true_h.append(h)
                gap.append(abs(g.altitude() - h))
            assert f.vehicles[0].nav_state == NavState.OFFBOARD and f.vehicles[0].armed
        finally:
            f.close()
        spans.append(max(true_h) - min(true_h))
        assert max(gap) < 1.5                              # the estimate stays near the truth
    assert max(spans) >= 2.0, spans                        # metres of walk, as PX4's


@pytest.mark.slow
def test_changing_horizontal_velocities_at_vz_0_do_not_ratchet_the_height_down():
    """With an exact estimate nothing but the altitude coupling (SIH's height wanders up in a
    horizontal speed change) moves the height. The mock's PI loop counted its vertical integral
    on another velocity than the height's, and the coupling's kicks sank a level flight from 10.7
    to 5.6 m in 600 s of swarm-ga-like setpoints (which made survnet add its PX4 height hold;
    real PX4 walks instead, so the hold stays)."""
    f, g = _at_10_m(4, SIM_HGT_WANDER=0.0, SIM_XY_WANDER=0.0)
    try:
        g.streaming = (0.0, 0.0, 0.0)
        g.step(1.5)
        assert g.set_mode(OFFBOARD).result == 0
        rng = np.random.default_rng(1)
        heights = []
        for _ in range(120):                       # a new velocity of 0-4 m/s every 5 s
            a, s = rng.uniform(0.0, 2.0 * math.pi), rng.uniform(0.0, 4.0)
            g.streaming = (s * math.cos(a), s * math.sin(a), 0.0)
            g.step(5.0)
            heights.append(-float(f.state.position_ned_m[0, 2]))
    finally:
        f.close()
    assert min(heights) > 9.0 and max(heights) < 13.0, (min(heights), max(heights))
