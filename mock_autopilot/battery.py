"""The battery: SITL's simulated pack (SIM_Battery) read by AP_BattMonitor, and Copter's battery failsafe.

Mixed into :class:`mock_autopilot.vehicle.Vehicle`; run at the vehicle's 10 Hz tick, the rate of
``Copter::update_batt_compass``.

* Current follows what the vehicle does (:mod:`mock_autopilot.energy`: the thrust that gives its
  acceleration against gravity and the drag of its airspeed, wind included), 0 A disarmed.
* Voltage: SIM_BATT_VOLTAGE held (SIM_BATT_CAP_AH 0, the SITL quad's unlimited pack), or the
  SIM_Battery state-of-charge curve less I*R with a capacity, through SIM_Battery's 10 Hz filter.
* AP_BattMonitor: consumed mAh and Wh integrated from the readings; remaining % of BATT_CAPACITY.
* Failsafe (AP_BattMonitor::check_failsafes, armed only): low on BATT_LOW_VOLT (for BATT_LOW_TIMER
  s) or BATT_LOW_MAH left, critical on BATT_CRT_VOLT (timer) or BATT_CRT_MAH; each level once,
  "Battery 1 is low 12.60V used 2805 mAh" (WARNING), then Copter::handle_battery_failsafe: landed
  it disarms ("Battery Failsafe - Disarming"), else "Battery Failsafe" and BATT_FS_LOW_ACT /
  BATT_FS_CRT_ACT (1 Land, 2 RTL, 3 SmartRTL or RTL, 4 SmartRTL or Land, 5 Terminate, 6 DO_LAND_START
  or RTL, 7 Brake or Land) if no action of higher priority was taken already.
"""

from __future__ import annotations

import math

import numpy as np

from mock_autopilot import energy
from mock_autopilot.modes import CopterMode, RtlPhase, Severity

#: Copter::_failsafe_priorities: TERMINATE, LAND, RTL, SMARTRTL_LAND, SMARTRTL, NONE; other
#: actions rank after the list (index of its -1 sentinel).
_PRIORITY = {5: 0, 1: 1, 2: 2, 4: 3, 3: 4, 0: 5}
_NOT_LISTED = 6
#: BATT_FS_*_ACT -> the action names of Failsafes._failsafe_action (6: no DO_LAND_START here: RTL).
_ACTION = {1: "LAND", 2: "RTL", 3: "SMARTRTL", 4: "SMARTRTL_LAND", 6: "RTL", 7: "BRAKE_LAND"}
#: FS_OPTIONS bit: continue landing (Copter::FailsafeOption::CONTINUE_IF_LANDING).
_CONTINUE_IF_LANDING = 1 << 3
NONE, LOW, CRITICAL = 0, 1, 2


