"""What a careful ground-control script does with one autopilot, with typed failures.

Sequence (:meth:`VehicleClient.prepare`), the way ArduPilot's autotest (``wait_ready_to_arm``) and
MAVSDK's health checks do it:

1. wait for the autopilot's HEARTBEAT; request the streams with SET_MESSAGE_INTERVAL (each ACKed);
2. wait until the EKF has an origin and a position: ArduPilot streams GLOBAL_POSITION_INT with
   lat = lon = alt = 0 from boot for ~20 s, and a zero position is never taken for a position;
   then for the pre-arm bit of SYS_STATUS, where it is reported;
3. GUIDED (DO_SET_MODE), confirmed to *hold* for ``mode_hold_s`` and two HEARTBEATs, re-sent when
   the autopilot switches away (ArduCopter reads its flight-mode RC channel once after boot and
   silently overrides a mode set earlier);
4. arm (retried while the autopilot says "Arm: ..." until ``arm_timeout_s``), take off
   (NAV_TAKEOFF) and wait for the altitude; a mode change during the climb is undone.

A vehicle already armed, in GUIDED and airborne (a planner restarted mid-run) skips straight to the
mission. Every refusal raises :class:`CommandRejected` with the COMMAND_ACK and the autopilot's
recent STATUSTEXTs; every wait that runs out raises :class:`LinkTimeout` naming what was awaited
and what the client last saw.

Waits are generators: each ``yield`` hands control back to the driver, which lets time pass (one
lockstep tick of the bundled mocks, or a short select in real time) and pumps the links, so the
same code holds in lockstep, speed-up and real time, and several vehicles prepare concurrently.
Timeouts run on the autopilot's own clock (``time_boot_ms`` of its SYSTEM_TIME and position
messages), so they mean the same at any speed-up; a wall-clock silence limit catches an autopilot
that stops sending or freezes.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.sitl.mavlink import codec, signing
from bridge.sitl.mavlink.link import MavLink

# ArduCopter's custom_mode numbers: the one mode enum, the mock's (ArduCopter/mode.h, Mode::Number)
from mock_autopilot.modes import CopterMode

#: Wall seconds the autopilot's clock is watched before its rate is judged (see clock_rate).
_CLOCK_WINDOW_WALL_S = 3.0
#: Wall seconds after first sight during which the rate's start point may move to a fresher sample.
_CLOCK_ANCHOR_WALL_S = 1.0


class VehicleError(RuntimeError):
    """Base of the client's typed failures."""


class LinkTimeout(VehicleError):
    """Something awaited from the autopilot did not come within the timeout.

    Attributes:
        what: what was awaited; timeout_s: how long (clock seconds); last: last relevant message or None.
    """

    def __init__(self, what: str, timeout_s: float, last=None) -> None:
        self.what, self.timeout_s, self.last = what, timeout_s, last
        super().__init__(f"timed out after {timeout_s:g} s waiting for {what}" + (f" (last: {last})" if last else ""))


class CommandRejected(VehicleError):
    """The autopilot answered a command with a non-zero MAV_RESULT.

    Attributes:
        command: MAV_CMD id; ack: the COMMAND_ACK message; result: its MAV_RESULT;
        statustext: the autopilot's STATUSTEXTs received around it (e.g. "Arm: Need Position Estimate").
    """

    def __init__(self, command: int, ack, statustext: list[str]) -> None:
        self.command, self.ack, self.statustext = command, ack, statustext
        self.result = int(ack.result)
        name = mavlink.enums["MAV_CMD"].get(command)
        res = mavlink.enums["MAV_RESULT"].get(self.result)
        super().__init__(f"{name.name if name else command} rejected: "
                         f"{res.name if res else self.result}" + (f" {statustext}" if statustext else ""))


