"""The ArduPilot profile's battery, battery failsafe and wind, as a GCS sees them over MAVLink."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from mock_autopilot import MockFleet

from .conftest import Gcs, airborne


def _set(gcs: Gcs, name: str, value: float) -> float:
    gcs.send(m.MAVLink_param_set_message(gcs.target, 1, name.encode(), float(value), m.MAV_PARAM_TYPE_REAL32))
    got = gcs.step(0.1)
    echo = [x for x in got if x.get_type() == "PARAM_VALUE" and x.param_id == name]
    assert echo, f"no PARAM_VALUE for {name}"
    return echo[-1].param_value


def _amps(gcs: Gcs, seconds: float, v=(0.0, 0.0, 0.0)) -> float:
    """Mean BATTERY_STATUS current (A) over the second half of ``seconds`` holding velocity ``v``."""
    gcs.step(seconds / 2, each=lambda: gcs.velocity(*v))
    got = gcs.step(seconds / 2, each=lambda: gcs.velocity(*v))
    amps = [x.current_battery / 100.0 for x in got if x.get_type() == "BATTERY_STATUS"]
    assert amps
    return float(np.mean(amps))


@pytest.fixture
def flying(gcs):
    gcs.set_interval(147, 5)   # BATTERY_STATUS
    gcs.set_interval(1, 5)     # SYS_STATUS
    gcs.set_interval(33, 10)
    airborne(gcs)
    return gcs


def test_disarmed_draws_nothing_and_reports_a_full_pack(gcs):
    gcs.set_interval(147, 5)
    gcs.set_interval(1, 5)
    gcs.step(3.0)
    b, s = gcs.last("BATTERY_STATUS"), gcs.last("SYS_STATUS")
    assert b.current_battery == 0 and b.current_consumed == 0 and b.voltages[0] == 12600
    assert s.battery_remaining == 100 and s.voltage_battery == 12600


def test_current_follows_the_flight_hover_cruise_and_climb(flying):
    hover = _amps(flying, 10)
    cruise5 = _amps(flying, 16, (5, 0, 0))
    cruise10 = _amps(flying, 20, (10, 0, 0))
    _amps(flying, 8)
    climb = _amps(flying, 4, (0, 0, -2.5))
    # SITL's quad: 354 W of hover over 12.6 V; drag's tilt and the climb's drag cost more
    assert hover == pytest.approx(28.1, abs=0.3)
    assert hover < cruise5 < cruise10 and cruise10 > 1.05 * hover   # SITL: 28.11, 28.33, 30.32
    assert climb > hover * 1.04


def test_consumed_mah_and_remaining_follow_the_current(flying):
    before = flying.last("BATTERY_STATUS").current_consumed
    flying.step(60.0)
    b, s = flying.last("BATTERY_STATUS"), flying.last("SYS_STATUS")
    used = b.current_consumed - before
    assert used == pytest.approx(28.1 * 60 / 3.6, rel=0.03)            # mAh = A s / 3.6
    assert s.battery_remaining == int(100 * (3300 - b.current_consumed) / 3300)
    assert b.energy_consumed == pytest.approx(b.current_consumed / 1000 * 12.6 * 36, rel=0.02)   # hJ


def test_low_mah_failsafe_says_so_and_returns_then_critical_lands(flying):
    _set(flying, "BATT_CAPACITY", 1000)
    _set(flying, "BATT_LOW_MAH", 500)
    _set(flying, "BATT_FS_LOW_ACT", 2)
    _set(flying, "BATT_CRT_MAH", 300)
    _set(flying, "BATT_FS_CRT_ACT", 1)
    got = flying.step(60.0)
    texts = flying.texts(got)
    low = [t for t in texts if t.startswith("Battery 1 is low")]
    assert low and low[0].startswith("Battery 1 is low 12.60V used ") and low[0].endswith(" mAh")
    assert texts[texts.index(low[0]) + 1] == "Battery Failsafe"
    assert flying.last("HEARTBEAT").custom_mode == 6 or any(
        x.get_type() == "HEARTBEAT" and x.custom_mode == 6 for x in got)
    got = flying.step(30.0)
    texts = flying.texts(got)
    assert any(t.startswith("Battery 1 is critical 12.60V used ") for t in texts)
    assert any(x.get_type() == "HEARTBEAT" and x.custom_mode == 9 for x in got)   # LAND ranks above RTL


def test_a_battery_reset_is_a_fresh_pack_to_the_monitor_and_its_failsafe_can_fire_again(flying):
    """MAV_CMD_BATTERY_RESET as ArduPilot answers it (AP_BattMonitor::reset_remaining_mask): the
    relief's battery swap (bridge/sitl/vehicle/mission.py). The mock had no such command before."""
    _set(flying, "BATT_CAPACITY", 1000)
    _set(flying, "BATT_LOW_MAH", 500)
    flying.step(70.0)   # ~550 mAh at the hover's 28 A: below the low mark, said once
    assert flying.last("SYS_STATUS").battery_remaining < 50
    assert flying.command(m.MAV_CMD_BATTERY_RESET, 1, 100).result == m.MAV_RESULT_ACCEPTED
    flying.step(0.5)
    b, s = flying.last("BATTERY_STATUS"), flying.last("SYS_STATUS")
    assert b.current_consumed <= 5 and b.energy_consumed <= 3 and s.battery_remaining >= 99
    assert flying.command(m.MAV_CMD_BATTERY_RESET, 1, 52).result == m.MAV_RESULT_ACCEPTED   # 480 mAh used
    got = flying.step(0.5)
    assert flying.last("BATTERY_STATUS").current_consumed == pytest.approx(485, abs=5)
    got += flying.step(4.0)   # ~31 mAh more: below the low mark again, and said again
    assert [t for t in flying.texts(got) if t.startswith("Battery 1 is low")]


