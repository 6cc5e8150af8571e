"""The vehicle client: its parts together, and what a careful ground-control script does first.

Sequence (:meth:`VehicleClient.prepare`), the way ArduPilot's autotest (``wait_ready_to_arm``) and
MAVSDK's health checks do it:

1. wait for the autopilot's HEARTBEAT (which picks the firmware profile); request the streams
   with SET_MESSAGE_INTERVAL (each ACKed) and stop the unread ones;
2. wait until the EKF has an origin and a position: ArduPilot streams GLOBAL_POSITION_INT with
   lat = lon = alt = 0 from boot for ~20 s, and a zero position is never taken for a position;
   then for the pre-arm bit of SYS_STATUS, where it is reported;
3. the profile's way up into the mission mode (:meth:`~.firmware.Profile.fly_up`): on ArduPilot
   GUIDED held, arm, NAV_TAKEOFF; on PX4 arm once healthy, NAV_TAKEOFF, setpoints, OFFBOARD.

A vehicle already armed, in the mission mode and airborne (a planner restarted mid-run) skips
straight to the mission. Every refusal raises :class:`~.errors.CommandRejected` with the
COMMAND_ACK and the autopilot's recent STATUSTEXTs; every wait that runs out raises
:class:`~.errors.LinkTimeout` naming what was awaited and what the client last saw.
"""

from __future__ import annotations

import time
from typing import Callable, Iterator

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.sitl.mavlink import signing
from bridge.sitl.mavlink.link import MavLink
from bridge.sitl.vehicle.action import Action
from bridge.sitl.vehicle.connection import ClientConfig, Connection
from bridge.sitl.vehicle.errors import LinkTimeout, VehicleError
from bridge.sitl.vehicle.mission import Mission
from bridge.sitl.vehicle.offboard import Offboard
from bridge.sitl.vehicle.streams import Streams
from bridge.sitl.vehicle.telemetry import Telemetry


class VehicleClient(Connection, Telemetry, Streams, Action, Offboard, Mission):
    """One planner's view of its own autopilot, from that autopilot's telemetry only.

    The parts (one module each, see :mod:`bridge.sitl.vehicle`) share this one object's state, so
    the planner node, the lost-UAV keeper and signing see one client, whatever the firmware.

    Args:
        link: the autopilot link.
        clock: current time in seconds (simulated in lockstep); used until the autopilot's own
            clock is known.
        config: timeouts, streams, geodetic origin.
        start_xy_m: ``(2,)`` the UAV's start corner in the field (m); a home far from it is taken
            as it (:mod:`.telemetry`). None: positions as the autopilot reports them.
    """

    def __init__(self, link: MavLink, clock: Callable[[], float], config: ClientConfig, start_xy_m=None) -> None:
        Connection.__init__(self, link, clock, config)
        self._init_telemetry(start_xy_m)
        self._init_offboard()
        self._init_mission()

    def wait_ready(self) -> Iterator[None]:
        """Wait until the EKF has an origin and a position (ArduPilot: ~20 s after a cold boot).

        A position counts only once it is real: LOCAL_POSITION_NED (sent only with an EKF
        position) or a non-zero GLOBAL_POSITION_INT. ArduPilot SITL reports a GPS position (about
        10 s of vehicle time) before its EKF has an origin (about 20 s), so the origin must be
        known too: HOME_POSITION or GPS_GLOBAL_ORIGIN (sent unasked when set; asked for with
        REQUEST_MESSAGE each second meanwhile). PX4 needs its HOME_POSITION (the takeoff altitude
        is given above it) and, for its own local frame, its GPS_GLOBAL_ORIGIN. Then, if the
        autopilot reports its pre-arm state in SYS_STATUS, wait (within ``arm_timeout_s``) for
        the checks to pass.
        """
        asked = [-1e9]

        def missing() -> int | None:
            if self.profile.local_frame_own_origin and self.cfg.position_source == "local" \
                    and self._local_offset_m is None:
                return mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN
            if not self.home_known or (self.profile.needs_home_position and self.home_amsl_m is None):
                return mavlink.MAVLINK_MSG_ID_HOME_POSITION
            return None

        def ready() -> bool:
            want = missing()
            if (self.has_position or self.profile.local_frame_own_origin) and want is not None \
                    and self.autopilot_now() - asked[0] >= 1.0:
                asked[0] = self.autopilot_now()
                self.send_command(mavlink.MAV_CMD_REQUEST_MESSAGE, want)
            return self.has_position and want is None

        yield from self._wait(ready, self.cfg.ready_timeout_s,
                              "an EKF origin (HOME_POSITION) and a real position (non-zero position telemetry)")
        try:
            yield from self._wait(lambda: self.prearm_ok is not False, self.cfg.arm_timeout_s, "pre-arm checks")
        except LinkTimeout:
            pass  # arming will be tried anyway and its refusal says why

    @property
    def airborne(self) -> bool:
        """Armed, in the mission mode, and above half the takeoff altitude."""
        return self.armed and self.in_mission_mode and self.altitude_m >= 0.5 * self.cfg.takeoff_altitude_m

    def prepare(self) -> Iterator[None]:
        """The whole pre-mission sequence (see module doc); resumes a vehicle already flying."""
        yield from self.wait_heartbeat()
        yield from self.setup_signing()
        yield from self.request_streams()
        yield from self.set_params()
        yield from self.wait_ready()
        if self.cfg.battery_rate_hz > 0:  # an operation reads its pack: no report, no relief
            yield from self._wait(lambda: self.battery_consumed_mah is not None or self.battery_remaining_pct is not None,
                                  self.cfg.command_timeout_s + 2.0 / self.cfg.battery_rate_hz,
                                  "BATTERY_STATUS (an operation reads the pack from it; ArduPilot sends none without a "
                                  "battery monitor: BATT_MONITOR 4 in its --defaults)")
        if self.airborne or self.stand_by:  # a spare stays on the ground (:mod:`.mission`)
            return
        yield from self.profile.fly_up(self)

    def setup_signing(self) -> Iterator[None]:
        """MAVLink 2 signing of a link that has a key: SETUP_SIGNING while disarmed, then only signed
        frames are taken (``bridge.sitl.mavlink.signing.setup_autopilot``); nothing without a key."""
        try:
            yield from signing.setup_autopilot(self)
        except signing.SigningSetupError as exc:
            raise VehicleError(str(exc)) from None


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
    a start-up shorter than the rate's window (a fast-booting vehicle) waits here, hovering
    (setpoint streams kept going)."""
    give_up, n = time.monotonic() + timeout_s, 0
    while any(c.clock_rate() is None for c in clients) and time.monotonic() < give_up:
        tick()
        n += 1
        for c in clients:
            c.pump()
            c.keep_alive()
            if n % 10 == 0:
                c.send_heartbeat()
