"""What a careful ground-control script does with one autopilot, with typed failures.

Sequence (:meth:`VehicleClient.prepare`): wait for the autopilot's HEARTBEAT, request the streams
the planner needs with SET_MESSAGE_INTERVAL (each must be ACKed with 0), switch to GUIDED
(DO_SET_MODE), arm (COMPONENT_ARM_DISARM, retried while the autopilot says "Arm: ..." until
``arm_timeout_s``, as real SITL needs 20-75 s of EKF boot), take off (NAV_TAKEOFF) and wait until
the reported altitude reaches the target. A vehicle already armed, in GUIDED and airborne (a planner
restarted mid-run) skips straight to the mission. Every refusal raises :class:`CommandRejected`
with the COMMAND_ACK and the autopilot's recent STATUSTEXTs; every wait that runs out raises
:class:`LinkTimeout` naming what was awaited.

Waits are generators: each ``yield`` hands control back to the driver, which lets time pass (one
lockstep tick of the bundled mocks, or a short select in real time) and pumps the links, so the
same code holds in lockstep, speed-up and real time, and several vehicles prepare concurrently.
Timeouts are measured on the injected clock (simulated seconds in lockstep).
"""

from __future__ import annotations

import enum
from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.sitl import codec
from bridge.sitl.link import MavLink


class FlightMode(enum.IntEnum):
    """ArduCopter custom_mode numbers."""

    STABILIZE = 0
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    BRAKE = 17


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
    """Timeouts (clock seconds) and geometry of one vehicle client."""

    heartbeat_timeout_s: float = 10.0
    command_timeout_s: float = 5.0
    arm_timeout_s: float = 90.0
    takeoff_timeout_s: float = 60.0
    takeoff_altitude_m: float = 10.0
    telemetry_rate_hz: float = 2.0
    position_source: str = "local"  # local: LOCAL_POSITION_NED; global: GLOBAL_POSITION_INT via origin
    origin: codec.GeodeticOrigin = codec.GeodeticOrigin()


