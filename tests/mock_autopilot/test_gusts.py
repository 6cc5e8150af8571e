"""SIM_WIND_TURB (``world.wind_turb_m_s``): SITL's turbulence as the mock draws it, and what a GCS
and the in-process engine then see: a copter holding position scatters about it, the same in both.

The measured ArduCopter SITL scatter the numbers below are held to is docs/MODEL.md's wind table
(hovering at 10 m in GUIDED, zero velocity setpoints, SIM_WIND_SPD 0).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bridge.config import load_scenario
from bridge.inprocess.engine import InProcessEngine
from bridge.run.streams import spawn_streams
from mock_autopilot.wind import draw_gusts, gust_push_m_s2, physics_steps

from .test_energy import _set, flying  # noqa: F401  (the airborne fixture)

ROOT = Path(__file__).resolve().parents[2]
TURB = 4.0


def test_the_gusts_have_sitls_statistics():
    """update_wind's IIR at 1200 Hz: each speed's std 1.005 T; the horizontal gust turns to a new
    random azimuth every physics step (white: no correlation from one step to the next), the
    vertical one is red (0.98 from step to step)."""
    iir = np.zeros((1, 2))
    rng = np.random.default_rng(7)
    draw_gusts(iir, TURB, 600, [rng])                      # past the start-up transient (50 steps)
    g = np.concatenate([draw_gusts(iir, TURB, physics_steps(0.1), [rng])[0] for _ in range(400)])
    assert g.shape == (48000, 3)
    assert np.std(g[:, :2], axis=0) == pytest.approx([1.005 * TURB / np.sqrt(2)] * 2, rel=0.05)
    assert np.std(g[:, 2]) == pytest.approx(1.005 * TURB, rel=0.15)   # red: fewer independent samples
    lag1 = [np.corrcoef(g[:-1, k], g[1:, k])[0, 1] for k in range(3)]
    assert abs(lag1[0]) < 0.03 and abs(lag1[1]) < 0.03 and lag1[2] == pytest.approx(0.98, abs=0.01)


def test_each_uavs_gusts_are_its_own_stream_and_zero_turbulence_draws_nothing():
    one = draw_gusts(np.zeros((1, 2)), TURB, 120, [np.random.default_rng(1)])
    rngs = [np.random.default_rng(1), np.random.default_rng(2)]
    two = draw_gusts(np.zeros((2, 2)), TURB, 120, rngs)
    np.testing.assert_array_equal(two[0], one[0])          # UAV 0's gusts whatever UAV 1 does
    # the tick pushes with the mean drag of its steps' gusts: at hover, zero-mean, far below one held gust's
    held = gust_push_m_s2(np.zeros((1, 3)), np.zeros((1, 3)), one[:, :1])
    mean = gust_push_m_s2(np.zeros((1, 3)), np.zeros((1, 3)), one)
    assert np.abs(mean[0, :2]).max() < np.abs(held).max()


def _scatter(vel: np.ndarray) -> tuple[float, float]:
    """(horizontal per-axis std, vertical std) of ``(k, 3)`` NED velocities (m/s)."""
    return float(np.std(vel[:, :2], axis=0).mean()), float(np.std(vel[:, 2]))


def test_a_copter_holding_position_scatters_as_in_sitl_and_the_same_in_process(flying):  # noqa: F811
    """T = 4 m/s at 10 m: the mock over MAVLink (LOCAL_POSITION_NED at 10 Hz, 60 s) and the in-process
    engine's multicopters (4 UAVs, 150 steps) scatter alike; vertically as ArduCopter SITL does
    (0.118 m/s measured), horizontally less than SITL (0.025 measured; docs/MODEL.md)."""
    still = flying.step(5.0, each=lambda: flying.velocity(0, 0, 0))
    assert max(_scatter(np.array([[x.vx, x.vy, x.vz] for x in still if x.get_type() == "LOCAL_POSITION_NED"]))) < 0.001
    _set(flying, "SIM_WIND_TURB", TURB)
    flying.step(5.0, each=lambda: flying.velocity(0, 0, 0))
    got = flying.step(60.0, each=lambda: flying.velocity(0, 0, 0))
    mock_h, mock_v = _scatter(np.array([[x.vx, x.vy, x.vz] for x in got if x.get_type() == "LOCAL_POSITION_NED"]))

    sc = load_scenario(str(ROOT / "scenarios" / "paper_boids.yaml"),
                       {"planner.kind": "static", "uav.mobility": "multicopter", "uav.altitude_m": 10.0,
                        "world.wind_turb_m_s": TURB, "steps": 160})
    eng = InProcessEngine(sc, spawn_streams(sc.seed, 4))
    eng.start()
    from groundsim import boids
    ground = boids.initial_state(sc.ground, np.random.default_rng(0))
    vel = []
    for t in range(160):
        eng.step(t, ground)
        if t >= 10:
            vel.append(eng.operation.vehicles.base.state.velocity_ned_m_s.copy())
    proc_h, proc_v = _scatter(np.concatenate(vel))

    assert 0.08 < mock_v < 0.16 and 0.08 < proc_v < 0.16            # SITL: 0.118
    assert 0.003 < mock_h < 0.025 and 0.003 < proc_h < 0.025         # SITL: 0.025 (the mock: ~1/3 of it)
    assert proc_v == pytest.approx(mock_v, rel=0.25) and proc_h == pytest.approx(mock_h, rel=0.35)