@dataclass(frozen=True)
class ClientConfig:
    """Timeouts and geometry of one vehicle client.

    Timeouts are seconds of the autopilot's own clock (its ``time_boot_ms``), so a cold boot takes
    the same timeout whatever the autopilot's speed-up; ``silence_timeout_s`` alone is wall time: an
    autopilot that sends nothing at all for that long is dead or frozen.
    """

    heartbeat_timeout_s: float = 10.0
    command_timeout_s: float = 5.0
    arm_timeout_s: float = 90.0
    takeoff_timeout_s: float = 60.0
    takeoff_altitude_m: float = 10.0
    telemetry_rate_hz: float = 2.0
    position_source: str = "local"  # local: LOCAL_POSITION_NED; global: GLOBAL_POSITION_INT via origin
    origin: codec.GeoOrigin = codec.GeoOrigin()
    ready_timeout_s: float = 180.0  # EKF origin and a position after boot (real SITL: ~20 s)
    mode_hold_s: float = 1.0  # GUIDED must hold this long before the client relies on it
    mode_retries: int = 5  # DO_SET_MODE re-sent this often when the autopilot switches away
    silence_timeout_s: float = 10.0  # wall seconds without any message = autopilot gone
    clock_rate_hz: float = 1.0  # SYSTEM_TIME stream: the autopilot's clock (10 Hz paces real-time missions)
    #: wall seconds a wait lasts at least before it times out: an autopilot running at 10x makes a
    #: 5 s command timeout half a wall second, shorter than a loaded machine's pause (0 in lockstep)
    min_wait_wall_s: float = 0.0
    #: wall seconds the first HEARTBEAT is waited for at least: a process starts in wall time,
    #: whatever its speed-up (a mock started just before the run took over 2 wall s on a loaded
    #: machine; 10 s at 10x is one wall second)
    heartbeat_wall_s: float = 0.0

    @classmethod
    def from_scenario(cls, scenario, origin: codec.GeoOrigin) -> "ClientConfig":
        """The client settings of a scenario's ``sitl:`` section (one place for engine and ``survnet plan``)."""
        s = scenario.sitl
        return cls(s.heartbeat_timeout_s, s.command_timeout_s, s.arm_timeout_s, s.takeoff_timeout_s,
                   scenario.uav.altitude_m, s.telemetry_rate_hz, s.resolved_position_source, origin,
                   ready_timeout_s=s.boot_timeout_s, clock_rate_hz=10.0 if s.external else 1.0,
                   min_wait_wall_s=2.0 if s.external else 0.0,
                   heartbeat_wall_s=s.heartbeat_timeout_s if s.external else 0.0)


