"""Offboard: velocity setpoints (SET_POSITION_TARGET_LOCAL_NED, LOCAL_NED, velocity only) and their stream.

The stream is the last setpoint re-sent at :attr:`Offboard.setpoint_rate_hz` (``sitl.setpoint_rate_hz``,
raised to what the firmware needs: PX4 leaves OFFBOARD about a second after its last setpoint), by
the planner node in the mission and by the client's own waits before it (:meth:`Offboard.keep_alive`).
"""

from __future__ import annotations

from typing import Iterator

import numpy as np

from bridge.sitl.mavlink import codec
from bridge.sitl.vehicle.errors import CommandRejected
from bridge.sitl.vehicle.firmware import FlightMode

#: Seconds of the vehicle's clock setpoints stream before OFFBOARD is asked for (measured: 1.5 s accepted).
OFFBOARD_LEAD_S = 1.5
#: the height hold added to level setpoints where the firmware's velocity control has none (1/s,
#: m/s): gentle beside PX4's own vertical loop (MPC_Z_VEL_P_ACC 4), at most a slow climb or sink
ALT_HOLD_GAIN_1_S = 0.5
ALT_HOLD_MAX_M_S = 1.0


class Offboard:
    """The setpoint part of :class:`~bridge.sitl.vehicle.client.VehicleClient`."""

    def _init_offboard(self) -> None:
        self.setpoint_ned_m_s = np.zeros(3)
        self.streaming = False
        self._last_setpoint_s = -1e18
        self.setpoints_sent = 0
        self._muted_until_s = -1e18  # a fault drill: nothing goes out before this clock time

    @property
    def setpoint_rate_hz(self) -> float:
        """Setpoints per second of the clock: ``sitl.setpoint_rate_hz``, at least the firmware's minimum."""
        return max(self.cfg.setpoint_rate_hz, self.profile.min_setpoint_rate_hz)

    def send_velocity(self, velocity_ned_m_s, time_boot_ms: int = 0) -> bytes:
        """One SET_POSITION_TARGET_LOCAL_NED, LOCAL_NED, type_mask 3527 (velocity only); no stream."""
        return self.link.send_fields(codec.SETPOINT_CLASS,
                                     *codec.velocity_setpoint_args(time_boot_ms, self.target_system, velocity_ned_m_s))

    def send_setpoint(self, velocity_ned_m_s, now_s: float) -> None:
        """Send ``velocity_ned_m_s`` (m/s NED) now and keep streaming it; ``now_s``: clock seconds."""
        self.setpoint_ned_m_s = velocity_ned_m_s
        self.streaming = True
        if now_s < self._muted_until_s:
            return
        self.send_velocity(self._held(velocity_ned_m_s), int(now_s * 1000.0))
        self._last_setpoint_s = now_s
        self.setpoints_sent += 1

    def _held(self, velocity_ned_m_s):
        """The setpoint as sent: on a firmware whose velocity control does not hold the height
        (PX4: OFFBOARD velocity without a position leaves z uncontrolled), a level setpoint (vz 0)
        gets a vertical velocity back to ``takeoff_altitude_m`` from the vehicle's own altitude.
        Without it a PX4 mock flying swarm-ga sank from 10 m to the ground in 900 s and its land
        detector disarmed it on station. ArduCopter's GUIDED velocity control integrates its own
        position target, so its setpoints go as they are."""
        if self.profile.velocity_holds_altitude or velocity_ned_m_s[2] != 0.0 or not self.has_position:
            return velocity_ned_m_s
        v = np.array(velocity_ned_m_s, dtype=np.float64)
        err_m = self.altitude_m - self.cfg.takeoff_altitude_m       # positive: above, so descend (NED +)
        v[2] = min(max(ALT_HOLD_GAIN_1_S * err_m, -ALT_HOLD_MAX_M_S), ALT_HOLD_MAX_M_S)
        return v

    def service_setpoint(self, now_s: float, periods: float = 1.0) -> None:
        """Re-send the streamed setpoint once ``periods`` setpoint periods have passed (clock seconds)."""
        if self.streaming and now_s - self._last_setpoint_s >= periods / self.setpoint_rate_hz - 1e-9:
            self.send_setpoint(self.setpoint_ned_m_s, now_s)

    def keep_alive(self, periods: float = 1.0) -> None:
        """The stream's re-send during the client's own waits (and the keeper's, bridge/sitl/keeper.py)."""
        if self.streaming:
            self.service_setpoint(self.clock(), periods)

    def mute_setpoints(self, until_s: float) -> None:
        """Send no setpoint before clock time ``until_s`` (a fault drill: the stream has a gap)."""
        self._muted_until_s = until_s

    def stop_setpoints(self) -> None:
        """End the stream (landing: the vehicle leaves the mission mode on purpose)."""
        self.streaming = False

    def adopt_setpoints(self, other: "Offboard") -> None:
        """Carry ``other``'s stream over (a link opened again: the same vehicle, a new client)."""
        self.setpoint_ned_m_s, self.streaming = other.setpoint_ned_m_s, other.streaming
        self._last_setpoint_s, self.setpoints_sent = other._last_setpoint_s, other.setpoints_sent

    def enter_offboard(self) -> Iterator[None]:
        """Into the mission mode PX4's way: zero-velocity setpoints streaming first
        (:data:`OFFBOARD_LEAD_S`), then DO_SET_MODE, retried while refused, confirmed to hold."""
        if not self.streaming:
            self.send_setpoint(np.zeros(3), self.clock())
        yield from self._pause(OFFBOARD_LEAD_S)
        for attempt in range(self.cfg.mode_retries + 1):
            try:
                yield from self.hold_mode(FlightMode.MISSION)
                return
            except CommandRejected:
                if attempt == self.cfg.mode_retries:
                    raise
                yield from self._pause(0.5)
