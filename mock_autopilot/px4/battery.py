"""PX4's battery in the PX4 profile: SITL's battery simulator, the battery library's estimate and
the commander's battery failsafe, as PX4 v1.15.2 (upstream 4817c061) has them.

Mixed into :class:`mock_autopilot.px4.vehicle.Px4Vehicle`, run at its 10 Hz tick.

* The pack (``simulation/battery_simulator``, SIM_BAT_ENABLE): armed it loses 1/SIM_BAT_DRAIN of
  its charge per second down to SIM_BAT_MIN_PCT (50 % by default: PX4 SITL's battery never runs
  out on its own), full again when disarmed; volts ``BAT1_N_CELLS * interp(charge, V_EMPTY,
  V_CHARGED)``; no current sensor (-1 A). The mock's own SIM_BAT_PHYS 1 puts a power module on
  instead: the current the vehicle's thrust draws (:mod:`mock_autopilot.energy`, the one copy of
  the energy physics, ArduCopter SITL's quad) integrated against BAT1_CAPACITY (5000 mAh when
  that is unset), the volts the same line less ``I * BAT1_R_INTERNAL`` per cell.
* The estimate (``lib/battery``): volts filtered (1 s), discharged mAh from a valid current,
  state of charge from the volts (corrected by ``R_INTERNAL * I`` or, with no current,
  ``throttle * V_LOAD_DROP``) or, with a capacity, fused with the mAh; warning LOW / CRITICAL /
  EMERGENCY below BAT_LOW_THR / BAT_CRIT_THR / BAT_EMERGEN_THR once the pack has been connected
  2 s; armed the warning only rises.
* The failsafe (``commander/failsafe``): LOW warns ("Failsafe activated"); CRITICAL and EMERGENCY
  take COM_LOW_BAT_ACT's action (0 warn, 1 RTL, 2 Land, 3 RTL then Land at emergency) after
  COM_FAIL_ACT_T s in Hold ("Failsafe activated: entering Hold for 5 seconds"); a mode change
  by the user after that takes over (the action becomes a warning); an RTL is not started when
  the user is landing already. Each warning level also re-runs the health report: "Low battery
  level" (emergency severity) at LOW and at CRITICAL.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot import codec, energy
from mock_autopilot.modes import Severity
from mock_autopilot.px4.commander import _GROUND_HEIGHT_M
from mock_autopilot.px4.modes import NavState

M = mavlink2
NONE, LOW, CRITICAL, EMERGENCY = 0, 1, 2, 3     # battery_status_s::BATTERY_WARNING_*
_CHARGE_STATE = {NONE: M.MAV_BATTERY_CHARGE_STATE_OK, LOW: M.MAV_BATTERY_CHARGE_STATE_LOW,
                 CRITICAL: M.MAV_BATTERY_CHARGE_STATE_CRITICAL, EMERGENCY: M.MAV_BATTERY_CHARGE_STATE_EMERGENCY}
#: SIH's quad (SIH_MASS 1 kg, 4 x SIH_T_MAX 5 N): the normalised thrust setpoint in a hover.
HOVER_THROTTLE = 1.0 * energy.GRAVITY_M_S2 / 20.0
#: The pack a power module measures when BAT1_CAPACITY is unset (mAh).
PHYS_DEFAULT_CAPACITY_MAH = 5000.0
#: Failsafe actions the battery can ask for, and the modes a user may take over from.
_TAKEOVER = ("hold", "rtl", "land", "descend")


def battery_action(warning: int, com_low_bat_act: int) -> str:
    """Failsafe::fromBatteryWarningActParam: the action of a battery warning level."""
    if warning == CRITICAL:
        return {1: "rtl", 2: "land", 3: "rtl"}.get(com_low_bat_act, "warn")
    if warning == EMERGENCY:
        return {1: "rtl", 2: "land", 3: "land"}.get(com_low_bat_act, "warn")
    return "warn" if warning == LOW else "none"


class Px4Battery:
    """The pack, PX4's estimate of it and the battery failsafe (state on the vehicle)."""

    def _bat_init(self) -> None:
        self.bat_charge = 1.0                # the simulated pack's charge (0-1)
        self.bat_voltage_v = 0.0             # raw reading
        self.bat_current_a = -1.0            # raw reading (-1: no current sensor)
        self.bat_v_filt = self.bat_i_filt = self.bat_thr_filt = 0.0
        self.bat_i_avg = float("nan")        # _current_average_filter_a (50 s), for the time left
        self.bat_discharged_mah = 0.0
        self.bat_soc = -1.0                  # state of charge (0-1), -1 before the first estimate
        self.bat_warning = NONE              # battery_status.warning
        self.bat_fs_warning = NONE           # failsafe_flags.battery_warning (armed: only rises)
        self.bat_initialized = False
        self.had_mode_change = False         # set by Commander.change_mode, read by the failsafe
        self._bat_start_us: int | None = None
        self._bat_report_due = False
        self._bat_report_us = -10**12
        self._bat_last_us: int | None = None
        self._bat_fs_reset()

    def _bat_fs_reset(self) -> None:
        """FailsafeBase's battery part: its action, the Hold delay, a user's takeover."""
        self._bat_level = NONE               # the level whose action is active
        self._bat_notify = False             # a new warning to tell the user
        self._bat_delay_us = 0               # _current_delay
        self._bat_start_delay_us = int(self.params["COM_FAIL_ACT_T"] * 1e6)
        self._bat_takeover = False
        self._bat_intended = self.user_intended
        self._bat_fs_last_us = self.now_us

    # ---- pack and estimate --------------------------------------------------------------

    def _bat_throttle(self) -> float:
        """Normalised thrust (SIH hover 0.49), from the thrust the energy model needs now."""
        st = self._state()
        if not self.armed or float(st.position_ned_m[self.index, 2]) >= -_GROUND_HEIGHT_M:
            return 0.0                       # disarmed or on the ground: idle
        thrust = energy.motor_thrust_n(st.accel_ned_m_s2[self.index], st.velocity_ned_m_s[self.index])
        return HOVER_THROTTLE * float(thrust[0]) / energy.HOVER_THRUST_N

    def _bat_tick(self, dt_us: int) -> None:
        """BatterySimulator::Run and Battery::updateBatteryStatus, once per vehicle tick."""
        p = self.params
        if not int(p["SIM_BAT_ENABLE"]):
            return
        dt = dt_us * 1e-6
        cells = max(int(p["BAT1_N_CELLS"]), 1)
        v_empty, v_full = float(p["BAT1_V_EMPTY"]), float(p["BAT1_V_CHARGED"])
        throttle = self._bat_throttle()
        if int(p["SIM_BAT_PHYS"]):
            # a power module: the current the thrust draws, the pack's charge from its mAh
            cap = float(p["BAT1_CAPACITY"]) if p["BAT1_CAPACITY"] > 0 else PHYS_DEFAULT_CAPACITY_MAH
            volts = self.bat_voltage_v if self.bat_voltage_v > 1.0 else cells * v_full
            thrust = throttle / HOVER_THROTTLE * energy.HOVER_THRUST_N
            amps = float(energy.current_a(thrust, volts, self.armed))
            self.bat_charge = max(self.bat_charge - amps * dt / 3.6 / cap, 0.0)
            self.bat_current_a = amps
            self.bat_voltage_v = cells * (v_empty + self.bat_charge * (v_full - v_empty)
                                          - amps * float(p["BAT1_R_INTERNAL"]))
        else:
            if self.armed:
                self.bat_charge -= dt / max(float(p["SIM_BAT_DRAIN"]), 1e-3)
            else:
                self.bat_charge = 1.0
            self.bat_charge = max(self.bat_charge, float(p["SIM_BAT_MIN_PCT"]) / 100.0)
            self.bat_current_a = -1.0
            self.bat_voltage_v = cells * (v_empty + self.bat_charge * (v_full - v_empty))
        self._bat_estimate(dt, throttle)

    def _bat_estimate(self, dt: float, throttle: float) -> None:
        """Battery::updateBatteryStatus: filters, discharged mAh, state of charge, warning."""
        p = self.params
        if self._bat_start_us is None:
            self._bat_start_us = self.now_us
        if not self.bat_initialized:
            self.bat_v_filt, self.bat_i_filt, self.bat_thr_filt = self.bat_voltage_v, self.bat_current_a, throttle
        else:
            # AlphaFilter.setParameters(dt, tau): alpha = dt / (tau + dt); tau 1 s, 0.5 s, 1 s
            self.bat_v_filt += dt / (1.0 + dt) * (self.bat_voltage_v - self.bat_v_filt)
            self.bat_i_filt += dt / (0.5 + dt) * (self.bat_current_a - self.bat_i_filt)
            self.bat_thr_filt += dt / (1.0 + dt) * (throttle - self.bat_thr_filt)
        self.bat_initialized = self.now_us > self._bat_start_us + 2_000_000
        # computeRemainingTime's average: BAT_AVRG_CURRENT until it has a positive value, then
        # the armed currents (a missing sensor's -1 counts as 0)
        if not self.bat_i_avg > 1.2e-7:
            self.bat_i_avg = float(p["BAT_AVRG_CURRENT"])
        if self.armed:
            self.bat_i_avg += dt / (50.0 + dt) * (max(self.bat_current_a, 0.0) - self.bat_i_avg)
        loop_mah = 0.0
        if self.bat_current_a >= 0.0 and self._bat_last_us is not None:
            loop_mah = self.bat_current_a * 1e3 * dt / 3600.0
            self.bat_discharged_mah += loop_mah
        self._bat_last_us = self.now_us if self.bat_current_a >= 0.0 else None
        cells = int(p["BAT1_N_CELLS"])
        soc_v = -1.0
        if cells > 0:
            cell = self.bat_v_filt / cells
            if p["BAT1_R_INTERNAL"] >= 0.0 and self.bat_i_filt > 1.2e-7:
                cell += float(p["BAT1_R_INTERNAL"]) * self.bat_i_filt
            else:
                cell += self.bat_thr_filt * float(p["BAT1_V_LOAD_DROP"])
            v_empty, v_full = float(p["BAT1_V_EMPTY"]), float(p["BAT1_V_CHARGED"])
            soc_v = min(max((cell - v_empty) / max(v_full - v_empty, 1e-6), 0.0), 1.0)
        cap = float(p["BAT1_CAPACITY"])
        if cap > 0.0 and self.bat_initialized:
            w = 3e-2 * (1.0 - soc_v)
            soc = max((1.0 - w) * self.bat_soc + w * soc_v - loop_mah / cap, 0.0)
            self.bat_soc = min(max(1.0 - self.bat_discharged_mah / cap, 0.0), soc)
        else:
            self.bat_soc = soc_v
        if self.bat_initialized:
            s = self.bat_soc
            self.bat_warning = (EMERGENCY if s < p["BAT_EMERGEN_THR"] else CRITICAL if s < p["BAT_CRIT_THR"]
                                else LOW if s < p["BAT_LOW_THR"] else NONE)
        # BatteryChecks: armed, only a rise; disarmed, the pack's warning
        before = self.bat_fs_warning
        self.bat_fs_warning = max(before, self.bat_warning) if self.armed else self.bat_warning
        if self.bat_fs_warning == EMERGENCY != before:
            # Commander::battery_status_check: SITL cannot power itself off
            self.text(Severity.CRITICAL, "System does not support shutdown\t")
        # The health report changes with the class of the warning (none / low / critical and
        # worse); Report::report re-sends it, at most every 2 s, with its legacy text.
        cls = min(self.bat_fs_warning, CRITICAL)
        self._bat_report_due |= cls != min(before, CRITICAL)
        if self._bat_report_due and self.now_us - self._bat_report_us >= 2_000_000:
            self._bat_report_due, self._bat_report_us = False, self.now_us
            if self.bat_fs_warning > NONE:
                self.text(Severity.EMERGENCY, "Low battery level\t")

    # ---- failsafe --------------------------------------------------------------------------

    def _battery_failsafe(self, action: str, actions: tuple[str, ...]) -> tuple[str, str | None]:
        """FailsafeBase::update's battery part on top of the commander's own ``action``: the worse
        of the two (the battery's held for COM_FAIL_ACT_T in Hold first), and the text to send
        (None: the commander's own rule decides)."""
        now = self.now_us
        elapsed = max(now - self._bat_fs_last_us, 0)
        self._bat_fs_last_us = now
        if not self.armed:
            self._bat_fs_reset()
            return action, None
        self._bat_delay_us = max(self._bat_delay_us - elapsed, 0)        # updateDelay
        level = self.bat_fs_warning
        bat = battery_action(level, int(self.params["COM_LOW_BAT_ACT"]))
        if level > self._bat_level:
            # a new caller: its action is added (checkFailsafe)
            self._bat_level = level
            if self.params["COM_FAIL_ACT_T"] > 0.1 and bat != "warn" and self._bat_delay_us == 0:
                self._bat_delay_us = self._bat_start_delay_us
            self._bat_notify = self._bat_notify or bat == "warn"
            if actions.index(bat) >= actions.index("hold"):
                self._bat_takeover = False
        # clearDelayIfNeeded: already in a failsafe worse than Hold, or Hold cannot run
        if actions.index(self.failsafe_action) > actions.index("hold") or not self.can_run(NavState.AUTO_LOITER, False):
            self._bat_delay_us = 0
        user_changed = self.had_mode_change or self.user_intended != self._bat_intended
        self._bat_intended, self.had_mode_change = self.user_intended, False
        if actions.index(bat) <= actions.index(action):
            return action, None                              # the commander's action rules
        selected, delayed = bat, None
        if self._bat_delay_us > 0 and not self._bat_takeover:
            selected, delayed = "hold", bat
        if selected in _TAKEOVER and (self._bat_takeover or (user_changed and self.failsafe_action == selected)):
            selected, delayed, self._bat_takeover = "warn", None, True
        if selected != "warn":
            selected = self._fallback_chain(selected)
        if self.user_intended == NavState.AUTO_LAND and "rtl" in (selected, delayed) and self.can_run(NavState.AUTO_LAND, False):
            selected, delayed = "warn", None                 # already landing: no RTL
        # updateStartDelay: the delay shrinks while it runs and grows back a quarter as fast
        full = int(self.params["COM_FAIL_ACT_T"] * 1e6)
        if delayed is not None:
            self._bat_start_delay_us = max(self._bat_start_delay_us - elapsed, 0)
        else:
            self._bat_start_delay_us = min(self._bat_start_delay_us + elapsed // 4, full)
        note = None
        if actions.index(selected) > actions.index(self.failsafe_action) or (selected != "none" and self._bat_notify):
            if delayed is not None:
                note = f"Failsafe activated: entering Hold for {(self._bat_delay_us + 500_000) // 1_000_000} seconds\t"
            else:
                note = "Failsafe activated\t"
        self._bat_notify = False
        return selected, note

    # ---- reports ---------------------------------------------------------------------------

    def battery_reading(self) -> tuple[float, float, int]:
        """(volts, amps, remaining %) as MavlinkStreamSysStatus fills SYS_STATUS (filtered; -1 %
        while there is no estimate; the remaining rounded up)."""
        if not int(self.params["SIM_BAT_ENABLE"]) or self._bat_start_us is None:
            return float(codec.UINT16_MAX) / 1000.0, -0.01, -1
        return self.bat_v_filt, self.bat_i_filt, int(math.ceil(self.bat_soc * 100.0))

    def sys_status_msg(self, p: codec.Packer, present: int, enabled: int, health: int) -> bytes:
        """SYS_STATUS (PX4's current_battery is the filtered current in cA, -100 without a sensor)."""
        volts, amps, rem = self.battery_reading()
        return p.fields(M.MAVLink_sys_status_message, present, enabled, health, 150,
                        int(min(max(volts * 1000.0, 0), codec.UINT16_MAX)), int(max(min(amps * 100.0, 32767), -32768)),
                        max(min(rem, 100), -1), 0, 0, 0, 0, 0, 0, 0, 0, 0)

    def battery_status_msg(self, p: codec.Packer) -> bytes | None:
        """BATTERY_STATUS as MavlinkStreamBatteryStatus (the pack's volts in the first cell slot,
        no energy, time remaining only with a capacity)."""
        if not int(self.params["SIM_BAT_ENABLE"]) or self._bat_start_us is None:
            return None
        volts = [int(min(self.bat_v_filt * 1000.0, codec.UINT16_MAX - 1))] + [codec.UINT16_MAX] * 9
        remaining = 0
        cap = float(self.params["BAT1_CAPACITY"])
        if cap > 0.0:
            remaining = max(int(self.bat_soc * cap / max(self.bat_i_avg * 1e3, 1.2e-7) * 3600.0), 1)
        return p.fields(M.MAVLink_battery_status_message, 0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO,
                        32767, volts, int(max(min(self.bat_i_filt * 100.0, 32767), -32768)),
                        int(self.bat_discharged_mah), -1, int(round(self.bat_soc * 100.0)), remaining,
                        _CHARGE_STATE[self.bat_warning], [0] * 4, 0, 0)
