"""Boot profiles: how a vehicle comes up, on its own simulated clock.

Two profiles, chosen per fleet with ``MockFleet(..., boot="fast" | "ardupilot")`` or
``--boot``:

* ``fast`` (default for now): the mock's historical short boot for sweeps. HEARTBEAT BOOT
  for SIM_BOOT_TIME (1 s), then position estimate, EKF origin, home and arming together at
  SIM_EKF_TIME (2 s). No position messages before that, no flight-mode switch reading at boot.
* ``ardupilot``: what ArduCopter V4.7.0-dev SITL (quad, copter.parm defaults) shows a MAVLink
  client, measured on the real binary (docs/MOCK_AUTOPILOT.md, "Boot, measured"). Times in
  seconds of vehicle time since boot:

  ==========================  =====  ==================================================
  event                       time   what a client sees
  ==========================  =====  ==================================================
  boot (1st SERIAL0 client)   0      HEARTBEAT system_status BOOT; ARM -> "Arm: System not
                                     initialised"; streams ACKed but not sent yet
  SIM_BOOT_TIME               2.4    "ArduPilot Ready", INITIAL_MODE (STABILIZE) set, status
                                     STANDBY, streams start, GLOBAL_POSITION_INT all zeros
  SIM_BOOT_TIME + 0.2         2.6    flight-mode switch read (FLTMODE_CH, 200 ms debounce):
                                     SIM_RCIN5 1800 -> FLTMODE6 = STABILIZE, silently
  SIM_BOOT_TIME + 2.0         4.4    "EKF3 IMU0/1 initialised", "AHRS: EKF3 active"
  SIM_BOOT_TIME + 3.35        5.75   tilt / yaw alignment texts, EKF_STATUS flags 0xa7
  SIM_GPS_TIME                10.2   "GPS 1: detected u-blox", GPS_RAW_INT 3D fix,
                                     GLOBAL_POSITION_INT real (AHRS falls back to GPS)
  SIM_ORIGIN_TIME             20.0   "EKF3 IMU0 origin set", HOME_POSITION and
                                     GPS_GLOBAL_ORIGIN sent unasked on every link
  SIM_ARM_TIME                22.5   sensor pre-arm checks pass: modes without GPS arm
  SIM_EKF_TIME                41.7   "EKF3 IMU0 is using GPS": LOCAL_POSITION_NED starts,
                                     EKF flags 0x33f, GUIDED/LOITER/... can arm
  ==========================  =====  ==================================================

The times are parameters (PARAM_SET / ``--set``), so a sweep can shorten a realistic boot.
A time of 0 for SIM_GPS_TIME, SIM_ORIGIN_TIME or SIM_ARM_TIME means "at SIM_EKF_TIME" (the
fast profile's defaults). Events never run out of order: GPS <= origin <= EKF.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot.modes import CopterMode, Severity


@dataclass(frozen=True)
class BootProfile:
    """One way of booting: parameter defaults plus what is visible before the EKF is up."""

    name: str
    #: SIM_* timing defaults (vehicle seconds) this profile puts under any user values.
    param_defaults: dict[str, float]
    #: (offset from boot s, severity, text) STATUSTEXTs before "ArduPilot Ready".
    early_texts: tuple[tuple[float, int, str], ...] = ()
    #: (offset from SIM_BOOT_TIME s, severity, text) STATUSTEXTs after it.
    ready_texts: tuple[tuple[float, int, str], ...] = ()
    #: Power up only when SERIAL0 gets its first client, as SITL does; until then the
    #: vehicle sends and reads nothing and its clock (time_boot_ms) does not run.
    wait_for_serial0: bool = False
    #: Stream nothing but HEARTBEAT before "ArduPilot Ready" (ArduPilot's scheduler is not
    #: running yet; SET_MESSAGE_INTERVAL is still ACKed).
    streams_wait_for_ready: bool = False
    #: Before SIM_GPS_TIME there is no GPS at all: GLOBAL_POSITION_INT streams lat = lon =
    #: alt = 0 (ArduPilot's stale, never-set location) instead of being held back,
    #: GPS_RAW_INT has no fix and SYS_STATUS has no GPS sensor bit.
    no_gps_before_fix: bool = False
    #: Read the flight-mode switch at "ArduPilot Ready" (reset_mode_switch) and set
    #: INITIAL_MODE there; False = the switch counts as already read at power-up.
    read_mode_switch_at_ready: bool = False
    #: (end, texts): pre-arm failures shown while the sensors settle, end as an offset from
    #: SIM_BOOT_TIME in s (None = until SIM_ARM_TIME). Empty = "Need Position Estimate".
    settling_checks: tuple[tuple[float | None, tuple[str, ...]], ...] = ()
    #: EKF_STATUS_REPORT flags during alignment (after SIM_BOOT_TIME + offset s).
    ekf_align_flags: tuple[tuple[float, int], ...] = ()
    #: Send ArduPilot's GPS / origin / "is using GPS" texts (fast: only "is using GPS").
    texts_at_origin: bool = False


FAST = BootProfile(
    name="fast",
    param_defaults={"SIM_BOOT_TIME": 1.0, "SIM_GPS_TIME": 0.0, "SIM_ORIGIN_TIME": 0.0,
                    "SIM_ARM_TIME": 0.0, "SIM_EKF_TIME": 2.0},
    ready_texts=((0.0, Severity.INFO, "ArduCopter V4.7.0-dev (mock_autopilot)"),
                 (0.0, Severity.INFO, "Frame: QUAD/X")),
)

#: Offsets from "ArduPilot Ready" (s), measured (see module doc).
EKF3_INIT_AFTER_READY_S = 2.0
EKF3_ALIGNED_AFTER_READY_S = 3.35
MODE_SWITCH_DEBOUNCE_S = 0.2

ARDUPILOT = BootProfile(
    name="ardupilot",
    param_defaults={"SIM_BOOT_TIME": 2.4, "SIM_GPS_TIME": 10.2, "SIM_ORIGIN_TIME": 20.0,
                    "SIM_ARM_TIME": 22.5, "SIM_EKF_TIME": 41.7},
    early_texts=((0.1, Severity.DEBUG, "RCInput: decoding UDP (Pulses)"),
                 (0.2, Severity.INFO, "Calibrating barometer"),
                 (1.8, Severity.INFO, "Barometer 1 calibration complete"),
                 (1.8, Severity.INFO, "Barometer 2 calibration complete")),
    ready_texts=((0.0, Severity.INFO, "ArduPilot Ready"),
                 (0.0, Severity.INFO, "AHRS: DCM active"),
                 (0.3, Severity.INFO, "RC7: SaveWaypoint LOW"),
                 (EKF3_INIT_AFTER_READY_S, Severity.INFO, "EKF3 IMU0 initialised"),
                 (EKF3_INIT_AFTER_READY_S, Severity.INFO, "EKF3 IMU1 initialised"),
                 (EKF3_INIT_AFTER_READY_S, Severity.INFO, "AHRS: EKF3 active"),
                 (EKF3_ALIGNED_AFTER_READY_S, Severity.INFO, "EKF3 IMU0 tilt alignment complete"),
                 (EKF3_ALIGNED_AFTER_READY_S, Severity.INFO, "EKF3 IMU1 tilt alignment complete"),
                 (EKF3_ALIGNED_AFTER_READY_S + 0.1, Severity.INFO,
                  "EKF3 IMU0 MAG0 initial yaw alignment complete"),
                 (EKF3_ALIGNED_AFTER_READY_S + 0.1, Severity.INFO,
                  "EKF3 IMU1 MAG0 initial yaw alignment complete")),
    wait_for_serial0=True,
    streams_wait_for_ready=True,
    no_gps_before_fix=True,
    read_mode_switch_at_ready=True,
    settling_checks=(
        (EKF3_INIT_AFTER_READY_S, ("Accels inconsistent", "EKF attitude is bad",
                                   "AHRS: not using configured AHRS type")),
        (EKF3_ALIGNED_AFTER_READY_S, ("Accels inconsistent", "EKF attitude is bad",
                                      "AHRS: EKF3 still initialising")),
        (10.1, ("Accels inconsistent",)),
        (None, ("Gyros inconsistent",)),
    ),
    ekf_align_flags=((0.0, 0x0400), (EKF3_ALIGNED_AFTER_READY_S, 0x00A7)),
    texts_at_origin=True,
)

PROFILES: dict[str, BootProfile] = {p.name: p for p in (FAST, ARDUPILOT)}


def profile(name_or_profile: "str | BootProfile") -> BootProfile:
    """The profile for a name ("fast", "ardupilot") or a profile itself; ValueError otherwise."""
    if isinstance(name_or_profile, BootProfile):
        return name_or_profile
    try:
        return PROFILES[str(name_or_profile).lower()]
    except KeyError:
        raise ValueError(f"boot profile must be one of {sorted(PROFILES)}, "
                         f"got {name_or_profile!r}") from None


@dataclass(frozen=True)
class BootTimes:
    """The effective event times (s since boot) from the parameters, in causal order."""

    ready_s: float
    gps_s: float
    origin_s: float
    arm_s: float
    ekf_s: float

    @classmethod
    def from_params(cls, params) -> "BootTimes":
        ready = max(float(params["SIM_BOOT_TIME"]), 0.0)
        ekf = max(float(params["SIM_EKF_TIME"]), ready)

        def opt(name: str) -> float:
            v = float(params.get(name, 0.0))
            return v if v > 0.0 else ekf
        gps = min(max(opt("SIM_GPS_TIME"), ready), ekf)
        origin = min(max(opt("SIM_ORIGIN_TIME"), gps), ekf)
        arm = max(opt("SIM_ARM_TIME"), ready)
        return cls(ready, gps, origin, arm, ekf)


class BootSequence:
    """Mixed into :class:`mock_autopilot.vehicle.Vehicle`: power-up and the boot events of
    its profile (``self.boot``) on the vehicle's own clock."""

    def _powered(self) -> bool:
        """True once powered up; SITL starts when SERIAL0 gets its first client (whose
        bytes it then reads), so the mock powers up at that moment."""
        if self.boot_us is None and self.channels[0].active:
            self.boot_us = self.now_us
        return self.boot_us is not None

    def boot_times(self) -> BootTimes:
        return BootTimes.from_params(self.params)

    def _ready_us(self) -> int:
        return int(self.boot_times().ready_s * 1e6)

    def _boot(self) -> None:
        """Boot events due now (ready, GPS fix, EKF origin, EKF using GPS), then texts."""
        if self._boot_complete:
            return  # every event and text is out; nothing resets them (there is no reboot)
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
        texts = self._boot_texts(times)
        for key, (at_s, severity, text) in enumerate(texts):
            if due(at_s) and key not in self._boot_done:
                self._boot_done.add(key)
                self.text(severity, text)
        self._boot_complete = self.ekf_ok and len(self._boot_done) == len(texts)

    def _on_ready(self) -> None:
        """init_ardupilot done: "ArduPilot Ready", INITIAL_MODE, mode switch reset."""
        self.booted = True
        if self.boot.streams_wait_for_ready:
            # Streams asked for while booting start now (measured: the first
            # GLOBAL_POSITION_INT comes with "ArduPilot Ready"), HEARTBEAT keeps its beat.
            for ch in self.channels:
                ch.restart_streams(self.now_us, keep=frozenset({mavlink2.MAVLINK_MSG_ID_HEARTBEAT}))
        if self.boot.read_mode_switch_at_ready:
            initial = CopterMode.parse(self.params["INITIAL_MODE"])
            self.set_mode(initial if initial is not None else CopterMode.STABILIZE)
            self.mode_switch.reset()

    def _boot_texts(self, times: BootTimes) -> list[tuple[float, int, str]]:
        """(time s, severity, text) of every boot STATUSTEXT, in a fixed order."""
        out = [(at, sev, txt) for at, sev, txt in self.boot.early_texts]
        out += [(times.ready_s + at, sev, txt) for at, sev, txt in self.boot.ready_texts]
        if self.boot.texts_at_origin:
            field_m = round(self.origin.alt_m)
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
