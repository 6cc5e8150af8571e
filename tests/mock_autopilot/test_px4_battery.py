"""The PX4 profile's battery: PX4 SITL's battery simulator and estimate, a power module from the
energy model (SIM_BAT_PHYS), and the commander's battery failsafe (mock_autopilot/px4/battery.py
says where in PX4 v1.15.2 each part comes from)."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from mock_autopilot import MockFleet, energy
from mock_autopilot.px4.battery import battery_action
from tests.mock_autopilot.px4_gcs import Px4Gcs

pytestmark = pytest.mark.e2e
AUTO, OFFBOARD = 4, 6
LOITER, RTL, LAND = 3, 5, 6


@pytest.fixture
def flying():
    fleets = []

    def make(**params) -> Px4Gcs:
        f = MockFleet(1, base_port=0, lockstep=True, firmware="px4", boot="fast", param_overrides=params)
        f.start()
        fleets.append(f)
        g = Px4Gcs(f)
        g.step(0.1)
        g.airborne(alt_m=5.0)
        return g
    yield make
    for f in fleets:
        f.close()


def fly_until(g: Px4Gcs, done, limit_s: float = 90.0) -> None:
    t0 = g.fleet.sim_time_s
    while not done():
        g.step(0.5)
        assert g.fleet.sim_time_s - t0 < limit_s


def test_sitl_battery_simulator_drains_to_its_floor_and_refills_on_disarm(flying):
    g = flying()
    g.step(70.0)                     # > SIM_BAT_DRAIN * (1 - SIM_BAT_MIN_PCT): at its 50 % floor
    s, b = g.last("SYS_STATUS"), g.last("BATTERY_STATUS")
    assert s.voltage_battery == 15300                     # 4 cells at 3.6 + 0.5 * (4.05 - 3.6) V
    assert s.current_battery == -100 and b.current_battery == -100   # no current sensor: -1 A
    # no capacity: the charge from the volts, corrected by hover throttle 0.49 * 0.1 V per cell
    assert s.battery_remaining == 61 and b.current_consumed == 0
    assert b.charge_state == m.MAV_BATTERY_CHARGE_STATE_OK           # never below BAT_LOW_THR
    assert not any("battery" in t.lower() for t in g.texts())
    assert g.command(21).result == 0
    fly_until(g, lambda: not g.fleet.vehicles[0].armed)
    g.step(6.0)
    assert g.last("SYS_STATUS").battery_remaining == 100             # disarmed: full (volts filtered 1 s)


def test_power_module_current_follows_the_energy_model_and_counts_mah(flying):
    g = flying(SIM_BAT_PHYS=1, BAT1_CAPACITY=5000)
    g.step(5.0)
    s = g.last("SYS_STATUS")
    volts = s.voltage_battery / 1000.0
    hover_a = float(energy.current_a(energy.HOVER_THRUST_N, volts))
    assert s.current_battery / 100.0 == pytest.approx(hover_a, rel=0.03)     # ~22 A at 16.2 V
    mah0 = g.last("BATTERY_STATUS").current_consumed
    g.streaming = (0.0, 0.0, 0.0)
    g.step(1.5)
    g.set_mode(OFFBOARD)
    g.streaming = (10.0, 0.0, 0.0)
    g.step(8.0)
    cruise = g.last("SYS_STATUS").current_battery / 100.0
    assert cruise > hover_a * 1.05                                   # drag costs thrust
    g.step(4.0)
    b = g.last("BATTERY_STATUS")
    assert b.current_consumed - mah0 == pytest.approx(hover_a * 14.0 / 3.6, rel=0.25)
    assert 0 < b.time_remaining and b.battery_remaining < 100


def test_critical_battery_holds_5_s_then_lands_as_sitl_configures_it(flying):
    g = flying(SIM_BAT_PHYS=1, BAT1_CAPACITY=150)        # ~25 s of hover
    fly_until(g, lambda: "Failsafe activated: entering Hold for 5 seconds\t" in g.texts())
    texts = g.texts()
    i = texts.index("Low battery level\t")
    assert texts[i + 1] == "Failsafe activated\t"                    # LOW: a warning, no action
    assert "Low battery level\t" in texts[i + 2:]                   # CRITICAL re-reports
    g.step(1.0)
    assert g.mode() == (AUTO, LOITER)                                # the Hold delay (COM_FAIL_ACT_T)
    g.step(2.0)                                                      # (BATTERY_STATUS is 0.5 Hz)
    assert g.last("BATTERY_STATUS").charge_state >= m.MAV_BATTERY_CHARGE_STATE_CRITICAL
    assert g.mode() == (AUTO, LOITER)
    g.step(3.0)
    assert g.mode() == (AUTO, LAND)                                  # COM_LOW_BAT_ACT 2 (SITL's rcS)
    fly_until(g, lambda: not g.fleet.vehicles[0].armed)
    assert "Disarmed by landing\t" in g.texts()


def test_return_at_critical_user_takeover_until_emergency_lands_and_warning_only(flying):
    g = flying(SIM_BAT_PHYS=1, BAT1_CAPACITY=150, COM_LOW_BAT_ACT=3, COM_FAIL_ACT_T=0,
               BAT_LOW_THR=0.3, BAT_CRIT_THR=0.25, BAT_EMERGEN_THR=0.03)
    fly_until(g, lambda: g.mode() == (AUTO, RTL))
    assert "Failsafe activated: entering Hold" not in "".join(g.texts())       # no delay at 0 s
    assert g.set_mode(AUTO, LOITER).result == 0                     # the user takes over
    g.step(2.0)
    assert g.mode() == (AUTO, LOITER) and g.fleet.vehicles[0].armed
    fly_until(g, lambda: g.last("BATTERY_STATUS").charge_state == m.MAV_BATTERY_CHARGE_STATE_EMERGENCY)
    g.step(1.0)
    assert g.mode() == (AUTO, LAND)             # a new, worse level ends the takeover: land there
    g2 = flying(SIM_BAT_PHYS=1, BAT1_CAPACITY=150, COM_LOW_BAT_ACT=0)
    g2.step(40.0)                                                    # past EMERGENCY: warnings only
    assert g2.mode() == (AUTO, LOITER) and g2.fleet.vehicles[0].armed
    assert g2.last("BATTERY_STATUS").charge_state == m.MAV_BATTERY_CHARGE_STATE_EMERGENCY
    assert g2.texts().count("Failsafe activated\t") == 3             # low, critical, emergency


def test_battery_action_table_is_px4s():
    assert [battery_action(w, 2) for w in range(4)] == ["none", "warn", "land", "land"]
    assert [battery_action(w, 3) for w in range(4)] == ["none", "warn", "rtl", "land"]
    assert [battery_action(w, 0) for w in range(4)] == ["none", "warn", "warn", "warn"]
