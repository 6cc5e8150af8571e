"""One simulated ArduCopter: MAVLink handling, modes, arming, GUIDED, failsafes, streams.

Transport-free: the fleet hands decoded messages in (``handle``) with the channel they came
on, calls ``tick`` at the logic rate and ``send_due_streams`` when streams are due, and owns
the vectorised dynamics state; this class only reads its row and writes its target row.
All times are simulated microseconds (``now_us``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot import boot as boot_profiles
from mock_autopilot import codec
from mock_autopilot import dynamics as dyn
from mock_autopilot.channel import Channel
from mock_autopilot.modes import (AUTOPILOT_MODES, NOT_ARMABLE_MODES, POSITION_MODES,
                                  TAKEOFF_MODES, CopterMode, GuidedSubmode, LandedState,
                                  MavResult, MavState, RtlPhase, Severity)
from mock_autopilot.params import ParamError, ParamStore
from mock_autopilot.rc import ModeSwitch, RcInput, decode_override, six_pos_position

M = mavlink2
MAGIC_FORCE_ARM = 2989.0
MAGIC_FORCE_DISARM = 21196.0
#: ArduPilot's land detector needs ~1 s of landed conditions (LAND_DETECTOR_TRIGGER_SEC).
LAND_DETECT_US = 1_000_000
#: Measured: LAND disarms 2.9 s after touchdown (land detector, then spool-down).
LAND_DISARM_US = 2_900_000
#: AC_Fence keeps a backup fence 20 m beyond a breached one (AC_FENCE_*_BACKUP_DISTANCE).
FENCE_BACKUP_M = 20.0
#: AP_Arming: failing pre-arm checks are shown every PREARM_DISPLAY_PERIOD (30 s), or 4 s
#: after they start failing again (report_immediately).
PREARM_DISPLAY_US = 30_000_000
PREARM_REPORT_US = 4_000_000

# SYS_STATUS sensor bits (MAV_SYS_STATUS_SENSOR), the set ArduCopter SITL reports.
_GPS = M.MAV_SYS_STATUS_SENSOR_GPS
_FENCE = M.MAV_SYS_STATUS_GEOFENCE
_PREARM = M.MAV_SYS_STATUS_PREARM_CHECK
_SENSORS_BASE = 0x5771FC2F & ~(_PREARM | _FENCE)

# Messages the mock can produce, and ids ArduPilot knows (has an ap_message for) that the
# mock accepts for SET_MESSAGE_INTERVAL but does not produce.
STREAMABLE = frozenset({0, 1, 2, 24, 27, 29, 30, 32, 33, 36, 42, 49, 62, 65, 74, 85, 116, 125, 136,
                        147, 148, 152, 163, 164, 165, 168, 178, 193, 241, 242, 245})
KNOWN_SILENT = frozenset({22, 26, 35, 49, 87, 129, 132, 137, 143, 150, 158, 173, 174, 182, 194,
                          226, 230, 244, 246, 253, 265, 11030}) - STREAMABLE

# REQUEST_DATA_STREAM groups: ArduPilot 4.7's STREAM_*_msgs tables (GCS_MAVLink), restricted
# to the messages the mock produces. Not produced: SCALED_IMU3, SCALED_PRESSURE2/3 (one
# simulated IMU pair and baro), GPS_RTK/GPS2_*, FENCE_STATUS, POSITION_TARGET_GLOBAL_INT,
# PID_TUNING, ESC_TELEMETRY, DISTANCE_SENSOR, TERRAIN_REQUEST, MAG_CAL_*.
# EXTENDED_SYS_STATE (245) is a mock addition to EXTRA3 (kept for existing clients).
STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: (27, 116, 29),          # RAW_IMU, SCALED_IMU2, SCALED_PRESSURE
    # SYS_STATUS, POWER_STATUS, MEMINFO, MISSION_CURRENT, GPS_RAW_INT, NAV_CONTROLLER_OUTPUT
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (1, 125, 152, 42, 24, 62),
    M.MAV_DATA_STREAM_RC_CHANNELS: (36, 65),               # SERVO_OUTPUT_RAW, RC_CHANNELS
    M.MAV_DATA_STREAM_RAW_CONTROLLER: (),                  # copter: empty
    M.MAV_DATA_STREAM_POSITION: (33, 32),                  # GLOBAL_POSITION_INT, LOCAL_POSITION
    M.MAV_DATA_STREAM_EXTRA1: (30, 164, 178),              # ATTITUDE, SIMSTATE, AHRS2
    M.MAV_DATA_STREAM_EXTRA2: (74,),                       # VFR_HUD
    # AHRS, WIND, SYSTEM_TIME, TERRAIN_REPORT, BATTERY_STATUS, EKF_STATUS_REPORT, VIBRATION
    M.MAV_DATA_STREAM_EXTRA3: (163, 168, 2, 136, 147, 193, 241, 245),
}

#: Earth magnetic field (NED, gauss) the simulated compass sees: constant, roughly that of
#: the default home (SITL's CMAC, -35.36 deg).
EARTH_FIELD_NED_GAUSS = np.array([0.232, 0.052, -0.521])
#: Motor outputs (SITL quad defaults): MOT_PWM_MIN/MAX, MOT_SPIN_ARM, hover thrust.
PWM_MIN, PWM_MAX, SPIN_ARM, THST_HOVER = 1000, 2000, 0.10, 0.38


@dataclass
class Guided:
    """GUIDED setpoint memory (ModeGuided's guided_pos/vel/accel targets)."""

    submode: GuidedSubmode = GuidedSubmode.STOP
    pos_ned_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    vel_ned_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acc_ned_m_s2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_rad: float = math.nan
    yaw_rate_rad_s: float = 0.0
    update_us: int = 0
    type_mask: int = 0
    speed_xy_m_s: float | None = None


class Vehicle:
    """The autopilot logic of instance ``index`` (dynamics row ``index`` of the fleet)."""

    def __init__(self, index: int, params: ParamStore, origin: codec.GeoOrigin,
                 channels: list[Channel], state_ref: Callable[[], dyn.DynamicsState],
                 target: dyn.Target, epoch_unix_us: int,
                 boot: boot_profiles.BootProfile = boot_profiles.FAST) -> None:
        self.index = index
        self.params = params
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
        self._boot_done: set[str] = set()   # boot events and texts already sent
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
        self.consumed_mah = 0.0
        self.handler_errors = 0   # unexpected exceptions while handling input (should stay 0)
        self.dyn_params = dyn.DynamicsParams.from_arducopter(params.as_dict())

    # ---- identity --------------------------------------------------------------------

    @property
    def sysid(self) -> int:
        return int(self.params["SYSID_THISMAV"]) & 0xFF

    def _powered(self) -> bool:
        """True once powered up; SITL starts when SERIAL0 gets its first client (whose
        bytes it then reads), so the mock powers up at that moment."""
        if self.boot_us is None and self.channels[0].active:
            self.boot_us = self.now_us
        return self.boot_us is not None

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
        if self.armed:
            mode |= M.MAV_MODE_FLAG_SAFETY_ARMED
        return mode

    def system_status(self) -> int:
        if not self.booted:
            return MavState.BOOT
        if self.failsafe_gcs:
            return MavState.CRITICAL
        return MavState.ACTIVE if self.armed and not self.land_complete else MavState.STANDBY

    # ---- outgoing ----------------------------------------------------------------------

    def broadcast(self, build: Callable[[codec.Packer], bytes]) -> None:
        """Send a message built per channel (own sequence numbers) to every active channel."""
        for ch in self.channels:
            if ch.active:
                ch.send(build(ch.packer))

    def text(self, severity: int, text: str) -> None:
        """STATUSTEXT to every channel, as ArduPilot's gcs().send_text()."""
        self.broadcast(lambda p: p.statustext(severity, text))

    def send_heartbeat(self, ch: Channel | None = None) -> None:
        bm, cm, ss = self.base_mode(), int(self.mode), int(self.system_status())
        if ch is None:
            self.broadcast(lambda p: p.heartbeat(bm, cm, ss))
        else:
            ch.send(ch.packer.heartbeat(bm, cm, ss))

    def build(self, msg_id: int, p: codec.Packer) -> bytes | None:
        """Pack message ``msg_id`` from the current state; None when not available now."""
        st = self._state()
        i = self.index
        pos = st.position_ned_m[i]
        vel = st.velocity_ned_m_s[i]
        yaw = float(st.yaw_rad[i])
        if msg_id == 0:
            return p.heartbeat(self.base_mode(), int(self.mode), int(self.system_status()))
        extra = _SENSOR_BUILDERS.get(msg_id)
        if extra is not None:
            return extra(self, p)
        if msg_id == 30:
            roll, pitch = dyn.attitude_rad(st, self.dyn_params)
            return p.attitude(self.time_boot_ms, float(roll[i]), float(pitch[i]), yaw,
                              float(self.target.yaw_rate_rad_s[i]) if math.isnan(
                                  self.target.yaw_rad[i]) else 0.0)
        if msg_id == 1:
            return p.sys_status(*self.sensor_bits(), 200, *self._battery())
        if msg_id == 2:
            return p.system_time(self.epoch_unix_us + self.now_us, self.time_boot_ms)
        if msg_id == 147:
            v, a, rem = self._battery()
            return p.battery_status(v, a, self.consumed_mah, self.consumed_mah * 0.4, rem)
        if msg_id == 148:
            return p.autopilot_version(self.sysid)
        if msg_id == 245:
            return p.extended_sys_state(int(self.landed_state()))
        if msg_id == 193:
            return p.pack(M.MAVLink_ekf_status_report_message(self._ekf_flags(), 0.01, 0.01,
                                                               0.01, 0.01, 0.0, 0.0))
        if msg_id == 49:
            return p.gps_global_origin(self.origin, self.uptime_us) if self.origin_set else None
        if msg_id == 242:
            if not self.home_set:
                return None
            return p.home_position(self.origin, self.home_ned_m, self.home_alt_amsl_m,
                                   self.uptime_us)
        if msg_id == 85:
            if self.mode != CopterMode.GUIDED or not self.ekf_ok:
                return None
            g = self.guided
            return p.position_target_local_ned(self.time_boot_ms, g.type_mask, g.pos_ned_m,
                                               g.vel_ned_m_s, 0.0 if math.isnan(g.yaw_rad)
                                               else g.yaw_rad, g.yaw_rate_rad_s)
        if not self.gps_ok:
            return self._build_before_fix(msg_id, p)
        npos, nvel = self._noisy(pos, vel)
        if msg_id == 33:
            # Before the EKF uses GPS, AHRS falls back to the GPS position (measured).
            return p.global_position_int(self.time_boot_ms, self.origin, npos, nvel,
                                         self.home_alt_amsl_m, yaw)
        if msg_id == 24:
            return p.gps_raw_int(self.uptime_us, 6, self.origin, float(npos[0]), float(npos[1]),
                                 self.origin.alt_amsl_m - float(npos[2]),
                                 math.hypot(nvel[0], nvel[1]), math.atan2(nvel[1], nvel[0]), 10)
        if not self.ekf_ok:
            # No position estimate yet: ArduPilot does not send position-derived messages.
            return None
        if msg_id == 32:
            return p.local_position_ned(self.time_boot_ms, npos, nvel)
        if msg_id == 74:
            thr = 0 if not self.armed or self.land_complete else 38
            return p.vfr_hud(math.hypot(vel[0], vel[1]), yaw, thr,
                             self.origin.alt_amsl_m - float(pos[2]), -float(vel[2]))
        return None

    def _build_before_fix(self, msg_id: int, p: codec.Packer) -> bytes | None:
        """GLOBAL_POSITION_INT / GPS_RAW_INT before a GPS fix; None for the rest."""
        if self.boot.no_gps_before_fix:
            # ArduPilot streams its never-set location (all zeros) and a no-fix GPS.
            if msg_id == 33:
                return p.global_position_int_unknown(self.time_boot_ms)
            if msg_id == 24:
                return p.gps_raw_int_no_fix()
            return None
        if msg_id == 24:
            return p.gps_raw_int(self.uptime_us, 1, self.origin, 0.0, 0.0, 0.0, 0.0, 0.0, 0)
        return None

    def _ekf_flags(self) -> int:
        """EKF_STATUS_REPORT flags: uninitialised, aligned (0xa7), using GPS (0x33f)."""
        if self.ekf_ok:
            return 0x033F
        flags = 0x0400
        since_ready_s = (self.uptime_us - self._ready_us()) * 1e-6
        for after_s, f in self.boot.ekf_align_flags:
            if self.booted and since_ready_s >= after_s:
                flags = f
        return flags

    def _ready_us(self) -> int:
        return int(self.boot_times().ready_s * 1e6)

    def boot_times(self) -> boot_profiles.BootTimes:
        return boot_profiles.BootTimes.from_params(self.params)

    # ---- simulated sensors and outputs (consistent with the dynamics row) ----------------

    def _yaw_rate(self) -> float:
        i = self.index
        if math.isnan(self.target.yaw_rad[i]):
            r = float(self.target.yaw_rate_rad_s[i])
            return r if math.isfinite(r) else 0.0
        return 0.0

    def _imu(self) -> tuple[float, float, float, np.ndarray, np.ndarray, np.ndarray]:
        """(roll, pitch, yaw, specific force body m/s^2, gyro body rad/s, field body gauss)."""
        st = self._state()
        i = self.index
        roll_a, pitch_a = dyn.attitude_rad(st, self.dyn_params)
        roll, pitch, yaw = float(roll_a[i]), float(pitch_a[i]), float(st.yaw_rad[i])
        acc = np.asarray(st.accel_ned_m_s2[i], dtype=np.float64)
        f_ned = acc - np.array([0.0, 0.0, dyn.GRAVITY_M_S2])
        r = _dcm(roll, pitch, yaw)                   # body -> NED
        f_body = r.T @ f_ned
        gyro = np.array([0.0, 0.0, self._yaw_rate()])
        mag = r.T @ EARTH_FIELD_NED_GAUSS
        return roll, pitch, yaw, f_body, gyro, mag

    def _alt_amsl(self) -> float:
        return self.origin.alt_amsl_m - float(self._pos()[2])

    def _motor_pwm(self) -> int:
        """Equal output on the four motors: MOT_PWM_MIN disarmed, spin-arm landed, thrust."""
        if not self.armed:
            return PWM_MIN
        if self.land_complete:
            return round(PWM_MIN + SPIN_ARM * (PWM_MAX - PWM_MIN))
        st = self._state()
        up = dyn.GRAVITY_M_S2 - float(st.accel_ned_m_s2[self.index][2])
        _, pitch_a = dyn.attitude_rad(st, self.dyn_params)
        thrust = THST_HOVER * max(up, 0.0) / dyn.GRAVITY_M_S2
        thrust /= max(math.cos(float(pitch_a[self.index])), 0.5)
        thrust = min(max(thrust, SPIN_ARM), 1.0)
        return round(PWM_MIN + thrust * (PWM_MAX - PWM_MIN))

    def _nav_target(self) -> tuple[float, float, float]:
        """(target bearing rad, horizontal distance m, altitude error m) of GUIDED's target."""
        g = self.guided
        if self.mode != CopterMode.GUIDED or g.submode not in (
                GuidedSubmode.POS, GuidedSubmode.POSVEL, GuidedSubmode.TAKEOFF):
            return 0.0, 0.0, 0.0
        pos = self._pos()
        tgt = g.pos_ned_m if g.submode != GuidedSubmode.TAKEOFF else np.array(
            [pos[0], pos[1], float(self.home_ned_m[2]) - self.takeoff_alt_m])
        d = tgt - pos
        if not np.all(np.isfinite(d)):
            return 0.0, 0.0, 0.0
        return (math.atan2(float(d[1]), float(d[0])), math.hypot(float(d[0]), float(d[1])),
                -float(d[2]))

    def _b_raw_imu(self, p: codec.Packer) -> bytes:
        _, _, _, f, g, mag = self._imu()
        return p.raw_imu(self.uptime_us, f, g, mag, 45.0)

    def _b_scaled_imu2(self, p: codec.Packer) -> bytes:
        _, _, _, f, g, mag = self._imu()
        return p.scaled_imu2(self.time_boot_ms, f, g, mag, 45.0)

    def _b_scaled_pressure(self, p: codec.Packer) -> bytes:
        h = self._alt_amsl()
        return p.scaled_pressure(self.time_boot_ms, _isa_pressure_pa(h), _isa_temp_c(h))

    def _b_power_status(self, p: codec.Packer) -> bytes:
        return p.power_status(5.0, 0.0, 0)

    def _b_meminfo(self, p: codec.Packer) -> bytes:
        return p.meminfo(131072)

    def _b_hwstatus(self, p: codec.Packer) -> bytes:
        return p.hwstatus(5.0)

    def _b_mission_current(self, p: codec.Packer) -> bytes:
        # The mission holds only home: total 0, MISSION_STATE_NO_MISSION.
        return p.mission_current(0, 0, M.MISSION_STATE_NO_MISSION, self.mode == CopterMode.AUTO)

    def _b_nav_controller_output(self, p: codec.Packer) -> bytes:
        roll, pitch, yaw, *_ = self._imu()
        bearing, dist, alt_err = self._nav_target()
        return p.nav_controller_output(roll, pitch, yaw, bearing, dist, alt_err)

    def _b_rc_channels(self, p: codec.Packer) -> bytes:
        # SITL's 8 RC channels (receiver values or GCS overrides), 9-18 unused (0).
        return p.rc_channels(self.time_boot_ms, self.rc.all_pwm(self.params, self.now_us), 255)

    def _b_servo_output_raw(self, p: codec.Packer) -> bytes:
        return p.servo_output_raw(self.uptime_us, [self._motor_pwm()] * 4 + [0] * 12)

    def _b_ahrs(self, p: codec.Packer) -> bytes:
        return p.ahrs(0.002, 0.001)

    def _b_simstate(self, p: codec.Packer) -> bytes:
        roll, pitch, yaw, f, g, _ = self._imu()
        return p.simstate(roll, pitch, yaw, f, g, self.origin, self._pos())

    def _b_ahrs2(self, p: codec.Packer) -> bytes | None:
        if not self.ekf_ok:
            return None
        roll, pitch, yaw, *_ = self._imu()
        return p.ahrs2(roll, pitch, yaw, self.origin, self._pos())

    def _b_wind(self, p: codec.Packer) -> bytes:
        # No wind estimate (copter without airspeed sensor, gusts are zero-mean).
        return p.wind(0.0, 0.0, 0.0)

    def _b_vibration(self, p: codec.Packer) -> bytes:
        level = 0.02 if self.armed and not self.land_complete else 0.003
        return p.vibration(self.uptime_us, (level, level, 1.5 * level))

    def _b_terrain_report(self, p: codec.Packer) -> bytes | None:
        if not self.ekf_ok:
            return None
        # Flat terrain at home's altitude, every block available.
        return p.terrain_report(self.origin, self._pos(), self.home_alt_amsl_m, 56)

    def _noisy(self, pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        sp, sv = self.params["SIM_GPS_NOISE"], self.params["SIM_VEL_NOISE"]
        if sp <= 0.0 and sv <= 0.0:
            return pos, vel
        return (pos + self.rng.normal(0.0, max(sp, 0.0), 3),
                vel + self.rng.normal(0.0, max(sv, 0.0), 3))

    def _battery(self) -> tuple[float, float, int]:
        current = 0.0 if not self.armed else 12.0
        cap = max(self.params["BATT_CAPACITY"], 1.0)
        rem = int(max(0.0, 100.0 * (1.0 - self.consumed_mah / cap)))
        return 12.6 - 0.6 * (self.consumed_mah / cap), current, rem

    @property
    def home_alt_amsl_m(self) -> float:
        return self.origin.alt_amsl_m - float(self.home_ned_m[2])

    def sensor_bits(self) -> tuple[int, int, int]:
        """SYS_STATUS present/enabled/health (GPS, prearm and geofence as ArduCopter sets)."""
        present = _SENSORS_BASE | _PREARM
        enabled = _SENSORS_BASE | _PREARM
        health = _SENSORS_BASE
        if not self.gps_ok:
            health &= ~_GPS
            if self.boot.no_gps_before_fix:
                # No GPS detected yet: not even present (measured 0x5371fc0f -> ...2f).
                present &= ~_GPS
                enabled &= ~_GPS
        if int(self.params["FENCE_TYPE"]) & 0x7:
            present |= _FENCE
            if int(self.params["FENCE_ENABLE"]):
                enabled |= _FENCE
            if not self.fence_breaches:
                health |= _FENCE
        if not self.prearm_failures():
            health |= _PREARM
        return present, enabled, health

    def landed_state(self) -> LandedState:
        if not self.armed or self.land_complete:
            return LandedState.ON_GROUND
        if self.mode == CopterMode.LAND or (self.mode in (CopterMode.RTL, CopterMode.SMART_RTL)
                                            and self.rtl_phase == RtlPhase.LAND):
            return LandedState.LANDING
        if self.mode == CopterMode.GUIDED and self.guided.submode == GuidedSubmode.TAKEOFF:
            return LandedState.TAKEOFF
        return LandedState.IN_AIR

    # ---- streams -----------------------------------------------------------------------

    def send_due_streams(self, ch: Channel, now_us: int) -> None:
        """Send every stream message due on ``ch`` at ``now_us``."""
        quiet = self.boot.streams_wait_for_ready and not self.booted
        due = ch.due(now_us)
        if self.boot_us is None:
            return              # not powered up yet: nothing on the wire
        for msg_id in due:
            if quiet and msg_id != 0:
                continue    # ArduPilot's scheduler (and its streams) start at "Ready"
            data = self.build(msg_id, ch.packer)
            if data is not None:
                ch.send(data)

    def set_message_interval(self, ch: Channel, msg_id: int, interval_us: float) -> MavResult:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics of ArduPilot 4.7 (measured)."""
        if not math.isfinite(interval_us) or not math.isfinite(msg_id):
            return MavResult.DENIED
        msg_id = int(msg_id)
        if msg_id not in STREAMABLE and msg_id not in KNOWN_SILENT:
            self.text(Severity.INFO, f"No ap_message for mavlink id ({msg_id})")
            return MavResult.DENIED
        us = int(interval_us)
        if us == -1:
            ch.set_interval(msg_id, 0, self.now_us)
            return MavResult.ACCEPTED
        if us == 0:
            # "Default rate": only HEARTBEAT has one (1 Hz); SRn_* default to 0 in SITL.
            ch.set_interval(msg_id, 1_000_000 if msg_id == 0 else 0, self.now_us)
            return MavResult.ACCEPTED
        if us < -1:
            return MavResult.DENIED
        interval_ms = max(min(us, 60_000_000) // 1000, 1)
        loop_period_us = 1e6 / max(self.params["SCHED_LOOP_RATE"], 50.0)
        if interval_ms * 1000 < loop_period_us:
            self.text(Severity.WARNING, f"Requested rate for message ID {msg_id} too fast. "
                                        "Increase SCHED_LOOP_RATE")
            return MavResult.DENIED
        ch.set_interval(msg_id, interval_ms * 1000 if msg_id in STREAMABLE else 0, self.now_us)
        if msg_id not in STREAMABLE:
            ch.intervals_us[msg_id] = interval_ms * 1000   # remembered for GET, never sent
        return MavResult.ACCEPTED

    def get_message_interval(self, ch: Channel, msg_id: float) -> MavResult:
        if not math.isfinite(msg_id) or msg_id <= 0 and int(msg_id) != 0:
            return MavResult.FAILED
        mid = int(msg_id)
        if mid not in STREAMABLE and mid not in KNOWN_SILENT:
            ch.send(ch.packer.message_interval(mid, 0))
            return MavResult.FAILED
        iv = ch.intervals_us.get(mid, 0)
        ch.send(ch.packer.message_interval(mid, iv if iv > 0 else -1))
        return MavResult.ACCEPTED

    def request_data_stream(self, ch: Channel, stream_id: int, rate_hz: int, start: int) -> None:
        """REQUEST_DATA_STREAM: set every message of the group(s); never ACKed."""
        rate = min(max(int(rate_hz), 0), 50) if start else 0
        groups = list(STREAM_GROUPS) if stream_id == M.MAV_DATA_STREAM_ALL else [stream_id]
        for g in groups:
            for mid in STREAM_GROUPS.get(g, ()):
                ch.set_interval(mid, int(1e6 / rate) if rate > 0 else 0, self.now_us)

    # ---- incoming ----------------------------------------------------------------------

    def handle(self, msg, ch: Channel) -> None:
        """Process one decoded message from ``ch`` (never raises)."""
        if not self._powered():
            return              # not powered up: nobody reads the port yet
        try:
            handler = self._HANDLERS.get(msg.get_type())
            if handler is not None:
                handler(self, msg, ch)
        except (ValueError, OverflowError, TypeError, ZeroDivisionError, ParamError):
            # Out-of-range input: dropped, as ArduPilot drops what it cannot decode.
            return
        except Exception:  # noqa: BLE001 - a vehicle must never die on input; count it
            self.handler_errors += 1

    def _for_us(self, msg, comp_field: str | None = "target_component") -> bool:
        ts = getattr(msg, "target_system", 0)
        if ts not in (0, self.sysid):
            return False
        if comp_field is None:
            return True
        tc = getattr(msg, comp_field, 0)
        return tc in (0, 1)

    def _on_heartbeat(self, msg, ch: Channel) -> None:
        if msg.get_srcSystem() == int(self.params["SYSID_MYGCS"]):
            self.gcs_last_seen_us = self.now_us

    def _on_command_long(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._command(int(msg.command), p, msg, ch)

    def _on_command_int(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        p = [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
             float(msg.z)]
        self._command(int(msg.command), p, msg, ch)

    def _command(self, command: int, p: list[float], msg, ch: Channel) -> None:
        handler = self._COMMANDS.get(command)
        post: list[Callable[[], None]] = []
        result = MavResult.UNSUPPORTED if handler is None else handler(self, p, ch, post)
        ch.send(ch.packer.command_ack(command, int(result), msg.get_srcSystem(),
                                      msg.get_srcComponent()))
        for fn in post:
            fn()

    def _on_set_mode(self, msg, ch: Channel) -> None:
        if msg.target_system != self.sysid:
            return
        if int(msg.base_mode) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.set_mode_checked(float(msg.custom_mode))

    def _on_param_request_list(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        n = len(self.params)
        for idx in range(n):
            spec, value = self.params.by_index(idx)
            ch.send(ch.packer.param_value(spec.name, value, spec.ptype, n, idx))

    def _on_param_request_read(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        n = len(self.params)
        if msg.param_index >= 0:
            spec, value = self.params.by_index(int(msg.param_index))
            idx = int(msg.param_index)
        else:
            from mock_autopilot.params import INDEX_BY_NAME
            name = _param_name(msg.param_id)
            if name not in INDEX_BY_NAME:
                return
            idx = INDEX_BY_NAME[name]
            spec, value = self.params.by_index(idx)
        ch.send(ch.packer.param_value(spec.name, value, spec.ptype, n, idx))

    def _on_param_set(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        from mock_autopilot.params import INDEX_BY_NAME
        name = _param_name(msg.param_id)
        if name not in INDEX_BY_NAME:
            return
        value = float(msg.param_value)
        if not math.isfinite(value):
            return
        stored = self.params.set(name, value)
        spec, _ = self.params.by_index(INDEX_BY_NAME[name])
        if name == "SYSID_THISMAV":
            for c in self.channels:
                c.packer.set_sysid(self.sysid)
        self.dyn_params = dyn.DynamicsParams.from_arducopter(self.params.as_dict())
        n = len(self.params)
        # ArduPilot announces the new value on every channel, index -1 (0xFFFF).
        self.broadcast(lambda pk: pk.param_value(name, stored, spec.ptype, n, -1))

    def _on_set_position_target_local_ned(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        self.apply_setpoint(codec.decode_local_setpoint(msg))

    def _on_set_position_target_global_int(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        if self.mode != CopterMode.GUIDED:
            return
        mask = int(msg.type_mask)
        if mask & codec.FORCE_SET and not mask & codec.ACC_IGNORE:
            self.guided_stop()          # "Force inputs are not supported" (before any frame check)
            return
        # ArduCopter checks the altitude frame only when the position is used.
        if not mask & codec.POS_IGNORE and int(msg.coordinate_frame) not in codec.GLOBAL_FRAMES:
            self.guided_stop()
            return
        sp = codec.decode_global_setpoint(msg, self.origin, self.home_alt_amsl_m)
        if mask & codec.POS_IGNORE:
            sp = replace(sp, frame=mavlink2.MAV_FRAME_LOCAL_NED)
        self.apply_setpoint(sp)

    def _on_request_data_stream(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        self.request_data_stream(ch, int(msg.req_stream_id), int(msg.req_message_rate),
                                 int(msg.start_stop))

    def _on_timesync(self, msg, ch: Channel) -> None:
        if int(msg.tc1) == 0:
            ch.send(ch.packer.timesync(self.now_us * 1000, int(msg.ts1)))

    def _on_file_transfer_protocol(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        payload = bytes(msg.payload)
        op = codec.ftp_opcode(payload)
        ts, tc = msg.get_srcSystem(), msg.get_srcComponent()
        if op in (codec.FTP_OP_TERMINATE, codec.FTP_OP_RESET):
            ch.send(ch.packer.ftp_ack(payload, ts, tc))
        else:
            # No file system: every open/list/read fails with ENOENT, which makes MAVProxy,
            # MAVSDK and QGC give up on @PARAM/param.pck and use PARAM_REQUEST_LIST at once.
            ch.send(ch.packer.ftp_nak(payload, codec.FTP_ERR_FAIL_ERRNO, codec.ENOENT, ts, tc))

    def _on_rc_channels_override(self, msg, ch: Channel) -> None:
        # handle_rc_channels_override: only from our GCS (SYSID_MYGCS); it also counts as
        # that GCS being alive.
        if not self._for_us(msg) or msg.get_srcSystem() != int(self.params["SYSID_MYGCS"]):
            return
        for channel, pwm in decode_override(msg):
            self.rc.set_override(channel, pwm, self.now_us)
        self.gcs_last_seen_us = self.now_us

    def _on_setup_signing(self, msg, ch: Channel) -> None:
        if self.armed:
            self.text(Severity.ERROR, "ERROR: Won't setup signing when armed")

    def _on_mission_request_list(self, msg, ch: Channel) -> None:
        if not self._for_us(msg):
            return
        mtype = int(getattr(msg, "mission_type", 0))
        # ArduCopter's mission always holds home as item 0; fence/rally lists are empty.
        count = 1 if mtype == 0 else 0
        ch.send(ch.packer.pack(M.MAVLink_mission_count_message(
            msg.get_srcSystem(), msg.get_srcComponent(), count, mtype)))

    def _on_mission_request_int(self, msg, ch: Channel) -> None:
        if not self._for_us(msg) or int(msg.seq) != 0 or int(getattr(msg, "mission_type", 0)):
            return
        lat, lon = codec.ned_to_latlon_e7(self.origin, float(self.home_ned_m[0]),
                                          float(self.home_ned_m[1]))
        ch.send(ch.packer.pack(M.MAVLink_mission_item_int_message(
            msg.get_srcSystem(), msg.get_srcComponent(), 0, M.MAV_FRAME_GLOBAL, 16, 0, 1,
            0, 0, 0, 0, lat, lon, float(self.home_alt_amsl_m), 0)))

    _on_mission_request = _on_mission_request_int

    _HANDLERS: dict[str, Callable] = {}

    # ---- commands ----------------------------------------------------------------------

    def _cmd_arm(self, p, ch, post) -> MavResult:
        if p[0] == 0.0:
            return MavResult.ACCEPTED if self.disarm(force=p[1] == MAGIC_FORCE_DISARM) \
                else MavResult.FAILED
        if p[0] == 1.0:
            if self.armed:
                return MavResult.ACCEPTED
            return MavResult.ACCEPTED if self.arm(force=p[1] == MAGIC_FORCE_DISARM
                                                  or p[1] == MAGIC_FORCE_ARM) \
                else MavResult.FAILED
        return MavResult.UNSUPPORTED

    def _cmd_do_set_mode(self, p, ch, post) -> MavResult:
        # Only the custom-mode bit of param1 counts (p1=129 does not arm); a NaN p1 has no
        # bits. ArduPilot 4.7 SITL dies here on NaN; the mock answers DENIED.
        base = p[0]
        if not math.isfinite(base) or not (int(base) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return MavResult.DENIED
        return MavResult.ACCEPTED if self.set_mode_checked(p[1]) else MavResult.FAILED

    def _cmd_takeoff(self, p, ch, post) -> MavResult:
        alt = p[6]
        if (not self.armed or not self.land_complete or self.mode not in TAKEOFF_MODES
                or not math.isfinite(alt) or alt <= 0.0):
            return MavResult.FAILED
        self.start_takeoff(float(alt))
        return MavResult.ACCEPTED

    def _cmd_land(self, p, ch, post) -> MavResult:
        return MavResult.ACCEPTED if self.set_mode(CopterMode.LAND) else MavResult.FAILED

    def _cmd_rtl(self, p, ch, post) -> MavResult:
        return MavResult.ACCEPTED if self.set_mode(CopterMode.RTL) else MavResult.FAILED

    def _cmd_change_speed(self, p, ch, post) -> MavResult:
        speed = p[1]
        if not math.isfinite(speed) or speed <= 0.0 or self.mode != CopterMode.GUIDED:
            return MavResult.FAILED
        if int(p[0]) in (0, 1):
            self.guided.speed_xy_m_s = float(speed)
        return MavResult.ACCEPTED

    def _cmd_request_message(self, p, ch, post) -> MavResult:
        if not math.isfinite(p[0]):
            return MavResult.DENIED
        mid = int(p[0])
        if mid not in STREAMABLE and mid not in KNOWN_SILENT:
            self.text(Severity.INFO, f"No ap_message for mavlink id ({mid})")
            return MavResult.DENIED

        def send_once() -> None:
            data = self.build(mid, ch.packer) if mid in STREAMABLE else None
            if data is not None:
                ch.send(data)
        post.append(send_once)
        return MavResult.ACCEPTED

    def _cmd_autopilot_caps(self, p, ch, post) -> MavResult:
        post.append(lambda: ch.send(ch.packer.autopilot_version(self.sysid)))
        return MavResult.ACCEPTED

    def _cmd_get_home(self, p, ch, post) -> MavResult:
        # handle_command_get_home_position: FAILED before home, else HOME and ORIGIN.
        if not self.home_set:
            return MavResult.FAILED

        def send() -> None:
            for mid in (242, 49):
                data = self.build(mid, ch.packer)
                if data is not None:
                    ch.send(data)
        post.append(send)
        return MavResult.ACCEPTED

    def _cmd_set_interval(self, p, ch, post) -> MavResult:
        return self.set_message_interval(ch, p[0], p[1])

    def _cmd_get_interval(self, p, ch, post) -> MavResult:
        return self.get_message_interval(ch, p[0])

    _COMMANDS: dict[int, Callable] = {
        M.MAV_CMD_COMPONENT_ARM_DISARM: _cmd_arm,
        M.MAV_CMD_DO_SET_MODE: _cmd_do_set_mode,
        M.MAV_CMD_NAV_TAKEOFF: _cmd_takeoff,
        M.MAV_CMD_NAV_LAND: _cmd_land,
        M.MAV_CMD_NAV_RETURN_TO_LAUNCH: _cmd_rtl,
        M.MAV_CMD_DO_CHANGE_SPEED: _cmd_change_speed,
        M.MAV_CMD_REQUEST_MESSAGE: _cmd_request_message,
        M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _cmd_autopilot_caps,
        M.MAV_CMD_GET_HOME_POSITION: _cmd_get_home,
        M.MAV_CMD_SET_MESSAGE_INTERVAL: _cmd_set_interval,
        M.MAV_CMD_GET_MESSAGE_INTERVAL: _cmd_get_interval,
    }

    # ---- arming ------------------------------------------------------------------------

    def prearm_failures(self, mode: CopterMode | None = None) -> list[str]:
        """Failing pre-arm checks for ``mode`` (default: the current one), worded as
        ArduCopter's, in its order; empty when arming would pass."""
        mode = self.mode if mode is None else mode
        if not self.booted:
            return ["System not initialised"]
        times = self.boot_times()
        t_s = self.uptime_us * 1e-6
        if self.uptime_us < round(times.arm_s * 1e6):
            since_ready = t_s - times.ready_s
            for end_s, texts in self.boot.settling_checks:
                if end_s is None or since_ready < end_s:
                    return list(texts)
            return ["Need Position Estimate"]
        if mode in POSITION_MODES and not self.ekf_ok:
            return ["Need Position Estimate"]
        return []

    def arm(self, force: bool = False) -> bool:
        if self.mode in NOT_ARMABLE_MODES:
            self.text(Severity.CRITICAL, "Arm: Mode not armable")
            return False
        if not force and int(self.params["ARMING_CHECK"]) != 0:
            failures = self.prearm_failures()
            for failure in failures:
                self.text(Severity.CRITICAL, f"Arm: {failure}")
            if failures:
                return False
        self.armed = True
        self.land_complete = True
        self.landed_since_us = self.now_us
        self.touchdown_us = None
        if self.home_set:
            # ArduCopter moves home to the arming position and re-sends home and origin.
            self.home_ned_m = self._pos().copy()
            self.home_ned_m[2] = min(self.home_ned_m[2], 0.0)
            self._send_home_and_origin()
        self.hold_ned_m = self._pos().copy()
        self.text(Severity.INFO, "Arming motors")
        return True

    def disarm(self, force: bool = False) -> bool:
        if not self.armed:
            return True
        if not force and not self.land_complete:
            return False
        self.armed = False
        self.takeoff_climb_us = None
        self.text(Severity.INFO, "Disarming motors")
        return True

    def _send_home_and_origin(self) -> None:
        """AP_AHRS::set_home: GPS_GLOBAL_ORIGIN and HOME_POSITION on every channel (in the
        order measured on SITL)."""
        for mid in (49, 242):
            self.broadcast(lambda p, mid=mid: self.build(mid, p) or b"")

    def _show_prearm_failures(self) -> None:
        """AP_Arming::update: "PreArm: ..." every 30 s while disarmed and failing, or 4 s
        after the checks start failing again."""
        if self.armed or not self.booted or int(self.params["ARMING_CHECK"]) == 0:
            return
        failures = self.prearm_failures()
        if failures and self.prearm_passed:
            self.prearm_report_now = True
        self.prearm_passed = not failures
        since = self.uptime_us - self.prearm_shown_us
        if not ((self.prearm_report_now and since > PREARM_REPORT_US)
                or since > PREARM_DISPLAY_US):
            return
        self.prearm_report_now = False
        self.prearm_shown_us = self.uptime_us
        for failure in failures:
            self.text(Severity.CRITICAL, f"PreArm: {failure}")

    # ---- modes -------------------------------------------------------------------------

    def set_mode_checked(self, custom_mode: float) -> bool:
        """Mode change from a GCS: unknown numbers fail with ArduCopter's text."""
        mode = CopterMode.parse(custom_mode) if math.isfinite(custom_mode) else None
        if mode is None:
            shown = int(custom_mode) if math.isfinite(custom_mode) else 0
            self.text(Severity.WARNING, f"No such mode {shown}")
            return False
        return self.set_mode(mode)

    def set_mode(self, mode: CopterMode) -> bool:
        """Enter ``mode``; an extra HEARTBEAT goes out on change (measured)."""
        if self.armed:
            if mode in POSITION_MODES and not self.ekf_ok:
                self.text(Severity.WARNING, f"Mode change to {mode.name} failed: requires position")
                return False
            if mode == CopterMode.AUTO:
                self.text(Severity.WARNING, "Mode change to AUTO failed: init failed")
                return False
        changed = mode != self.mode
        self.mode = mode
        self._enter_mode(mode)
        if changed:
            self.send_heartbeat()
        return True

    def _enter_mode(self, mode: CopterMode) -> None:
        self.hold_ned_m = self._stopping_point()
        self.braking = True
        self.touchdown_us = None
        if mode == CopterMode.GUIDED:
            self.guided = Guided(submode=GuidedSubmode.STOP, pos_ned_m=self.hold_ned_m.copy(),
                                 update_us=self.now_us)
        elif mode in (CopterMode.RTL, CopterMode.SMART_RTL, CopterMode.AUTO_RTL):
            self.rtl_phase = RtlPhase.LAND if self.land_complete else RtlPhase.CLIMB
            self.rtl_phase_us = self.now_us
            alt = -float(self._pos()[2] - self.home_ned_m[2])
            self.rtl_alt_m = max(alt + self.params["RTL_CLIMB_MIN"] / 100.0,
                                 self.params["RTL_ALT"] / 100.0)
        # A takeoff belongs to the mode that started it.
        self.takeoff_climb_us = None

    def start_takeoff(self, alt_m: float) -> None:
        self.takeoff_alt_m = alt_m
        self.takeoff_climb_us = self.now_us + int(self.params["SIM_TKOFF_DELAY"] * 1e6)
        self.hold_ned_m = self._pos().copy()
        self.landed_since_us = self.now_us
        if self.mode == CopterMode.GUIDED:
            self.guided.submode = GuidedSubmode.TAKEOFF
            self.guided.update_us = self.now_us

    def guided_stop(self) -> None:
        """ModeGuided::init(true): hold at the stopping point."""
        self.guided = Guided(submode=GuidedSubmode.STOP, pos_ned_m=self._stopping_point(),
                             update_us=self.now_us, speed_xy_m_s=self.guided.speed_xy_m_s)
        self.braking = True
        self.takeoff_climb_us = None

    def apply_setpoint(self, sp: codec.LocalSetpoint) -> None:
        """SET_POSITION_TARGET_* as ArduCopter's GCS_MAVLINK_Copter handles it."""
        if self.mode != CopterMode.GUIDED:
            return
        mask = sp.type_mask
        pos_ignore = bool(mask & codec.POS_IGNORE)
        vel_ignore = bool(mask & codec.VEL_IGNORE)
        acc_ignore = bool(mask & codec.ACC_IGNORE)
        yaw_ignore = bool(mask & codec.YAW_IGNORE)
        rate_ignore = bool(mask & codec.YAW_RATE_IGNORE)
        if sp.frame not in codec.LOCAL_FRAMES:
            self.guided_stop()
            return
        # GCS_MAVLINK_Copter::handle_message_set_position_target_local_ned/_global_int (4.7):
        # "Force inputs are not supported": only force_set && !acc_ignore is refused, with
        # mode_guided.init(true) (a stop). With the acceleration ignored the force bit is
        # meaningless and the setpoint is used (MAVProxy's `velocity`, mask 4039, flies).
        if mask & codec.FORCE_SET and not acc_ignore:
            self.guided_stop()
            return
        values = [v for v, ign in ((sp.position_m, pos_ignore), (sp.velocity_m_s, vel_ignore),
                                   (sp.accel_m_s2, acc_ignore)) if not ign]
        # sane_vel_or_acc_vector: velocity components must be numbers below 1000 m/s.
        if (not vel_ignore and np.any(~(np.abs(sp.velocity_m_s) <= 1000.0))) or \
                any(not np.all(np.isfinite(v)) or np.any(np.abs(v) > 1e6) for v in values) or \
                (not yaw_ignore and not math.isfinite(sp.yaw_rad)) or \
                (not rate_ignore and not math.isfinite(sp.yaw_rate_rad_s)):
            self.guided_stop()
            return
        yaw_now = float(self._state().yaw_rad[self.index])
        body = sp.frame in codec.BODY_FRAMES
        rot = _rotate_body(yaw_now) if body else None
        pos = sp.position_m.copy()
        vel = sp.velocity_m_s.copy()
        acc = sp.accel_m_s2.copy()
        if rot is not None:
            pos[:2] = rot @ pos[:2]
            vel[:2] = rot @ vel[:2]
            acc[:2] = rot @ acc[:2]
        if not pos_ignore and sp.frame in codec.OFFSET_FRAMES:
            pos = pos + self._pos()
        yaw = math.nan
        if not yaw_ignore:
            yaw = sp.yaw_rad + (yaw_now if body else 0.0)
        rate = 0.0 if rate_ignore else sp.yaw_rate_rad_s
        if not pos_ignore and not vel_ignore:
            sub = GuidedSubmode.POSVEL
        elif pos_ignore and not vel_ignore:
            sub = GuidedSubmode.VEL
        elif pos_ignore and vel_ignore and not acc_ignore:
            sub = GuidedSubmode.ACCEL
            vel = self._vel().copy() if self.guided.submode != GuidedSubmode.ACCEL \
                else self.guided.vel_ned_m_s
        elif not pos_ignore and vel_ignore and acc_ignore:
            sub = GuidedSubmode.POS
            vel = np.zeros(3)
        else:
            self.guided_stop()
            return
        self.takeoff_climb_us = None
        self.guided = Guided(submode=sub, pos_ned_m=pos, vel_ned_m_s=vel,
                             acc_ned_m_s2=acc if not acc_ignore else np.zeros(3),
                             yaw_rad=yaw, yaw_rate_rad_s=rate, update_us=self.now_us,
                             type_mask=mask, speed_xy_m_s=self.guided.speed_xy_m_s)

    # ---- periodic logic ----------------------------------------------------------------

    def _pos(self) -> np.ndarray:
        return self._state().position_ned_m[self.index]

    def _vel(self) -> np.ndarray:
        return self._state().velocity_ned_m_s[self.index]

    def _stopping_point(self) -> np.ndarray:
        pos, vel = self._pos(), self._vel()
        a = max(self.params["WPNAV_ACCEL"] / 100.0, 0.5)
        stop = pos + vel * np.abs(vel) / (2.0 * a)
        stop[2] = pos[2] + vel[2] * abs(vel[2]) / 2.0
        return stop

    def tick(self, now_us: int, dt_us: int) -> None:
        """Logic at the fleet's logic rate: boot, modes, timers, failsafes, target row."""
        self.now_us = now_us
        if not self._powered():
            return
        self._boot()
        if self.booted:
            self._read_mode_switch()
            self._show_prearm_failures()
        self._land_detector()
        self._failsafe_gcs()
        self._fence()
        self._auto_disarm()
        if self.armed:
            self.consumed_mah += 12.0 * 1000.0 / 3600.0 * dt_us * 1e-6
        self._write_target()

    def _boot(self) -> None:
        """Boot events due now (ready, GPS fix, EKF origin, EKF using GPS), then texts."""
        times = self.boot_times()

        def due(at_s: float) -> bool:     # whole microseconds: 41.7 s is due at 41.7 s
            return self.uptime_us >= round(at_s * 1e6)
        if not self.booted and due(times.ready_s):
            self._on_ready()
        if self.booted and not self.gps_ok and due(times.gps_s):
            self.gps_ok = True
        if self.gps_ok and not self.origin_set and due(times.origin_s):
            self.origin_set = True
            self.home_ned_m = self._pos().copy()
            self.home_set = True
            self._send_home_and_origin()
        if self.origin_set and not self.ekf_ok and due(times.ekf_s):
            self.ekf_ok = True
        for key, (at_s, severity, text) in enumerate(self._boot_texts(times)):
            if due(at_s) and key not in self._boot_done:
                self._boot_done.add(key)
                self.text(severity, text)

    def _on_ready(self) -> None:
        """init_ardupilot done: "ArduPilot Ready", INITIAL_MODE, mode switch reset."""
        self.booted = True
        if self.boot.read_mode_switch_at_ready:
            initial = CopterMode.parse(self.params["INITIAL_MODE"])
            self.set_mode(initial if initial is not None else CopterMode.STABILIZE)
            self.mode_switch.reset()

    def _boot_texts(self, times: boot_profiles.BootTimes) -> list[tuple[float, int, str]]:
        """(time s, severity, text) of every boot STATUSTEXT, in a fixed order."""
        out = [(at, sev, txt) for at, sev, txt in self.boot.early_texts]
        out += [(times.ready_s + at, sev, txt) for at, sev, txt in self.boot.ready_texts]
        if self.boot.texts_at_origin:
            field_m = round(self.origin.alt_amsl_m)
            out += [(times.gps_s, Severity.INFO, "GPS 1: probing for u-blox at 230400 baud"),
                    (times.gps_s, Severity.INFO, "GPS 1: detected u-blox"),
                    (times.origin_s, Severity.INFO, "EKF3 IMU0 origin set"),
                    (times.origin_s, Severity.INFO, f"Field Elevation Set: {field_m}m"),
                    (times.origin_s + 0.2, Severity.INFO, "EKF3 IMU1 origin set"),
                    (times.ekf_s, Severity.INFO, "EKF3 IMU0 is using GPS"),
                    (times.ekf_s, Severity.INFO, "EKF3 IMU1 is using GPS")]
        else:
            out.append((times.ekf_s, Severity.INFO, "EKF3 IMU0 is using GPS"))
        return out

    def _mode_switch_position(self) -> int | None:
        """Position 0..5 of the FLTMODE_CH switch now, None without a (valid) channel."""
        chan = int(self.params["FLTMODE_CH"])
        if not 1 <= chan <= 16:
            return None
        return six_pos_position(self.rc.pwm(chan, self.params, self.now_us))

    def _read_mode_switch(self) -> None:
        """rc().read_mode_switch(): a debounced new position sets FLTMODE<pos+1>, silently."""
        position = self.mode_switch.update(self._mode_switch_position(), self.now_us)
        if position is None:
            return
        number = self.params[f"FLTMODE{position + 1}"]
        mode = CopterMode.parse(number)
        if mode is None:
            self.text(Severity.WARNING, f"No such mode {int(number)}")
            return
        self.set_mode(mode)

    def _land_detector(self) -> None:
        pos = self._pos()
        on_ground = pos[2] >= -0.02 and float(np.linalg.norm(self._vel())) < 0.15
        if not self.armed:
            self.land_complete = True
            self.touchdown_us = None
            return
        if self.takeoff_climb_us is not None and self.now_us >= self.takeoff_climb_us:
            self.land_complete = False
            self.touchdown_us = None
            return
        if on_ground and not self.land_complete and self.takeoff_climb_us is None:
            if self.touchdown_us is None:
                self.touchdown_us = self.now_us
            if self.now_us - self.touchdown_us >= LAND_DETECT_US:
                self.land_complete = True
                self.landed_since_us = self.now_us
        elif not on_ground and not self.land_complete:
            self.touchdown_us = None
        landing = self.mode == CopterMode.LAND or (
            self.mode in (CopterMode.RTL, CopterMode.SMART_RTL, CopterMode.AUTO_RTL)
            and self.rtl_phase == RtlPhase.LAND)
        if landing and on_ground and self.touchdown_us is None:
            self.touchdown_us = self.now_us
        if landing and self.touchdown_us is not None and \
                self.now_us - self.touchdown_us >= LAND_DISARM_US:
            self.land_complete = True
            self.disarm(force=True)

    def _auto_disarm(self) -> None:
        delay = self.params["DISARM_DELAY"]
        if not self.armed or delay <= 0 or not self.land_complete:
            self.landed_since_us = self.now_us
            return
        if self.takeoff_climb_us is not None:
            self.landed_since_us = self.now_us
            return
        if self.now_us - self.landed_since_us >= delay * 1e6:
            self.disarm(force=True)

    def _failsafe_gcs(self) -> None:
        action = int(self.params["FS_GCS_ENABLE"])
        if action == 0 or self.gcs_last_seen_us is None:
            return
        lost = self.now_us - self.gcs_last_seen_us > self.params["FS_GCS_TIMEOUT"] * 1e6
        if lost and not self.failsafe_gcs:
            self.failsafe_gcs = True
            if not self.armed:
                self.text(Severity.WARNING, "GCS Failsafe")
            elif self.land_complete:
                self.disarm(force=True)
                self.text(Severity.WARNING, "GCS Failsafe - Disarming")
            else:
                self.text(Severity.WARNING, "GCS Failsafe")
                self._failsafe_action({1: "RTL", 2: "RTL", 3: "SMARTRTL", 4: "SMARTRTL_LAND",
                                       5: "LAND", 6: "RTL", 7: "BRAKE_LAND"}.get(action, "RTL"))
        elif not lost and self.failsafe_gcs:
            self.failsafe_gcs = False
            self.text(Severity.WARNING, "GCS Failsafe Cleared")

    def _failsafe_action(self, action: str) -> None:
        if action == "LAND":
            self.set_mode(CopterMode.LAND)
        elif action in ("RTL", "SMARTRTL"):
            self.set_mode(CopterMode.RTL if action == "RTL" else CopterMode.SMART_RTL)
        elif action == "SMARTRTL_LAND":
            self.set_mode(CopterMode.SMART_RTL)
        elif action == "BRAKE_LAND":
            self.set_mode(CopterMode.BRAKE)

    def _fence(self) -> None:
        if not int(self.params["FENCE_ENABLE"]) or not self.home_set:
            if self.fence_breaches:
                self.fence_breaches = 0
            return
        ftype = int(self.params["FENCE_TYPE"])
        rel = self._pos() - self.home_ned_m
        checks = []
        if ftype & 1:
            checks.append((1, -float(rel[2]), self.params["FENCE_ALT_MAX"]))
        if ftype & 2:
            checks.append((2, math.hypot(rel[0], rel[1]), self.params["FENCE_RADIUS"]))
        new = 0
        for bit, value, limit in checks:
            if value >= limit:
                backup = self.fence_backup_m[bit]
                if not self.fence_breaches & bit or (backup and value >= backup):
                    new |= bit
                    self.fence_breaches |= bit
                    self.fence_backup_m[bit] = value + FENCE_BACKUP_M
            elif self.fence_breaches & bit:
                self.fence_breaches &= ~bit
                self.fence_backup_m[bit] = 0.0
        if not new:
            return
        names = [n for b, n in ((1, "Max Alt"), (2, "Circle")) if new & b]
        label = " and ".join(names) + (" fences" if len(names) > 1 else " fence")
        self.text(Severity.NOTICE, f"{label} breached")
        if not self.armed:
            return
        action = int(self.params["FENCE_ACTION"])
        if action == 0:
            return
        if self.land_complete:
            self.disarm(force=True)
            return
        if action == 2:
            self.set_mode(CopterMode.LAND)
        elif action == 4:
            self.set_mode(CopterMode.BRAKE)
        elif action == 3:
            self.set_mode(CopterMode.SMART_RTL)
        elif self.mode not in (CopterMode.RTL, CopterMode.LAND):
            self.set_mode(CopterMode.RTL)

    # ---- the dynamics target for this vehicle -------------------------------------------

    def _write_target(self) -> None:
        i = self.index
        tg = self.target
        vel, pos = np.zeros(3), np.full(3, np.nan)
        yaw, rate = math.nan, 0.0
        speed = self.params["WPNAV_SPEED"] / 100.0
        up = self.params["WPNAV_SPEED_UP"] / 100.0
        dn = self.params["WPNAV_SPEED_DN"] / 100.0
        airborne = self.armed and not self.land_complete
        if self.armed and self.takeoff_climb_us is not None:
            if self.now_us >= self.takeoff_climb_us:
                pos = self.hold_ned_m.copy()
                pos[2] = self.home_ned_m[2] - self.takeoff_alt_m
                up = self.params["PILOT_SPEED_UP"] / 100.0
                if abs(self._pos()[2] - pos[2]) < 0.1:
                    self._takeoff_done(pos)
        elif airborne:
            m = self.mode
            if m == CopterMode.GUIDED:
                vel, pos, yaw, rate, speed = self._guided_target(speed)
            elif m in (CopterMode.RTL, CopterMode.SMART_RTL, CopterMode.AUTO_RTL):
                vel, pos, speed, dn = self._rtl_target()
            elif m == CopterMode.LAND:
                pos, dn = self._land_target(self.hold_ned_m)
            else:
                vel, pos = self._brake_then_hold()
        tg.velocity_ned_m_s[i] = vel
        tg.position_ned_m[i] = pos
        tg.speed_limit_m_s[i] = speed
        tg.climb_limit_m_s[i] = up
        tg.descent_limit_m_s[i] = dn
        if math.isnan(yaw) and airborne and int(self.params["WP_YAW_BEHAVIOR"]) != 0:
            # Default auto-yaw: face the direction of travel once moving (WP_YAW_BEHAVIOR).
            v = self._vel()
            if math.hypot(v[0], v[1]) > 1.0 and rate == 0.0:
                yaw = math.atan2(v[1], v[0])
        tg.yaw_rad[i] = yaw
        tg.yaw_rate_rad_s[i] = rate

    def _takeoff_done(self, pos: np.ndarray) -> None:
        self.takeoff_climb_us = None
        self.hold_ned_m = pos.copy()
        if self.mode == CopterMode.GUIDED:
            self.guided = Guided(submode=GuidedSubmode.POS, pos_ned_m=pos.copy(),
                                 update_us=self.now_us, speed_xy_m_s=self.guided.speed_xy_m_s)

    def _guided_target(self, speed: float):
        g = self.guided
        timeout_us = self.params["GUID_TIMEOUT"] * 1e6
        timed_out = self.now_us - g.update_us > timeout_us
        if g.speed_xy_m_s is not None:
            speed = g.speed_xy_m_s
        nan3 = np.full(3, np.nan)
        if g.submode == GuidedSubmode.VEL:
            return (np.zeros(3) if timed_out else g.vel_ned_m_s), nan3, g.yaw_rad, \
                g.yaw_rate_rad_s, speed
        if g.submode == GuidedSubmode.ACCEL:
            if timed_out:
                return np.zeros(3), nan3, g.yaw_rad, g.yaw_rate_rad_s, speed
            g.vel_ned_m_s = g.vel_ned_m_s + g.acc_ned_m_s2 * 0.1
            g.vel_ned_m_s = np.clip(g.vel_ned_m_s, -30.0, 30.0)
            return g.vel_ned_m_s, nan3, g.yaw_rad, g.yaw_rate_rad_s, speed
        if g.submode == GuidedSubmode.POSVEL:
            ff = np.zeros(3) if timed_out else g.vel_ned_m_s
            if not timed_out:
                # The position target moves with the feed-forward velocity (ArduCopter
                # advances guided_pos_target by guided_vel_target each loop).
                g.pos_ned_m = g.pos_ned_m + g.vel_ned_m_s * 0.1
            return ff, g.pos_ned_m, g.yaw_rad, g.yaw_rate_rad_s, max(speed, float(
                np.linalg.norm(ff[:2])))
        if g.submode == GuidedSubmode.STOP:
            vel, pos = self._brake_then_hold()
            g.pos_ned_m = self.hold_ned_m
            return vel, pos, g.yaw_rad, g.yaw_rate_rad_s, speed
        return np.zeros(3), g.pos_ned_m, g.yaw_rad, g.yaw_rate_rad_s, speed

    def _brake_then_hold(self) -> tuple[np.ndarray, np.ndarray]:
        """Stop: command zero velocity until slow, then hold the position reached.

        ArduCopter aims at a stopping point computed from its own jerk/accel limits; a
        constant-deceleration guess would overshoot here because of the dead time, so the
        mock brakes first and pins the hold point where the vehicle actually stops.
        """
        if self.braking:
            if float(np.linalg.norm(self._vel())) < 0.1:
                self.braking = False
                self.hold_ned_m = self._pos().copy()
            else:
                return np.zeros(3), np.full(3, np.nan)
        return np.zeros(3), self.hold_ned_m

    def _land_target(self, xy: np.ndarray) -> tuple[np.ndarray, float]:
        alt = -float(self._pos()[2] - self.home_ned_m[2])
        if alt > self.params["LAND_ALT_LOW"] / 100.0:
            high = self.params["LAND_SPEED_HIGH"]
            speed = (high if high > 0 else self.params["WPNAV_SPEED_DN"]) / 100.0
        else:
            speed = self.params["LAND_SPEED"] / 100.0
        pos = np.array([xy[0], xy[1], self.home_ned_m[2] + 50.0])
        return pos, max(speed, 0.1)

    def _rtl_target(self):
        home = self.home_ned_m
        pos = self._pos()
        rtl_speed = self.params["RTL_SPEED"] or self.params["WPNAV_SPEED"]
        speed = rtl_speed / 100.0
        dn = self.params["WPNAV_SPEED_DN"] / 100.0
        ret_z = home[2] - self.rtl_alt_m
        if self.rtl_phase == RtlPhase.CLIMB:
            tgt = np.array([self.hold_ned_m[0], self.hold_ned_m[1], ret_z])
            if abs(pos[2] - ret_z) < 0.3:
                self._rtl_next(RtlPhase.RETURN)
            return np.zeros(3), tgt, speed, dn
        if self.rtl_phase == RtlPhase.RETURN:
            tgt = np.array([home[0], home[1], ret_z])
            if math.hypot(pos[0] - home[0], pos[1] - home[1]) < 0.5 and \
                    float(np.linalg.norm(self._vel())) < 0.3:
                self._rtl_next(RtlPhase.LOITER)
            return np.zeros(3), tgt, speed, dn
        if self.rtl_phase == RtlPhase.LOITER:
            tgt = np.array([home[0], home[1], ret_z])
            if self.now_us - self.rtl_phase_us >= self.params["RTL_LOIT_TIME"] * 1000:
                final = self.params["RTL_ALT_FINAL"] / 100.0
                self._rtl_next(RtlPhase.DESCEND if final > 0 else RtlPhase.LAND)
            return np.zeros(3), tgt, speed, dn
        if self.rtl_phase == RtlPhase.DESCEND:
            tgt = np.array([home[0], home[1], home[2] - self.params["RTL_ALT_FINAL"] / 100.0])
            return np.zeros(3), tgt, speed, dn
        tgt, dn = self._land_target(home)
        return np.zeros(3), tgt, speed, dn

    def _rtl_next(self, phase: RtlPhase) -> None:
        self.rtl_phase = phase
        self.rtl_phase_us = self.now_us


Vehicle._HANDLERS = {
    "HEARTBEAT": Vehicle._on_heartbeat,
    "COMMAND_LONG": Vehicle._on_command_long,
    "COMMAND_INT": Vehicle._on_command_int,
    "SET_MODE": Vehicle._on_set_mode,
    "PARAM_REQUEST_LIST": Vehicle._on_param_request_list,
    "PARAM_REQUEST_READ": Vehicle._on_param_request_read,
    "PARAM_SET": Vehicle._on_param_set,
    "SET_POSITION_TARGET_LOCAL_NED": Vehicle._on_set_position_target_local_ned,
    "SET_POSITION_TARGET_GLOBAL_INT": Vehicle._on_set_position_target_global_int,
    "REQUEST_DATA_STREAM": Vehicle._on_request_data_stream,
    "TIMESYNC": Vehicle._on_timesync,
    "FILE_TRANSFER_PROTOCOL": Vehicle._on_file_transfer_protocol,
    "SETUP_SIGNING": Vehicle._on_setup_signing,
    "RC_CHANNELS_OVERRIDE": Vehicle._on_rc_channels_override,
    "MISSION_REQUEST_LIST": Vehicle._on_mission_request_list,
    "MISSION_REQUEST_INT": Vehicle._on_mission_request_int,
    "MISSION_REQUEST": Vehicle._on_mission_request,
}


_SENSOR_BUILDERS: dict[int, Callable[[Vehicle, codec.Packer], bytes | None]] = {
    27: Vehicle._b_raw_imu, 116: Vehicle._b_scaled_imu2, 29: Vehicle._b_scaled_pressure,
    125: Vehicle._b_power_status, 152: Vehicle._b_meminfo, 165: Vehicle._b_hwstatus,
    42: Vehicle._b_mission_current, 62: Vehicle._b_nav_controller_output,
    65: Vehicle._b_rc_channels, 36: Vehicle._b_servo_output_raw, 163: Vehicle._b_ahrs,
    164: Vehicle._b_simstate, 178: Vehicle._b_ahrs2, 168: Vehicle._b_wind,
    241: Vehicle._b_vibration, 136: Vehicle._b_terrain_report,
}


def _dcm(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Body-to-NED rotation matrix of 3-2-1 Euler angles (ArduPilot's from_euler)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([[cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
                     [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
                     [-sp, sr * cp, cr * cp]])


def _isa_pressure_pa(alt_amsl_m: float) -> float:
    """ISA pressure at an altitude (troposphere), as SITL's baro (AP_Baro SimpleAtmosphere)."""
    h = min(max(alt_amsl_m, -1000.0), 11000.0) if math.isfinite(alt_amsl_m) else 0.0
    return 101325.0 * (1.0 - 2.25577e-5 * h) ** 5.25588


def _isa_temp_c(alt_amsl_m: float) -> float:
    h = min(max(alt_amsl_m, -1000.0), 11000.0) if math.isfinite(alt_amsl_m) else 0.0
    return 15.0 - 0.0065 * h


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


def _rotate_body(yaw_rad: float) -> np.ndarray:
    """2x2 rotation from body forward/right to north/east."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s], [s, c]])