def test_no_failsafe_action_by_default_even_when_the_pack_is_empty(flying):
    _set(flying, "BATT_CAPACITY", 200)
    got = flying.step(40.0)
    assert not [t for t in flying.texts(got) if "Battery" in t]
    assert flying.last("HEARTBEAT").custom_mode == 4
    assert flying.last("SYS_STATUS").battery_remaining == 0


def test_a_low_voltage_needs_its_timer_and_a_landed_copter_disarms(gcs):
    gcs.set_interval(147, 5)
    _set(gcs, "SIM_BATT_VOLTAGE", 10.4)          # below BATT_LOW_VOLT 10.5
    _set(gcs, "BATT_FS_LOW_ACT", 2)
    _set(gcs, "DISARM_DELAY", 0)                 # stay armed on the ground past the timer
    gcs.step(2.5)
    assert gcs.command(176, 1, 4).result == 0
    assert gcs.command(400, 1).result == 0
    got = gcs.step(9.0)
    assert not [t for t in gcs.texts(got) if "Battery" in t]          # BATT_LOW_TIMER 10 s
    got = gcs.step(3.0)
    texts = gcs.texts(got)
    assert any(t.startswith("Battery 1 is low 10.40V") for t in texts)
    assert "Battery Failsafe - Disarming" in texts
    assert not gcs.last("HEARTBEAT").base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED


def test_battery_and_wind_params_are_settable_and_listed():
    with MockFleet(1, base_port=0, lockstep=True) as fleet:
        fleet.start()
        g = Gcs(fleet)
        assert _set(g, "BATT_LOW_VOLT", 11.2) == pytest.approx(11.2)
        assert _set(g, "BATT_FS_LOW_ACT", 3.4) == 3            # an AP_Int8 rounds
        assert _set(g, "SIM_WIND_SPD", 6.5) == pytest.approx(6.5)
        assert _set(g, "SIM_WIND_DIR", 270) == 270
        g.send(m.MAVLink_param_request_read_message(1, 1, b"SIM_BATT_CAP_AH", -1))
        got = g.step(0.1)
        assert [x.param_value for x in got if x.get_type() == "PARAM_VALUE"] == [0.0]
        g.close()


def test_a_voltage_curve_with_a_capacity_sags_under_load():
    with MockFleet(1, base_port=0, lockstep=True) as fleet:
        fleet.start()
        g = Gcs(fleet)
        _set(g, "SIM_BATT_CAP_AH", 0.5)
        g.set_interval(147, 5)
        g.set_interval(32, 10)
        airborne(g)
        full = g.last("BATTERY_STATUS").voltages[0] / 1000
        g.step(40.0)
        later = g.last("BATTERY_STATUS").voltages[0] / 1000
        # SIM_Battery: the SoC table less I*R; 0.5 Ah at 28 A is half gone in ~35 s
        assert full < 12.6 - 28 * 0.01 + 0.05 and later < full - 0.6
        g.close()


