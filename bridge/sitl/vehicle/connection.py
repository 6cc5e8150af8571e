"""Connection and clock: the link, the autopilot's own clock, waits on that clock, and commands.

Waits are generators: each ``yield`` hands control back to the driver, which lets time pass (one
lockstep tick of the bundled mocks, or a short select in real time) and pumps the links, so the
same code holds in lockstep, speed-up and real time, and several vehicles prepare concurrently.
Timeouts run on the autopilot's own clock (``time_boot_ms`` of its SYSTEM_TIME and position
messages), so they mean the same at any speed-up; a wall-clock silence limit catches an autopilot
that stops sending or freezes. While a setpoint stream runs (:mod:`.offboard`), every wait keeps it
going: PX4 leaves OFFBOARD about a second after its last setpoint.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterator

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.models.operations import flies_operation, px4_params
from bridge.sitl.mavlink import codec
from bridge.sitl.mavlink.link import MavLink
from bridge.sitl.vehicle.errors import CommandRejected, LinkTimeout
from mock_autopilot.geodesy import GeoOrigin

#: Wall seconds the autopilot's clock is watched before its rate is judged (see clock_rate).
_CLOCK_WINDOW_WALL_S = 3.0
#: Wall seconds after first sight during which the rate's start point may move to a fresher sample.
_CLOCK_ANCHOR_WALL_S = 1.0


#: COMMAND_LONGs sent at most per command over UDP (TCP does not lose them)
UDP_COMMAND_SENDS = 3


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
    origin: GeoOrigin = GeoOrigin()
    ready_timeout_s: float = 180.0  # EKF origin and a position after boot (real SITL: ~20 s)
    mode_hold_s: float = 1.0  # the mission mode must hold this long before the client relies on it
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
    setpoint_rate_hz: float = 2.0  # velocity setpoints re-sent this often (the profile may ask for more)
    battery_rate_hz: float = 0.0  # BATTERY_STATUS streamed this often (an operation's relief reads it); 0: not asked
    #: (firmware, name, value): parameters set at start-up on the autopilots of that firmware (an
    #: operation's PX4 battery simulator, :func:`bridge.sitl.autopilots.operation_params`)
    params: tuple[tuple[str, str, float], ...] = ()

    @classmethod
    def from_scenario(cls, scenario, origin: GeoOrigin) -> "ClientConfig":
        """The client settings of a scenario's ``sitl:`` section (one place for engine and ``survnet plan``)."""
        s = scenario.sitl
        return cls(s.heartbeat_timeout_s, s.command_timeout_s, s.arm_timeout_s, s.takeoff_timeout_s,
                   scenario.uav.altitude_m, s.telemetry_rate_hz, s.resolved_position_source, origin,
                   ready_timeout_s=s.boot_timeout_s, clock_rate_hz=10.0 if s.external else 1.0,
                   min_wait_wall_s=2.0 if s.external else 0.0,
                   heartbeat_wall_s=s.heartbeat_timeout_s if s.external else 0.0,
                   setpoint_rate_hz=s.setpoint_rate_hz,
                   battery_rate_hz=1.0 if flies_operation(scenario) else 0.0,
                   params=startup_params(scenario))


def startup_params(scenario) -> tuple[tuple[str, str, float], ...]:
    """``ClientConfig.params`` of a scenario: its operation's PX4 parameters (ArduPilot's come with
    its defaults file or the mock's overrides, :func:`bridge.sitl.autopilots.operation_params`)."""
    return tuple(("px4", k, v) for k, v in px4_params(scenario).items())


class Connection:
    """The link and the autopilot's clock (a part of :class:`~bridge.sitl.vehicle.client.VehicleClient`).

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
        self.boot_ms = -1  # the autopilot's own clock (latest time_boot_ms seen)
        # (engine clock, autopilot clock, wall clock) at the start of the clock-rate window
        self._sync0: tuple[float, float, float] | None = None
        self._first_sight_wall = 0.0
        self._anchoring = True  # the start point may still move (_anchor_clock)
        self.last_rx_wall = time.monotonic()
        self.last_rx_clock = clock()  # engine clock when anything last arrived (the mission watchdog)
        self._acks: deque = deque(maxlen=50)

    def _see_clock(self, boot_ms: int) -> None:
        self.boot_ms = max(self.boot_ms, int(boot_ms))
        if self._anchoring:
            self._anchor_clock()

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
        self.handle(msgs)  # the telemetry part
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
            self.keep_alive()  # the offboard part: its setpoint stream
            yield

    def _step(self) -> Iterator[None]:
        """Hand control back once (time passes), then read the link."""
        self.keep_alive()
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
            self.keep_alive()
            yield

    def wait_heartbeat(self) -> Iterator[None]:
        """Wait for the autopilot's HEARTBEAT (sets the target system and the firmware profile).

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
        """COMMAND_LONG ``command`` and wait for its COMMAND_ACK; MAV_RESULT != 0 raises CommandRejected.

        Over UDP the command goes up to :data:`UDP_COMMAND_SENDS` times within ``command_timeout_s``,
        ``confirmation`` counting the re-sends, as MAVLink's command protocol and MAVSDK do: a
        datagram (the command or its ACK) lost on a loaded machine failed a PX4 start-up."""
        p = list(params) + [0.0] * (7 - len(params))
        self._acks.clear()
        n_text = self._n_text
        ack = []

        def got() -> bool:
            while self._acks:
                a = self._acks.popleft()
                if a.command == command:
                    ack.append(a)
                    return True
            return False

        name = mavlink.enums["MAV_CMD"].get(command)
        what = f"COMMAND_ACK of {name.name if name else command}"
        sends = UDP_COMMAND_SENDS if self.link.datagram else 1
        for k in range(sends):
            self.link.send(mavlink.MAVLink_command_long_message(self.target_system, 1, command, k, *p))
            try:
                yield from self._wait(got, self.cfg.command_timeout_s / sends, what)
                break
            except LinkTimeout:
                if self.silent_s > self.cfg.silence_timeout_s:
                    raise
                if k == sends - 1:
                    raise LinkTimeout(what + (f" ({sends} sends)" if sends > 1 else ""), self.cfg.command_timeout_s,
                                      self.state()) from None
        if ack[0].result != mavlink.MAV_RESULT_ACCEPTED:
            new = min(self._n_text - n_text, len(self.statustext))
            raise CommandRejected(command, ack[0], list(self.statustext)[len(self.statustext) - new:])

    def send_command(self, command: int, *params: float) -> None:
        """COMMAND_LONG ``command``, not awaited (the caller watches the HEARTBEAT, or cannot wait)."""
        p = list(params) + [0.0] * (7 - len(params))
        self.link.send(mavlink.MAVLink_command_long_message(self.target_system, 1, command, 0, *p))

    def send_heartbeat(self) -> None:
        """A GCS heartbeat (ArduPilot's GCS failsafe watches it; PX4 sends STATUSTEXT only to a GCS)."""
        self.link.send_fields(mavlink.MAVLink_heartbeat_message, *codec.HEARTBEAT_GCS_ARGS)
