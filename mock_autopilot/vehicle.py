"""One simulated ArduCopter around one vehicle state.

:class:`Vehicle` holds the state (mode, arming, boot, GUIDED memory, failsafe flags, timers)
and the identity and output helpers; the behaviour is split along ArduCopter's own lines,
one mixin per module, all working on that state:

* :mod:`mock_autopilot.boot` (``BootSequence``): power-up and the boot profile's events;
* :mod:`mock_autopilot.telemetry` (``Telemetry``): message builders and streams;
* :mod:`mock_autopilot.gcs` (``GcsLink``): received messages and commands;
* :mod:`mock_autopilot.arming` (``Arming``): pre-arm checks, arm, disarm;
* :mod:`mock_autopilot.failsafe` (``Failsafes``): GCS failsafe and fence;
* :mod:`mock_autopilot.battery` (``BatteryMonitor``): SITL's pack, AP_BattMonitor, battery failsafe;
* :mod:`mock_autopilot.wind` (``WindModel``): SITL's SIM_WIND_* wind on the dynamics;
* :mod:`mock_autopilot.flightmodes` (``FlightModes``): mode changes, GUIDED, LAND, RTL and
  the dynamics target.

Messages, commands and builders are dispatched through :mod:`mock_autopilot.dispatch`, keyed
by pymavlink's ``MAVLINK_MSG_ID_*`` / ``MAV_CMD_*``.

Transport-free: the fleet hands decoded messages in (``handle``) with the channel they came
on, calls ``tick`` at the logic rate and ``send_due_streams`` when streams are due, and owns
the vectorised dynamics state; a vehicle only reads its row and writes its target row.
All times are simulated microseconds (``now_us``).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot import boot as boot_profiles
from mock_autopilot import codec, geodesy
from mock_autopilot import dynamics as dyn
from mock_autopilot.arming import Arming
from mock_autopilot.auto import ModeAuto
from mock_autopilot.battery import BatteryMonitor
from mock_autopilot.boot import BootSequence
from mock_autopilot.channel import Channel
from mock_autopilot.failsafe import Failsafes
from mock_autopilot.flightmodes import FlightModes, Guided
from mock_autopilot.gcs import GcsLink
from mock_autopilot.mission import MissionProtocol
from mock_autopilot.modes import AUTOPILOT_MODES, CopterMode, MavState, RtlPhase
from mock_autopilot.params import ParamStore
from mock_autopilot.rc import ModeSwitch, RcInput
from mock_autopilot.service import ServiceCommands
from mock_autopilot.signing import Signing
from mock_autopilot.telemetry import Telemetry
from mock_autopilot.wind import WindModel

M = mavlink2


class Vehicle(BootSequence, Telemetry, GcsLink, MissionProtocol, ServiceCommands, Arming, Failsafes,
              BatteryMonitor, WindModel, ModeAuto, FlightModes):
    """The autopilot logic of instance ``index`` (dynamics row ``index`` of the fleet)."""

    def __init__(self, index: int, params: ParamStore, origin: geodesy.GeoOrigin,
                 channels: list[Channel], state_ref: Callable[[], dyn.DynamicsState],
                 target: dyn.Target, epoch_unix_us: int,
                 boot: boot_profiles.BootProfile = boot_profiles.FAST,
                 signing: Signing | None = None) -> None:
        self.index = index
        self.signing = signing if signing is not None else Signing()
        self.params = params
        #: the battery monitor's type allocated at boot (AP_BattMonitor::init): BATT_MONITOR then
        self.battery_monitor = int(params.get("BATT_MONITOR", 0))
        self.origin = origin
        self.channels = channels
        self._state = state_ref
        self.target = target
        self.epoch_unix_us = epoch_unix_us
        self.rng = np.random.default_rng(np.random.SeedSequence(
            [int(params["SIM_SEED"]) & 0xFFFFFFFF, index]))
        self.mode = CopterMode.STABILIZE
        self.armed = False
        self.land_complete = True
        self.now_us = 0
        self.boot = boot
        #: Simulated time the vehicle powered up: SITL boots when SERIAL0 gets its first
        #: client (ardupilot profile), the fast profile at fleet time 0.
        self.boot_us: int | None = None if boot.wait_for_serial0 else 0
        self.booted = False         # "ArduPilot Ready" (SIM_BOOT_TIME)
        self.gps_ok = False         # GPS fix: GLOBAL_POSITION_INT has a position
        self.origin_set = False     # EKF origin (GPS_GLOBAL_ORIGIN) and home
        self.ekf_ok = False         # EKF uses GPS: LOCAL_POSITION_NED, position modes arm
        self.home_set = False
        self.home_locked = False    # DO_SET_HOME locks it: arming does not move it (AP_AHRS::lock_home)
        self._boot_done: set[int] = set()   # boot texts already sent (by index)
        self._boot_complete = False          # all of boot is done: the tick skips it
        self.rc = RcInput()
        self.mode_switch = ModeSwitch()
        if not boot.read_mode_switch_at_ready:
            # Fast boot: the switch counts as read at power-up, before any client could
            # have set a mode, so it changes the mode only when someone moves it.
            self.mode_switch.settle(self._mode_switch_position())
        self.prearm_shown_us = 0            # AP_Arming::last_prearm_display_ms (uptime)
        self.prearm_report_now = False      # AP_Arming::report_immediately
        self.prearm_passed = False          # AP_Arming::last_prearm_checks_result
        self.home_ned_m = np.zeros(3)
        self.guided = Guided()
        self.guided_paused = False  # DO_PAUSE_CONTINUE 0 in GUIDED (ModeGuided::_paused)
        self.hold_ned_m = np.zeros(3)
        self.braking = False
        self.takeoff_alt_m = 0.0
        self.takeoff_climb_us: int | None = None
        self.rtl_phase = RtlPhase.CLIMB
        self.rtl_phase_us = 0
        self.rtl_alt_m = 0.0
        self.touchdown_us: int | None = None
        self.landed_since_us = 0
        self.gcs_last_seen_us: int | None = None
        self.failsafe_gcs = False
        self.fence_breaches = 0
        self.fence_backup_m = {1: 0.0, 2: 0.0}
        self._battery_init()
        self._wind_init()
        self.handler_errors = 0   # unexpected exceptions while handling input (should stay 0)
        self.dyn_params = dyn.DynamicsParams.from_arducopter(params.as_dict())
        self.heartbeat_pending = False  # a mode change's extra HEARTBEAT, sent after the answer
        self.texts_deferred: list[tuple[int, str]] | None = None  # STATUSTEXTs queued during handle()
        self.sim_airborne_us: int | None = None  # first tick seen off the ground (SIM Hit ground)
        self._sim_last = (0.0, 0.0, False)
        self._mission_init()
        self._auto_init()
        self._service_init()

    @property
    def sysid(self) -> int:
        return int(self.params["SYSID_THISMAV"]) & 0xFF

    @property
    def uptime_us(self) -> int:
        """Simulated microseconds since power-up (0 before it)."""
        return 0 if self.boot_us is None else self.now_us - self.boot_us

    @property
    def time_boot_ms(self) -> int:
        return self.uptime_us // 1000

    def base_mode(self) -> int:
        """HEARTBEAT base_mode as ArduCopter computes it (measured 81/89/217)."""
        mode = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                | M.MAV_MODE_FLAG_STABILIZE_ENABLED)
        if not self.booted or self.mode in AUTOPILOT_MODES:
            mode |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed or self.motor_test is not None:  # a motor test arms the motors
            mode |= M.MAV_MODE_FLAG_SAFETY_ARMED
        return mode

    def system_status(self) -> int:
        if not self.booted:
            return MavState.BOOT
        if self.failsafe_gcs:
            return MavState.CRITICAL
        return MavState.ACTIVE if self.armed and not self.land_complete else MavState.STANDBY

    def broadcast(self, build: Callable[[codec.Packer], bytes]) -> None:
        """Send a message built per channel (own sequence numbers) to every active channel."""
        for ch in self.channels:
            if ch.active:
                ch.send(build(ch.packer))

    def text(self, severity: int, text: str, at_once: bool = False) -> None:
        """STATUSTEXT to every channel, as ArduPilot's gcs().send_text(): queued while a received
        message is handled, so it follows that message's answer (a refusal's COMMAND_ACK comes
        before its "Arm: ..." reason, measured), else at once. ``at_once``: sent before the answer
        (a text the main loop flushes while it blocks in the handler)."""
        if self.texts_deferred is not None and not at_once:
            self.texts_deferred.append((severity, text))
        else:
            self.broadcast(lambda p: p.statustext(severity, text))

    def flush_deferred(self) -> None:
        """After a received message's answer: the mode change's HEARTBEAT, then the queued texts."""
        self.flush_heartbeat()
        queued, self.texts_deferred = self.texts_deferred, None
        for severity, text in queued or ():
            self.broadcast(lambda p, s=severity, t=text: p.statustext(s, t))

    def send_heartbeat(self, ch: Channel | None = None) -> None:
        bm, cm, ss = self.base_mode(), int(self.mode), int(self.system_status())
        if ch is None:
            self.broadcast(lambda p: p.heartbeat(bm, cm, ss))
        else:
            ch.send(ch.packer.heartbeat(bm, cm, ss))

    def _pos(self) -> np.ndarray:
        return self._state().position_ned_m[self.index]

    def _vel(self) -> np.ndarray:
        return self._state().velocity_ned_m_s[self.index]

    def tick(self, now_us: int, dt_us: int) -> None:
        """Logic at the fleet's logic rate: boot, modes, timers, failsafes, target row."""
        self.now_us = now_us
        if not self._powered():
            return
        self._boot()
        if self.booted:
            self._read_mode_switch()
            self._show_prearm_failures()
        self._sim_ground_contact()
        self._land_detector()
        self._failsafe_gcs()
        self._fence()
        self._auto_disarm()
        self._mission_tick()
        self._motor_test_tick()
        if not self.armed:
            self.auto_armed = False
        if self.mode == CopterMode.AUTO:
            self._auto_tick()
        self._battery_tick(dt_us)
        self._write_target()
        self._wind_tick(dt_us)
        self.flush_heartbeat()
