"""Unit tests of the pure dynamics against the measured ArduCopter step responses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mock_autopilot import dynamics as dyn
from mock_autopilot import step_response as sr

PARAMS = dyn.DynamicsParams.from_defaults()


@pytest.fixture(scope="module")
def figures():
    return sr.figures(PARAMS)


@pytest.mark.parametrize("key", sorted(sr.MEASURED))
def test_step_response_within_10_percent(figures, key):
    measured = sr.MEASURED[key]
    model = figures[key]
    if key == "overshoot_frac":
        # 1.5 % of 5 m/s: compare in absolute terms (10 % of a percentage point scale).
        assert abs(model - measured) <= 0.1 * measured + 0.002, (key, model)
    else:
        assert abs(model - measured) <= 0.1 * measured, (key, model, measured)


def hover(n=1, alt=20.0):
    return dyn.initial_state(np.tile([0.0, 0.0, -alt], (n, 1)), params=PARAMS)


def test_speed_ceiling_from_angle_max():
    st = dyn.advance(hover(), dyn.velocity_target([[30.0, 0.0, 0.0]]), 30.0, PARAMS)
    assert st.velocity_ned_m_s[0, 0] == pytest.approx(10.3, rel=0.02)
    p45 = dyn.DynamicsParams.from_arducopter({"ANGLE_MAX": 4500})
    st = dyn.advance(dyn.initial_state([[0, 0, -20.0]], params=p45),
                     dyn.velocity_target([[30.0, 0.0, 0.0]]), 30.0, p45)
    assert st.velocity_ned_m_s[0, 0] == pytest.approx(15.2, rel=0.02)
    roll, pitch = dyn.attitude_rad(st, p45)
    assert math.degrees(-pitch[0]) == pytest.approx(45.0, abs=1.5)


def test_vertical_limit():
    up = dyn.advance(hover(), dyn.velocity_target([[0.0, 0.0, -5.0]]), 10.0, PARAMS)
    assert -up.velocity_ned_m_s[0, 2] == pytest.approx(5.0, abs=0.25)
    fast = dyn.advance(hover(), dyn.velocity_target([[0.0, 0.0, -20.0]]), 10.0, PARAMS)
    assert -fast.velocity_ned_m_s[0, 2] <= 5.2 + 0.15


def test_pure_and_vectorised():
    st = hover(3)
    before = st.copy()
    tg = dyn.velocity_target([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [3.0, -1.0, 0.5]])
    out = dyn.advance(st, tg, 2.0, PARAMS)
    for f in ("position_ned_m", "velocity_ned_m_s", "delay_buffer_m_s"):
        np.testing.assert_array_equal(getattr(st, f), getattr(before, f))
    for i in range(3):
        single = dyn.advance(hover(1), dyn.velocity_target(tg.velocity_ned_m_s[i:i + 1]), 2.0,
                             PARAMS)
        np.testing.assert_allclose(out.position_ned_m[i], single.position_ned_m[0])


def test_advance_equals_repeated_step():
    tg = dyn.velocity_target([[2.0, 1.0, 0.0]])
    a = dyn.advance(hover(), tg, 1.0, PARAMS)
    b = hover()
    for _ in range(50):
        b = dyn.step(b, tg, PARAMS.dt_s, PARAMS)
    np.testing.assert_allclose(a.position_ned_m, b.position_ned_m)


def test_dead_time():
    tg = dyn.velocity_target([[5.0, 0.0, 0.0]])
    st = dyn.advance(hover(), tg, PARAMS.delay_s - 1e-9, PARAMS)
    assert st.velocity_ned_m_s[0, 0] == 0.0
    st = dyn.advance(st, tg, 0.2, PARAMS)
    assert st.velocity_ned_m_s[0, 0] > 0.0


def test_ground_contact_holds_and_releases():
    st = dyn.initial_state([[0.0, 0.0, 0.0]], params=PARAMS)
    st = dyn.advance(st, dyn.velocity_target([[3.0, 0.0, 1.0]]), 3.0, PARAMS)
    assert st.position_ned_m[0].tolist() == [0.0, 0.0, 0.0]
    st = dyn.advance(st, dyn.velocity_target([[0.0, 0.0, -1.0]]), 3.0, PARAMS)
    assert st.position_ned_m[0, 2] < -1.0


def test_position_target_converges_without_big_overshoot():
    tg = dyn.position_target([[30.0, -20.0, -20.0]], speed_limit_m_s=10.0)
    st = hover()
    peak = 0.0
    for _ in range(40):
        st = dyn.advance(st, tg, 1.0, PARAMS)
        d = st.position_ned_m[0] - tg.position_ned_m[0]
        peak = max(peak, float(np.dot(d[:2], [30.0, -20.0]) / math.hypot(30, 20)))
    np.testing.assert_allclose(st.position_ned_m[0], [30.0, -20.0, -20.0], atol=0.05)
    assert peak < 0.5


def test_non_finite_targets_keep_state_finite():
    tg = dyn.velocity_target([[np.nan, np.inf, -np.inf]])
    tg.yaw_rate_rad_s[:] = np.nan
    st = dyn.advance(hover(), tg, 5.0, PARAMS)
    for f in ("position_ned_m", "velocity_ned_m_s", "yaw_rad"):
        assert np.all(np.isfinite(getattr(st, f)))


def test_yaw_slews_to_target():
    tg = dyn.velocity_target([[0.0, 0.0, 0.0]])
    tg.yaw_rad[:] = math.pi / 2
    st = dyn.advance(hover(), tg, 1.0, PARAMS)
    assert st.yaw_rad[0] == pytest.approx(math.radians(60.0), abs=0.03)
    st = dyn.advance(st, tg, 1.0, PARAMS)
    assert st.yaw_rad[0] == pytest.approx(math.pi / 2, abs=1e-9)


def test_gusts_are_seeded():
    p = dyn.DynamicsParams.from_arducopter({"SIM_GUST_STD": 0.5})
    a = dyn.advance(hover(), dyn.velocity_target([[0, 0, 0.0]]), 1.0, p, np.random.default_rng(1))
    b = dyn.advance(hover(), dyn.velocity_target([[0, 0, 0.0]]), 1.0, p, np.random.default_rng(1))
    np.testing.assert_array_equal(a.position_ned_m, b.position_ned_m)
    assert np.any(a.velocity_ned_m_s != 0.0)