class VehicleClient:
    """One planner's view of its own autopilot, from that autopilot's telemetry only.

    Args:
        link: the autopilot link.
        clock: current time in seconds (simulated in lockstep).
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
        self._n_text = 0  # STATUSTEXTs received so far (to pick those that came with an ACK)
        self._acks: deque = deque(maxlen=50)

    # -- telemetry -----------------------------------------------------------------------------
    def handle(self, msgs: list) -> None:
        """Fold messages from the autopilot into the client's state."""
        for m in msgs:
            t = m.get_type()
            if m.get_srcSystem() != self.target_system and self.heartbeat is not None:
                continue
            if t == "HEARTBEAT":
                if m.type in (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER):
                    continue
                self.heartbeat = m
                self.target_system = m.get_srcSystem()
                self.armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                self.mode = int(m.custom_mode)
            elif t == "LOCAL_POSITION_NED" and self.cfg.position_source == "local":
                self.position_ned_m = np.array([m.x, m.y, m.z], dtype=np.float64)
                self.velocity_ned_m_s = np.array([m.vx, m.vy, m.vz], dtype=np.float64)
                self.position_time_ms = int(m.time_boot_ms)
            elif t == "GLOBAL_POSITION_INT" and self.cfg.position_source == "global":
                xy = codec.global_to_field_xy(m.lat, m.lon, self.cfg.origin)
                z = -(m.alt / 1000.0 - self.cfg.origin.alt_m)
                self.position_ned_m = np.array([xy[0], xy[1], z])
                self.velocity_ned_m_s = np.array([m.vx, m.vy, m.vz], dtype=np.float64) / 100.0
                self.position_time_ms = int(m.time_boot_ms)
            elif t == "COMMAND_ACK":
                self._acks.append(m)
            elif t == "STATUSTEXT":
                self.statustext.append(str(m.text))
                self._n_text += 1

    def pump(self) -> list:
        """Read the link and fold in what arrived."""
        msgs = self.link.poll()
        self.handle(msgs)
        return msgs

    @property
    def altitude_m(self) -> float:
        """Height above the origin (m, up), NaN before the first position."""
        return float(-self.position_ned_m[2])

    # -- waits ---------------------------------------------------------------------------------
    def _wait(self, done: Callable[[], bool], timeout_s: float, what: str, last=None) -> Iterator[None]:
        deadline = self.clock() + timeout_s
        while True:
            self.pump()
            if done():
                return
            if self.clock() > deadline:
                raise LinkTimeout(what, timeout_s, last() if last else None)
            yield

    def wait_heartbeat(self) -> Iterator[None]:
        """Wait for the autopilot's HEARTBEAT (sets the target system)."""
        yield from self._wait(lambda: self.heartbeat is not None, self.cfg.heartbeat_timeout_s, "autopilot HEARTBEAT")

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

        yield from self._wait(got, self.cfg.command_timeout_s, f"COMMAND_ACK of {command}")
        if ack[0].result != mavlink.MAV_RESULT_ACCEPTED:
            new = min(self._n_text - n_text, len(self.statustext))
            raise CommandRejected(command, ack[0], list(self.statustext)[len(self.statustext) - new:])

    def request_streams(self) -> Iterator[None]:
        """SET_MESSAGE_INTERVAL for the own-state stream at ``telemetry_rate_hz``."""
        msg_id = (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED if self.cfg.position_source == "local"
                  else mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
        interval_us = int(round(1e6 / self.cfg.telemetry_rate_hz))
        yield from self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)

    def set_mode(self, mode: FlightMode) -> Iterator[None]:
        """DO_SET_MODE (custom mode) and wait until the HEARTBEAT shows it."""
        yield from self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(mode))
        yield from self._wait(lambda: self.mode == int(mode), self.cfg.command_timeout_s, f"mode {mode.name}")

    def arm(self) -> Iterator[None]:
        """Arm, retrying while the autopilot refuses with "Arm: ..." (boot, EKF) until arm_timeout_s."""
        deadline = self.clock() + self.cfg.arm_timeout_s
        while True:
            try:
                yield from self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                break
            except CommandRejected as exc:
                if exc.result != mavlink.MAV_RESULT_FAILED or self.clock() > deadline:
                    raise
                until = self.clock() + 1.0
                while self.clock() < until:
                    self.pump()
                    yield
        yield from self._wait(lambda: self.armed, self.cfg.command_timeout_s, "armed HEARTBEAT")

    def takeoff(self) -> Iterator[None]:
        """NAV_TAKEOFF to the configured altitude; wait until 95% of it is reached."""
        alt = self.cfg.takeoff_altitude_m
        yield from self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, alt)
        yield from self._wait(lambda: self.altitude_m >= 0.95 * alt, self.cfg.takeoff_timeout_s,
                              f"altitude {alt:g} m", last=lambda: f"altitude {self.altitude_m:.2f} m")

    @property
    def airborne(self) -> bool:
        """Armed, in GUIDED, and above half the takeoff altitude."""
        return (self.armed and self.mode == FlightMode.GUIDED
                and self.altitude_m >= 0.5 * self.cfg.takeoff_altitude_m)

    def prepare(self) -> Iterator[None]:
        """The whole pre-mission sequence (see module doc); resumes a vehicle already flying."""
        yield from self.wait_heartbeat()
        yield from self.request_streams()
        yield from self._wait(lambda: self.position_time_ms >= 0, self.cfg.arm_timeout_s, "own position telemetry")
        if self.airborne:
            return
        yield from self.set_mode(FlightMode.GUIDED)
        if not self.armed:
            yield from self.arm()
        yield from self.takeoff()

    def land(self) -> Iterator[None]:
        """Switch to LAND and wait until disarmed (the autopilot disarms after touchdown)."""
        yield from self.set_mode(FlightMode.LAND)
        yield from self._wait(lambda: not self.armed, self.cfg.takeoff_timeout_s + 30.0, "disarm after landing",
                              last=lambda: f"altitude {self.altitude_m:.2f} m")

    # -- mission -------------------------------------------------------------------------------
    def send_velocity(self, velocity_ned_m_s, time_boot_ms: int = 0) -> bytes:
        """SET_POSITION_TARGET_LOCAL_NED, LOCAL_NED, type_mask 3527 (velocity only)."""
        return self.link.send(codec.velocity_setpoint(time_boot_ms, self.target_system, velocity_ned_m_s))

    def send_heartbeat(self) -> None:
        """A GCS heartbeat (ArduPilot's GCS failsafe watches it)."""
        self.link.send(codec.heartbeat_gcs())


def drive(tasks: list[Iterator[None]], tick: Callable[[], None], max_ticks: int = 10_000_000) -> None:
    """Run generator tasks to completion together; ``tick()`` lets time pass between rounds.

    An exception in one task propagates at once (the caller decides what a failure means).
    """
    live = list(tasks)
    for _ in range(max_ticks):
        live = [t for t in live if _advance(t)]
        if not live:
            return
        tick()
    raise RuntimeError("drive: tasks did not finish")


def _advance(task: Iterator[None]) -> bool:
    try:
        next(task)
        return True
    except StopIteration:
        return False