class VehicleClient:
    """One planner's view of its own autopilot, from that autopilot's telemetry only.

    Args:
        link: the autopilot link.
        clock: current time in seconds (simulated in lockstep); used until the autopilot's own
            clock is known.
        config: timeouts, streams, geodetic origin.
    """

    def __init__(self, link: MavLink, clock: Callable[[], float], config: ClientConfig) -> None:
        self.link = link
        self.clock = clock
        self.cfg = config
        self.target_system = 1
        self.heartbeat = None
        self.armed = False
        self.mode: int | None = None
        self.position_ned_m = np.full(3, np.nan)  # float32-valued, field-origin NED
        self.velocity_ned_m_s = np.full(3, np.nan)
        self.position_time_ms = -1
        self.statustext: deque[str] = deque(maxlen=20)
        self.n_heartbeats = 0
        self.home_known = False  # HOME_POSITION or GPS_GLOBAL_ORIGIN seen (EKF has an origin)
        self.prearm_ok: bool | None = None  # SYS_STATUS pre-arm bit; None = not reported
        self.boot_ms = -1  # the autopilot's own clock (latest time_boot_ms seen)
        # (engine clock, autopilot clock, wall clock) at the start of the clock-rate window
        self._sync0: tuple[float, float, float] | None = None
        self._first_sight_wall = 0.0
        self._anchoring = True  # the start point may still move (_anchor_clock)
        self.last_rx_wall = time.monotonic()
        self.last_rx_clock = clock()  # engine clock when anything last arrived (the mission watchdog)
        self._n_text = 0  # STATUSTEXTs received so far (to pick those that came with an ACK)
        self._acks: deque = deque(maxlen=50)

    # -- telemetry -----------------------------------------------------------------------------
    def handle(self, msgs: list) -> None:
        """Fold messages from the autopilot into the client's state."""
        for m in msgs:
            t = m.get_type()
            if m.get_srcSystem() != self.target_system and self.heartbeat is not None:
                continue
            boot_ms = getattr(m, "time_boot_ms", None)
            if boot_ms is not None and t != "SET_POSITION_TARGET_LOCAL_NED":
                self.boot_ms = max(self.boot_ms, int(boot_ms))
                if self._anchoring:
                    self._anchor_clock()
            if t == "HEARTBEAT":
                if m.type in (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER):
                    continue
                self.heartbeat = m
                self.n_heartbeats += 1
                self.target_system = m.get_srcSystem()
                self.armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                self.mode = int(m.custom_mode)
            elif t == "LOCAL_POSITION_NED" and self.cfg.position_source == "local":
                self.position_ned_m = np.array([m.x, m.y, m.z], dtype=np.float64)
                self.velocity_ned_m_s = np.array([m.vx, m.vy, m.vz], dtype=np.float64)
                self.position_time_ms = int(m.time_boot_ms)
            elif t == "GLOBAL_POSITION_INT" and self.cfg.position_source == "global":
                if m.lat == 0 and m.lon == 0:
                    continue  # ArduPilot streams zeros until its EKF has an origin: not a position
                xy = codec.global_to_field_xy(m.lat, m.lon, self.cfg.origin)
                z = -(m.alt / 1000.0 - self.cfg.origin.alt_m)
                self.position_ned_m = np.array([xy[0], xy[1], z])
                self.velocity_ned_m_s = np.array([m.vx, m.vy, m.vz], dtype=np.float64) / 100.0
                self.position_time_ms = int(m.time_boot_ms)
            elif t in ("HOME_POSITION", "GPS_GLOBAL_ORIGIN"):
                self.home_known = True
            elif t == "SYS_STATUS":
                # ArduPilot marks the pre-arm bit present always, enabled only while some arming
                # check is on (ARMING_CHECK != 0), and healthy when armed or the checks pass
                # (GCS::update_sensor_status_flags): with the checks off it is never healthy, and
                # nothing is to be waited for
                bit = mavlink.MAV_SYS_STATUS_PREARM_CHECK
                enabled = m.onboard_control_sensors_present & m.onboard_control_sensors_enabled & bit
                self.prearm_ok = bool(m.onboard_control_sensors_health & bit) if enabled else None
            elif t == "COMMAND_ACK":
                self._acks.append(m)
            elif t == "STATUSTEXT":
                self.statustext.append(str(m.text))
                self._n_text += 1

    def _anchor_clock(self) -> None:
        """The start point of :meth:`clock_rate`: the freshest clock sample of the first second.

        A time_boot_ms is never newer than its arrival, but it can be much older: a message that
        waited in the socket while the engine was busy, or one of a burst an autopilot sends when it
        catches up after a stall (the mock steps its missed simulated time at once). Taking the
        first sample read 13-16x for a mock at 10x on a loaded machine. Of the samples of the first
        :data:`_CLOCK_ANCHOR_WALL_S`, the one whose clock is furthest ahead of the engine's is the
        least delayed; the window is then measured from it.
        """
        engine_s, boot_s, wall = self.clock(), self.boot_ms / 1000.0, time.monotonic()
        if self._sync0 is None:
            self._sync0, self._first_sight_wall = (engine_s, boot_s, wall), wall
        elif wall - self._first_sight_wall >= _CLOCK_ANCHOR_WALL_S:
            self._anchoring = False
        elif boot_s - engine_s > self._sync0[1] - self._sync0[0]:
            self._sync0 = (engine_s, boot_s, wall)

    def pump(self, events: int | None = None) -> list:
        """Read the link and fold in what arrived (``events``: see :meth:`MavLink.poll`)."""
        msgs = self.link.poll(events=events) if events is not None else self.link.poll()
        if msgs:
            self.last_rx_wall = time.monotonic()
            self.last_rx_clock = self.clock()
        self.handle(msgs)
        return msgs

    def autopilot_now(self) -> float:
        """Seconds on the autopilot's own clock (time_boot_ms), or the engine clock until it is known."""
        if self.boot_ms < 0:
            return self.clock()
        return self.boot_ms / 1000.0

    def clock_rate(self) -> float | None:
        """Autopilot seconds per engine second since its clock was first seen (None: too early to tell;
        the start point: :meth:`_anchor_clock`).

        1.0 when the engine's idea of the autopilot's speed-up (``sitl.speedup``) is right.
        """
        if self._sync0 is None:
            return None
        dt_engine = self.clock() - self._sync0[0]
        # The first clock read can be a message that waited in the socket while the engine was busy
        # (connecting the others): its lag, ~0.1-0.2 wall s, is 1-2 vehicle s at 10x, so a window
        # of 5 engine s (0.5 wall s there) read 13-18x for a mock at 10x. 3 wall s keeps it < 7%.
        if dt_engine < 5.0 or time.monotonic() - self._sync0[2] < _CLOCK_WINDOW_WALL_S:
            return None
        return (self.boot_ms / 1000.0 - self._sync0[1]) / dt_engine

    @property
    def silent_s(self) -> float:
        """Wall seconds since anything arrived from the autopilot."""
        return time.monotonic() - self.last_rx_wall

    @property
    def altitude_m(self) -> float:
        """Height above the origin (m, up), NaN before the first position."""
        return float(-self.position_ned_m[2])

    @property
    def has_position(self) -> bool:
        """A real position fix has arrived (never the zeros streamed before the EKF origin)."""
        return self.position_time_ms >= 0

    def state(self) -> str:
        """One line of what the client last saw (for error messages)."""
        mode = _mode_name(self.mode)
        pos = (f"position ({self.position_ned_m[0]:.1f}, {self.position_ned_m[1]:.1f}, {self.altitude_m:.1f} m up)"
               if self.has_position else "no position yet")
        texts = f", last text {self.statustext[-1]!r}" if self.statustext else ""
        return (f"mode {mode}, {'armed' if self.armed else 'disarmed'}, {pos}, "
                f"autopilot time {self.autopilot_now():.1f} s{texts}")

    # -- waits ---------------------------------------------------------------------------------
    def _wait(self, done: Callable[[], bool], timeout_s: float, what: str, last=None) -> Iterator[None]:
        """Pump until ``done()``; ``timeout_s`` on the autopilot's clock, plus the wall-time silence limit."""
        start, wall_start = self.autopilot_now(), time.monotonic()
        while True:
            self.pump()
            if done():
                return
            if self.autopilot_now() - start > timeout_s and time.monotonic() - wall_start >= self.cfg.min_wait_wall_s:
                raise LinkTimeout(what, timeout_s, last() if last else self.state())
            if self.silent_s > self.cfg.silence_timeout_s:
                raise LinkTimeout(f"{what}: nothing from the autopilot for {self.silent_s:.0f} wall s",
                                  timeout_s, last() if last else self.state())
            yield

    def _step(self) -> Iterator[None]:
        """Hand control back once (time passes), then read the link."""
        yield
        self.pump()
        if self.silent_s > self.cfg.silence_timeout_s:
            raise LinkTimeout("any message from the autopilot", self.cfg.silence_timeout_s, self.state())

    def _pause(self, seconds: float) -> Iterator[None]:
        """Let ``seconds`` of autopilot time pass, pumping."""
        until = self.autopilot_now() + seconds
        while self.autopilot_now() < until:
            self.pump()
            if self.silent_s > self.cfg.silence_timeout_s:
                raise LinkTimeout("any message from the autopilot", self.cfg.silence_timeout_s, self.state())
            yield

    def wait_heartbeat(self) -> Iterator[None]:
        """Wait for the autopilot's HEARTBEAT (sets the target system).

        Its clock is not known yet: ``heartbeat_timeout_s`` runs on the engine's, and at least
        ``heartbeat_wall_s`` of wall time (see there)."""
        self.last_rx_wall = wall_start = time.monotonic()
        deadline = self.clock() + self.cfg.heartbeat_timeout_s
        while True:
            self.pump()
            if self.heartbeat is not None:
                return
            if self.clock() > deadline and time.monotonic() - wall_start >= self.cfg.heartbeat_wall_s:
                raise LinkTimeout("autopilot HEARTBEAT", self.cfg.heartbeat_timeout_s)
            yield

    def command(self, command: int, *params: float) -> Iterator[None]:
        """COMMAND_LONG ``command`` and wait for its COMMAND_ACK; MAV_RESULT != 0 raises CommandRejected."""
        p = list(params) + [0.0] * (7 - len(params))
        self._acks.clear()
        n_text = self._n_text
        self.link.send(mavlink.MAVLink_command_long_message(self.target_system, 1, command, 0, *p))
        ack = []

        def got() -> bool:
            while self._acks:
                a = self._acks.popleft()
                if a.command == command:
                    ack.append(a)
                    return True
            return False

        name = mavlink.enums["MAV_CMD"].get(command)
        yield from self._wait(got, self.cfg.command_timeout_s, f"COMMAND_ACK of {name.name if name else command}")
        if ack[0].result != mavlink.MAV_RESULT_ACCEPTED:
            new = min(self._n_text - n_text, len(self.statustext))
            raise CommandRejected(command, ack[0], list(self.statustext)[len(self.statustext) - new:])

    def request_streams(self) -> Iterator[None]:
        """SET_MESSAGE_INTERVAL: own state at ``telemetry_rate_hz``, the autopilot's clock (SYSTEM_TIME)
        at ``clock_rate_hz`` and its pre-arm health (SYS_STATUS) at 1 Hz."""
        msg_id = (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED if self.cfg.position_source == "local"
                  else mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
        for mid, rate_hz in ((msg_id, self.cfg.telemetry_rate_hz),
                             (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, self.cfg.clock_rate_hz),
                             (mavlink.MAVLINK_MSG_ID_SYS_STATUS, 1.0)):
            yield from self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mid, int(round(1e6 / rate_hz)))

    def wait_ready(self) -> Iterator[None]:
        """Wait until the EKF has an origin and a position (ArduPilot: ~20 s after a cold boot).

        A position counts only once it is real: LOCAL_POSITION_NED (sent only with an EKF
        position) or a non-zero GLOBAL_POSITION_INT. ArduPilot SITL reports a GPS position (about
        10 s of vehicle time) before its EKF has an origin (about 20 s), so the origin must be
        known too: HOME_POSITION or GPS_GLOBAL_ORIGIN (sent unasked when set; asked for with
        REQUEST_MESSAGE each second meanwhile). Then, if the autopilot reports its pre-arm state in
        SYS_STATUS, wait (within ``arm_timeout_s``) for the checks to pass.
        """
        asked = [-1e9]

        def ready() -> bool:
            if self.has_position and not self.home_known and self.autopilot_now() - asked[0] >= 1.0:
                asked[0] = self.autopilot_now()
                self.link.send(mavlink.MAVLink_command_long_message(
                    self.target_system, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                    mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0))
            return self.has_position and self.home_known

        yield from self._wait(ready, self.cfg.ready_timeout_s,
                              "an EKF origin (HOME_POSITION) and a real position (non-zero position telemetry)")
        try:
            yield from self._wait(lambda: self.prearm_ok is not False, self.cfg.arm_timeout_s, "pre-arm checks")
        except LinkTimeout:
            pass  # arming will be tried anyway and its refusal says why

    def set_mode(self, mode: CopterMode) -> Iterator[None]:
        """DO_SET_MODE (custom mode) and wait until the HEARTBEAT shows it."""
        yield from self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(mode))
        yield from self._wait(lambda: self.mode == int(mode), self.cfg.command_timeout_s, f"mode {mode.name}")

    def hold_mode(self, mode: CopterMode) -> Iterator[None]:
        """Set ``mode`` and confirm it holds for ``mode_hold_s`` (and two HEARTBEATs).

        ArduCopter reads its flight-mode RC channel shortly after boot and may silently override a
        mode set before that; whenever the HEARTBEAT shows another mode, DO_SET_MODE is sent again
        (up to ``mode_retries`` times).
        """
        for attempt in range(self.cfg.mode_retries + 1):
            yield from self.set_mode(mode)
            since, beats = self.autopilot_now(), self.n_heartbeats
            while self.mode == int(mode):
                if self.autopilot_now() - since >= self.cfg.mode_hold_s and self.n_heartbeats - beats >= 2:
                    return
                yield from self._step()
            self.statustext.append(f"survnet: mode {_mode_name(self.mode)} replaced {mode.name} "
                                   f"(attempt {attempt + 1}); setting {mode.name} again")
        raise LinkTimeout(f"mode {mode.name} to hold for {self.cfg.mode_hold_s:g} s "
                          f"({self.cfg.mode_retries + 1} attempts)", self.cfg.command_timeout_s, self.state())

    def arm(self) -> Iterator[None]:
        """Arm, retrying while the autopilot refuses ("Arm: ...", boot, EKF) until ``arm_timeout_s``."""
        start = self.autopilot_now()
        while True:
            try:
                yield from self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                break
            except CommandRejected as exc:
                retry = exc.result in (mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)
                if not retry or self.autopilot_now() - start > self.cfg.arm_timeout_s:
                    raise
                yield from self._pause(1.0)
        yield from self._wait(lambda: self.armed, self.cfg.command_timeout_s, "armed HEARTBEAT")

    def takeoff(self) -> Iterator[None]:
        """NAV_TAKEOFF to the configured altitude; wait until 95% of it is reached.

        If someone switches the mode away during the climb, GUIDED is set again and the climb
        finished (NAV_TAKEOFF again on the ground, else an upward velocity setpoint).
        """
        alt = self.cfg.takeoff_altitude_m
        yield from self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, alt)
        start = self.autopilot_now()
        while self.altitude_m < 0.95 * alt:
            if self.autopilot_now() - start > self.cfg.takeoff_timeout_s:
                raise LinkTimeout(f"altitude {alt:g} m", self.cfg.takeoff_timeout_s,
                                  f"altitude {self.altitude_m:.2f} m; {self.state()}")
            if self.mode != CopterMode.GUIDED and self.heartbeat is not None:
                yield from self.hold_mode(CopterMode.GUIDED)
                if not self.armed:
                    yield from self.arm()
                if not self.altitude_m >= 0.5:
                    yield from self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, alt)
                else:
                    self.send_velocity(np.array([0.0, 0.0, -1.0]))
            yield from self._step()

    @property
    def airborne(self) -> bool:
        """Armed, in GUIDED, and above half the takeoff altitude."""
        return (self.armed and self.mode == CopterMode.GUIDED
                and self.altitude_m >= 0.5 * self.cfg.takeoff_altitude_m)

    def prepare(self) -> Iterator[None]:
        """The whole pre-mission sequence (see module doc); resumes a vehicle already flying."""
        yield from self.wait_heartbeat()
        yield from self.setup_signing()
        yield from self.request_streams()
        yield from self.wait_ready()
        if self.airborne:
            return
        yield from self.hold_mode(CopterMode.GUIDED)
        if not self.armed:
            yield from self.arm()
        if self.mode != CopterMode.GUIDED:
            yield from self.hold_mode(CopterMode.GUIDED)
        yield from self.takeoff()

    def setup_signing(self) -> Iterator[None]:
        """MAVLink 2 signing of a link that has a key: SETUP_SIGNING while disarmed, then only signed
        frames are taken (``bridge.sitl.mavlink.signing.setup_autopilot``); nothing without a key."""
        try:
            yield from signing.setup_autopilot(self)
        except signing.SigningSetupError as exc:
            raise VehicleError(str(exc)) from None

    def land(self) -> Iterator[None]:
        """Switch to LAND and wait until disarmed (the autopilot disarms after touchdown)."""
        yield from self.set_mode(CopterMode.LAND)
        yield from self._wait(lambda: not self.armed, self.cfg.takeoff_timeout_s + 60.0, "disarm after landing",
                              last=lambda: f"altitude {self.altitude_m:.2f} m")

    # -- mission -------------------------------------------------------------------------------
    def send_velocity(self, velocity_ned_m_s, time_boot_ms: int = 0) -> bytes:
        """SET_POSITION_TARGET_LOCAL_NED, LOCAL_NED, type_mask 3527 (velocity only)."""
        return self.link.send_fields(codec.SETPOINT_CLASS,
                                     *codec.velocity_setpoint_args(time_boot_ms, self.target_system, velocity_ned_m_s))

    def send_mode(self, mode: CopterMode) -> None:
        """DO_SET_MODE ``mode``, not awaited (the caller watches the HEARTBEAT, or cannot wait)."""
        self.link.send(mavlink.MAVLink_command_long_message(
            self.target_system, 1, mavlink.MAV_CMD_DO_SET_MODE, 0,
            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(mode), 0, 0, 0, 0, 0))

    def send_heartbeat(self) -> None:
        """A GCS heartbeat (ArduPilot's GCS failsafe watches it)."""
        self.link.send_fields(mavlink.MAVLink_heartbeat_message, *codec.HEARTBEAT_GCS_ARGS)