def test_wind_makes_flown_differ_from_commanded_and_costs_energy_into_it(flying):
    still = _amps(flying, 16, (5, 0, 0))
    _set(flying, "SIM_WIND_T", 1)
    _set(flying, "SIM_WIND_DIR", 0)           # from the north
    _set(flying, "SIM_WIND_SPD", 8)
    # a gust front: the copter is first carried south, then its velocity loop takes it back
    got = flying.step(1.5, each=lambda: flying.velocity(5, 0, 0))
    vx = [x.vx / 100 for x in got if x.get_type() == "GLOBAL_POSITION_INT"]
    assert min(vx) < 4.0
    headwind = _amps(flying, 16, (2, 0, 0))
    flown = flying.last("GLOBAL_POSITION_INT").vx / 100
    assert flown == pytest.approx(2.0, abs=0.1) and headwind > 1.05 * still
    tailwind = _amps(flying, 20, (-2, 0, 0))
    assert tailwind < headwind
    # 5 m/s into 8 m/s needs 13 m/s of air: past the 30 deg ceiling (10.3 m/s airspeed)
    _amps(flying, 20, (5, 0, 0))
    assert flying.last("GLOBAL_POSITION_INT").vx / 100 == pytest.approx(10.3 - 8.0, abs=0.3)


def test_no_wind_draws_nothing_from_the_random_stream(flying):
    v = flying.fleet.vehicles[0]
    state = v.rng.bit_generator.state
    flying.step(5.0)
    assert v.rng.bit_generator.state == state
    assert not np.any(flying.fleet.target.disturbance_m_s2)
    assert math.isfinite(v.batt_current_a)


def test_the_pure_model_spends_what_the_mock_spends_on_a_flight(flying):
    """bridge/models/energy.py from the flown velocities (10 Hz) against the mock's own BATTERY_STATUS."""
    from bridge.models import energy as pure

    start = flying.last("BATTERY_STATUS").current_consumed
    vel, dt = [], 0.1
    for v in [(0, 0, 0)] * 50 + [(5, 0, 0)] * 150 + [(10, 3, 0)] * 200 + [(0, 0, -2)] * 40 + [(0, 0, 0)] * 60:
        got = flying.step(dt, each=lambda v=v: flying.velocity(*v))
        g = [x for x in got if x.get_type() == "GLOBAL_POSITION_INT"]
        vel.append((g[-1].vx / 100, g[-1].vy / 100, g[-1].vz / 100))
    vel = np.array(vel)
    accel = np.gradient(vel, dt, axis=0)
    used = float(np.sum(pure.discharge_mah(pure.current_from_motion_a(vel, accel), dt)))
    mock = flying.last("BATTERY_STATUS").current_consumed - start
    assert used == pytest.approx(mock, rel=0.02)
    steady = pure.current_from_speed_a(np.array([0.0, 5.0, 10.0]), np.array([0.0, 0.0, 0.0]))
    assert steady[0] == pytest.approx(28.1, abs=0.1) and steady[0] < steady[1] < steady[2]
    assert pure.remaining_pct(np.array([0.0, 1650.0, 4000.0]), 3300).tolist() == [100.0, 50.0, 0.0]
    assert pure.endurance_s(3300, steady[0]) == pytest.approx(3300 * 3.6 / 28.1, rel=0.01)


def test_no_battery_status_without_a_battery_monitor_as_arducopter():
    """GCS_MAVLINK::send_battery_status sends nothing for BATT_MONITOR 0, and a type set after boot
    waits for a reboot; SYS_STATUS still goes out."""
    for boot_value, later in ((0, 4), (4, 0)):
        f = MockFleet(1, base_port=0, lockstep=True, param_overrides={"BATT_MONITOR": boot_value})
        f.start()
        g = Gcs(f)
        try:
            g.set_interval(147, 5)
            g.set_interval(1, 5)
            got = [x.get_type() for x in g.step(2.0)]
            assert ("BATTERY_STATUS" in got) == (boot_value != 0) and "SYS_STATUS" in got
            assert _set(g, "BATT_MONITOR", later) == later
            got = [x.get_type() for x in g.step(2.0)]
            assert "BATTERY_STATUS" not in got and "SYS_STATUS" in got
        finally:
            g.close()
            f.close()