class BatteryMonitor:
    """SITL battery, AP_BattMonitor readings and the battery failsafe."""

    def _battery_init(self) -> None:
        self.consumed_mah = 0.0
        self.consumed_wh = 0.0
        self.batt_current_a = 0.0
        self.batt_set_voltage_v = float("nan")   # SIM_BATT_VOLTAGE last applied (Frame::current_and_voltage)
        self.batt_voltage_v = energy.MAX_VOLTAGE_V
        self.batt_remaining_ah = 0.0
        self.batt_failsafe = NONE
        self._batt_priority = 127
        self._batt_low_since_us: int | None = None
        self._batt_crit_since_us: int | None = None

    def _sim_pack(self) -> tuple[float, float]:
        """(capacity Ah, set voltage V); a new SIM_BATT_VOLTAGE re-initialises the pack (init_voltage)."""
        cap = max(float(self.params["SIM_BATT_CAP_AH"]), 0.0)
        volts = float(self.params["SIM_BATT_VOLTAGE"])
        if volts != self.batt_set_voltage_v:
            self.batt_set_voltage_v = volts
            self.batt_voltage_v = volts
            cell = volts / energy.MAX_VOLTAGE_V * energy._SOC_VOLT_PER_CELL[0]
            soc = float(np.interp(cell, energy._SOC_VOLT_PER_CELL[::-1], energy._SOC_PCT[::-1]))
            self.batt_remaining_ah = cap * soc * 0.01
        return cap, volts

    def _battery_tick(self, dt_us: int) -> None:
        """One 10 Hz battery read: the pack, the monitor's integrals, the failsafe."""
        dt = dt_us * 1e-6
        cap, volts = self._sim_pack()
        if not self.armed and cap <= 0.0 and self.batt_voltage_v == volts:
            self.batt_current_a = 0.0  # disarmed on an unlimited pack at rest: nothing changes (fast path)
            return
        thrust = 0.0
        if self.armed and not self.land_complete:
            air = self._vel() - self.wind_ned_m_s()
            thrust = float(energy.motor_thrust_n(self._state().accel_ned_m_s2[self.index], air)[0])
        amps = float(energy.current_a(thrust, self.batt_voltage_v, self.armed))
        if self.armed and self.land_complete:
            amps = energy.ARMED_IDLE_A
        self.batt_remaining_ah = max(self.batt_remaining_ah - amps * dt / 3600.0, 0.0)
        target = float(energy.pack_voltage_v(self.batt_remaining_ah, cap, amps, volts))
        # SIM_Battery's 10 Hz low-pass (LowPassFilterFloat{10}) at this read's dt
        alpha = dt / (dt + 1.0 / (2.0 * math.pi * 10.0))
        self.batt_voltage_v += alpha * (target - self.batt_voltage_v)
        self.batt_current_a = amps
        self.consumed_mah += amps * dt / 3.6
        self.consumed_wh += amps * self.batt_voltage_v * dt / 3600.0
        if self.armed:
            self._battery_failsafe()

    def reset_battery(self, mask: float, percentage: float) -> bool:
        """MAV_CMD_BATTERY_RESET (GCS_MAVLINK::handle_command_battery_reset): the monitor's consumed
        mAh set from ``percentage`` of BATT_CAPACITY left (AP_BattMonitor_Backend::reset_remaining;
        NaN as constrain_float gives it, 50 %), its Wh estimated at the present voltage, the failsafe
        state re-evaluated (none left: the failsafe may trigger again). The simulated pack
        (SIM_Battery) is not touched, as in SITL. Battery 1 is the only one: other bits are ignored."""
        bits = int(mask) if math.isfinite(mask) else 0
        if bits & 1:
            pct = 50.0 if math.isnan(percentage) else min(max(float(percentage), 0.0), 100.0)
            self.consumed_mah = (100.0 - pct) * 0.01 * float(self.params["BATT_CAPACITY"])
            self.consumed_wh = self.consumed_mah * 0.001 * self.batt_voltage_v
            self._batt_low_since_us = self._batt_crit_since_us = None
            self.batt_failsafe = self._battery_level()
            if self.batt_failsafe == NONE:
                self._batt_priority = 127
        return True

    def battery_reading(self) -> tuple[float, float, int]:
        """(volts, amps, remaining %) as SYS_STATUS reports them (-1 % without a capacity)."""
        cap = float(self.params["BATT_CAPACITY"])
        if cap <= 10:
            return self.batt_voltage_v, self.batt_current_a, -1
        rem = int(min(max(100.0 * (cap - self.consumed_mah) / cap, 0.0), 255.0))
        return self.batt_voltage_v, self.batt_current_a, rem

    def _battery_level(self) -> int:
        """AP_BattMonitor_Backend::update_failsafes (critical before low; voltages after their timer)."""
        p = self.params
        volts, left = self.batt_voltage_v, float(p["BATT_CAPACITY"]) - self.consumed_mah
        timer_us = float(p["BATT_LOW_TIMER"]) * 1e6

        def timed(limit: float, since: int | None) -> tuple[bool, int | None]:
            if not (volts > 0 and limit > 0 and volts < limit):
                return False, None
            if since is None:
                return False, self.now_us
            return timer_us > 0 and self.now_us - since > timer_us, since

        crit_v, self._batt_crit_since_us = timed(float(p["BATT_CRT_VOLT"]), self._batt_crit_since_us)
        if crit_v or (p["BATT_CRT_MAH"] > 0 and left < p["BATT_CRT_MAH"]):
            return CRITICAL
        low_v, self._batt_low_since_us = timed(float(p["BATT_LOW_VOLT"]), self._batt_low_since_us)
        if low_v or (p["BATT_LOW_MAH"] > 0 and left < p["BATT_LOW_MAH"]):
            return LOW
        return NONE

    def _battery_failsafe(self) -> None:
        level = self._battery_level()
        if level <= self.batt_failsafe:
            return
        self.batt_failsafe = level
        action = int(self.params["BATT_FS_CRT_ACT" if level == CRITICAL else "BATT_FS_LOW_ACT"])
        self.text(Severity.WARNING, f"Battery 1 is {'critical' if level == CRITICAL else 'low'} "
                                    f"{self.batt_voltage_v:.2f}V used {self.consumed_mah:.0f} mAh")
        priority = _PRIORITY.get(action, _NOT_LISTED)
        if priority > self._batt_priority:
            return
        self._batt_priority = priority
        self._battery_failsafe_action(action)

    def _battery_failsafe_action(self, action: int) -> None:
        """Copter::handle_battery_failsafe and do_failsafe_action."""
        landing = self.mode == CopterMode.LAND or (self.mode == CopterMode.RTL and self.rtl_phase == RtlPhase.LAND)
        if self.land_complete:
            self.disarm(force=True)
            self.text(Severity.WARNING, "Battery Failsafe - Disarming")
            return
        if landing and int(self.params["FS_OPTIONS"]) & _CONTINUE_IF_LANDING and action != 0:
            self.text(Severity.WARNING, "Battery Failsafe - Continuing Landing")
            action = 1
        else:
            self.text(Severity.WARNING, "Battery Failsafe")
        if action == 5:
            self.disarm(force=True)
        elif action in _ACTION:
            # set_mode_RTL_or_land_with_pause and the like: LAND when the first choice is refused
            if not self._failsafe_action(_ACTION[action]) and action != 1:
                self.set_mode(CopterMode.LAND)
