"""PX4's command handling: what the mavlink module answers itself (message requests and
intervals, on the link the command came on) and what Commander does with the rest (arming,
modes, takeoff, land, return, reposition, home, termination), with PX4's results.

Mixed into :class:`mock_autopilot.px4.vehicle.Px4Vehicle`; registered in
:data:`mock_autopilot.px4.mavlink.COMMANDS` and dispatched by ``Px4Mavlink._command``. Follows PX4
v1.15.2 (upstream 4817c061) ``MavlinkReceiver::handle_message_command_both`` and
``Commander::handle_command``: a refused mode change, takeoff, land or return is
TEMPORARILY_REJECTED; commands other modules take are not answered here.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot.channel import Channel
from mock_autopilot.modes import MavResult
from mock_autopilot.px4.mavlink import COMMANDS, KNOWN_SILENT, OUTGOING
from mock_autopilot.px4.modes import UNSUPPORTED_AUTO, NavState, nav_state_for_set_mode, to_uint8

M = mavlink2


def _own(fn):
    """Marks a command the mavlink module answers itself (on the link it came on)."""
    fn.mavlink_own = True
    return fn


def _int8_lround(x: float) -> int:
    """``static_cast<int8_t>(lroundf(x))`` on x86-64: NaN and values beyond a long give LONG_MIN,
    whose low byte is 0; others wrap to int8."""
    if not math.isfinite(x) or abs(x) >= 2.0**63:
        return 0
    n = int(math.floor(abs(x) + 0.5)) * (1 if x >= 0 else -1) & 0xFF
    return n - 256 if n >= 128 else n


class Px4Commands:
    """The PX4 profile's command handlers (state on the vehicle)."""

    # ---- mavlink's own commands (answered on the link they came on) ----

    def _request_message(self, mid: int, ch: Channel) -> MavResult:
        """handle_request_message_command: the message now (ACCEPTED), or DENIED when the stream
        has nothing to send (e.g. HOME_POSITION before home) or does not exist."""
        data = self.build(mid, ch.packer, force=True) if mid in OUTGOING else None
        if data is None:
            return MavResult.DENIED
        ch.send(data)
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_REQUEST_MESSAGE)
    @_own
    def _cmd_request_message(self, p, ch, post) -> MavResult:
        mid = int(round(p[0])) & 0xFFFF if math.isfinite(p[0]) else 0
        return self._request_message(mid, ch)

    @COMMANDS(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES)
    @_own
    def _cmd_autopilot_caps(self, p, ch, post) -> MavResult:
        return self._request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, ch)

    @COMMANDS(M.MAV_CMD_GET_HOME_POSITION)
    @_own
    def _cmd_get_home(self, p, ch, post) -> MavResult:
        return self._request_message(M.MAVLINK_MSG_ID_HOME_POSITION, ch)

    @COMMANDS(M.MAV_CMD_SET_MESSAGE_INTERVAL)
    @_own
    def _cmd_set_interval(self, p, ch, post) -> MavResult:
        """MavlinkReceiver::set_message_interval: HEARTBEAT and unknown ids FAILED; interval < 0
        stops, 0 restores the link's default rate, else 1e6 / interval Hz."""
        mid = int(round(p[0])) if math.isfinite(p[0]) and abs(p[0]) < 2**31 else 0
        interval = p[1]
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT or mid <= 0 or not (mid in OUTGOING or mid in KNOWN_SILENT) \
                or math.isnan(interval):
            return MavResult.FAILED
        if interval < -1e-5:
            ch.set_interval(mid, 0, self.now_us)
        elif interval > 1e-5:
            ch.set_interval(mid, max(int(interval), 1), self.now_us)
        else:
            default = self.link_streams.get(ch.name, {}).get(mid)
            ch.set_interval(mid, int(round(1e6 / default)) if default else 0, self.now_us)
        if mid not in OUTGOING and interval > 1e-5:
            ch.next_due_us.pop(mid, None)       # remembered for GET_MESSAGE_INTERVAL, never sent
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_GET_MESSAGE_INTERVAL)
    @_own
    def _cmd_get_interval(self, p, ch, post) -> MavResult:
        mid = int(round(p[0])) & 0xFFFF if math.isfinite(p[0]) else 0
        ch.send(ch.packer.message_interval(mid, ch.intervals_us.get(mid, 0)))
        return MavResult.ACCEPTED

    # ---- Commander's commands (ACK on every link that has seen the sender) ----

    def _mode_command(self, state: NavState, report: bool = True, text: str | None = None) -> MavResult:
        """A command that is a mode change: ACCEPTED once in ``state`` (then ``text`` at INFO, if
        given), TEMPORARILY_REJECTED when Commander refuses the change (reported if ``report``)."""
        ok = self.change_mode(state, report=report)
        if ok and text is not None:
            self.text(6, text)
        return MavResult.ACCEPTED if ok else MavResult.TEMPORARILY_REJECTED

    @COMMANDS(M.MAV_CMD_COMPONENT_ARM_DISARM)
    def _cmd_arm(self, p, ch, post) -> MavResult | None:
        """static_cast<int8_t>(lroundf(param1)): 1 arms, 0 disarms (NaN and huge values come out
        as 0 on x86); anything else "Unsupported ARM_DISARM param" and no COMMAND_ACK at all."""
        action = _int8_lround(p[0])
        forced = math.isfinite(p[1]) and math.floor(p[1] + 0.5) == 21196   # lroundf(param2) == 21196
        if action == 1:
            return self.arm()
        if action == 0:
            return self.disarm(forced=forced)
        self.text(2, f"Unsupported ARM_DISARM param: {p[0]:.3f}\t")
        return None

    @COMMANDS(M.MAV_CMD_DO_SET_MODE)
    def _cmd_set_mode(self, p, ch, post) -> MavResult:
        want = nav_state_for_set_mode(to_uint8(p[0]), to_uint8(p[1]), to_uint8(p[2]))
        if want == UNSUPPORTED_AUTO:
            self.text(2, "Unsupported auto mode\t")
            return MavResult.TEMPORARILY_REJECTED
        if want is None:
            return MavResult.ACCEPTED
        # (Commander prints the refusal only for a command from compid 190, QGC's)
        return self._mode_command(want, report=self.command_src[1] == 190)

    @COMMANDS(M.MAV_CMD_NAV_TAKEOFF)
    def _cmd_takeoff(self, p, ch, post) -> MavResult:
        lat = p[4] if math.isfinite(p[4]) and math.isfinite(p[5]) else None
        lon = p[5] if lat is not None else None
        self.takeoff_request(float(p[6]), None if lat is None else lat * 1e7,
                             None if lon is None else lon * 1e7)
        return self._mode_command(NavState.AUTO_TAKEOFF)

    @COMMANDS(M.MAV_CMD_NAV_LAND)
    def _cmd_land(self, p, ch, post) -> MavResult:
        return self._mode_command(NavState.AUTO_LAND, text="Landing at current position\t")

    @COMMANDS(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    def _cmd_rtl(self, p, ch, post) -> MavResult:
        return self._mode_command(NavState.AUTO_RTL, text="Returning to launch\t")

    @COMMANDS(M.MAV_CMD_DO_REPOSITION)
    def _cmd_reposition(self, p, ch, post) -> MavResult:
        """Commander switches to AUTO.LOITER (param2 bit 0 required, no other bits); the
        navigator then flies to the location (lat/lon NaN: here; alt NaN: this altitude)."""
        flags = int(p[1]) if math.isfinite(p[1]) and abs(p[1]) < 2**31 else 0
        if not flags & 1 or flags & ~1:
            return MavResult.UNSUPPORTED
        if not self.change_mode(NavState.AUTO_LOITER, report=True):
            return MavResult.TEMPORARILY_REJECTED
        pos = self._est_pos()
        if math.isfinite(p[4]) and math.isfinite(p[5]):
            pos[0], pos[1] = self.latlon_to_ne(p[4] * 1e7, p[5] * 1e7)
        if math.isfinite(p[6]):
            pos[2] = self.origin.alt_m - float(p[6])
        self.hold_ned_m, self.braking = pos, False
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_DO_SET_HOME)
    def _cmd_set_home(self, p, ch, post) -> MavResult:
        if p[0] > 0.5:
            if self.health.global_position_invalid:
                return MavResult.TEMPORARILY_REJECTED
            self._set_home()
            return MavResult.ACCEPTED
        if not (math.isfinite(p[4]) and math.isfinite(p[5]) and math.isfinite(p[6])):
            return MavResult.DENIED
        if self.health.global_position_invalid:
            return MavResult.TEMPORARILY_REJECTED
        n, e = self.latlon_to_ne(p[4] * 1e7, p[5] * 1e7)
        self._set_home(np.array([n, e, self.origin.alt_m - float(p[6])]))
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_DO_FLIGHTTERMINATION)
    def _cmd_termination(self, p, ch, post) -> MavResult:
        if not p[0] > 0.5 or not self.armed:
            return MavResult.DENIED
        self.change_mode(NavState.TERMINATION)
        self.disarm(forced=True, reason="flight termination")
        return MavResult.ACCEPTED

    @COMMANDS(M.MAV_CMD_MISSION_START)
    def _cmd_mission_start(self, p, ch, post) -> MavResult:
        self.text(2, "Mission start denied! No valid mission\t")
        return MavResult.DENIED