def _mode_name(mode: int | None) -> str:
    if mode is None:
        return "unknown"
    try:
        return CopterMode(mode).name
    except ValueError:
        return str(mode)


def drive(tasks: list[Iterator[None]], tick: Callable[[], None], max_ticks: int = 10_000_000) -> None:
    """Run generator tasks to completion together; ``tick()`` lets time pass between rounds.

    An exception in one task propagates at once (the caller decides what a failure means).
    """
    live = list(tasks)
    for _ in range(max_ticks):
        live = [t for t in live if advance_task(t)]
        if not live:
            return
        tick()
    raise RuntimeError("drive: tasks did not finish")


def advance_task(task: Iterator[None]) -> bool:
    """One step of a generator task; False when it has finished."""
    try:
        next(task)
        return True
    except StopIteration:
        return False


def wait_for_clock_rates(clients: list[VehicleClient], tick: Callable[[], None], timeout_s: float = 10.0) -> None:
    """Pump ``clients`` (GCS heartbeats at 1 Hz of ``tick``'s 0.1 s) until each knows its
    autopilot's clock rate (:meth:`VehicleClient.clock_rate`) or ``timeout_s`` wall seconds pass:
    a start-up shorter than the rate's window (a fast-booting vehicle) waits here, hovering."""
    give_up, n = time.monotonic() + timeout_s, 0
    while any(c.clock_rate() is None for c in clients) and time.monotonic() < give_up:
        tick()
        n += 1
        for c in clients:
            c.pump()
            if n % 10 == 0:
                c.send_heartbeat()
