"""AUTO: the stored mission flown as ArduCopter's ModeAuto and AP_Mission run it.

Mixed into :class:`mock_autopilot.vehicle.Vehicle`. Measured on ArduCopter 4.7 SITL (2026-12-22)
and read in ``ArduCopter/mode_auto.cpp`` and ``libraries/AP_Mission/AP_Mission.cpp``:

* AUTO engages disarmed whenever (set_mode skips its checks then); armed it needs a mission, and on
  the ground one whose first command is a takeoff ("Auto: Missing Takeoff Cmd"); arming in AUTO is
  refused ("Arm: AUTO mode not armable");
* once the EKF has an origin the mission starts or resumes (MIS_RESTART 0: at the current command),
  "Mission: N <type>" for each command started; leaving AUTO stops it where it is;
* a takeoff waits for ``auto_armed``: MISSION_START sets it (or a GUIDED takeoff, or the throttle
  stick raised; SITL's sits at its minimum), so "arm in GUIDED, AUTO, MISSION_START" takes off;
* a waypoint is flown at WPNAV_SPEED (DO_CHANGE_SPEED changes it), reached within WPNAV_RADIUS,
  held for its whole seconds, then "Reached command #N"; lat/lon 0 means here, altitude 0 the
  current altitude; RTL and LAND land and disarm; a mission that ends airborne holds position in
  AUTO, one that ends on the ground disarms;
* MISSION_ITEM_REACHED is a deferred message: commands completing in one logic tick give one,
  with the last index (a waypoint followed by DO_CHANGE_SPEED reports the DO command's index).

Not modelled (flown as a waypoint to their location, or done at once): splines, circles, loiter
turns and altitude waits, CONDITION_* (done at once), S-curve path shapes (the mock flies straight
at the speed limit with its own acceleration), jump tags, DO commands other than DO_CHANGE_SPEED and
DO_JUMP.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot import codec
from mock_autopilot.mission import StoredCommand
from mock_autopilot.modes import CopterMode, RtlPhase, Severity

M = mavlink2
STOPPED, RUNNING, COMPLETE = "stopped", "running", "complete"
_TAKEOFF, _WP, _LAND, _RTL, _LOITER = "takeoff", "wp", "land", "rtl", "loiter"
#: MAV_CMD_NAV_* flown as a waypoint to their location (module doc).
_LIKE_WP = frozenset({M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_SPLINE_WAYPOINT, M.MAV_CMD_NAV_LOITER_TURNS,
                      M.MAV_CMD_NAV_LOITER_TO_ALT, M.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT})


class ModeAuto:
    """AUTO mode and the mission's progress (module doc)."""

    def _auto_init(self) -> None:
        self.mission_state = STOPPED
        self.mission_current_seq = 0   # the current nav command's index (0: none yet)
        self.auto_armed = False        # Copter::ap.auto_armed
        self.auto_waiting = False      # ModeAuto::waiting_to_start
        self.auto_sub: str | None = None
        self.auto_dest_ned = np.zeros(3)
        self.auto_arrived_us: int | None = None
        self.auto_speed_m_s: float | None = None
        self._jumps: dict[int, int] = {}
        self._reached: int | None = None
        self._auto_takeoff_begun = False
        self._auto_land_descending = False

    # ---- queries ----

    def mission_running(self) -> bool:
        return self.mission_state == RUNNING

    def mission_nav_active(self) -> bool:
        return self.mission_current_seq > 0

    def build_mission_current(self, p: codec.Packer, seq: int | None = None) -> bytes:
        """MISSION_CURRENT (GCS_MAVLINK::send_mission_current); ``seq`` overrides the index sent."""
        if self.mission_count < 2:
            state = M.MISSION_STATE_NO_MISSION
        else:
            state = {STOPPED: M.MISSION_STATE_NOT_STARTED, RUNNING: M.MISSION_STATE_ACTIVE,
                     COMPLETE: M.MISSION_STATE_COMPLETE}[self.mission_state]
        return p.mission_current(self.mission_current_seq if seq is None else seq, max(self.mission_count - 1, 0),
                                 state, self.mode == CopterMode.AUTO)

    # ---- mode entry and exit ----

    def auto_init_checks(self) -> bool:
        """ModeAuto::init's refusals for an armed vehicle (texts as ArduCopter)."""
        if self.mission_count < 2:
            return False
        # AP_Mission::starts_with_takeoff_cmd: the command the mission would resume at (MIS_RESTART 0)
        resume = self.mission_current_seq if self.mission_current_seq and self.mission_state != COMPLETE else 1
        first = self._next_nav(resume, start_do=False)
        takeoff = first is not None and self.mission[first].command in (M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_VTOL_TAKEOFF)
        if self.land_complete and not takeoff:
            self.text(Severity.CRITICAL, "Auto: Missing Takeoff Cmd")
            return False
        return True

    def _auto_enter(self) -> None:
        self.auto_waiting = True
        self.auto_sub = None
        self.auto_speed_m_s = None  # wp_and_spline_init: WPNAV_SPEED again
        if self.origin_set:  # ModeAuto::run's first pass (400 Hz on ArduCopter: at once)
            self.auto_waiting = False
            self._start_or_resume()

    def _auto_exit(self) -> None:
        if self.mission_state == RUNNING:
            self.mission_state = STOPPED

    def mission_changed(self) -> None:
        """The stored mission changed (an upload finished, a clear): without one, no current command."""
        if self.mission_count < 2:
            self.mission_current_seq = 0
            self.mission_state = STOPPED
            self._jumps.clear()

    def mission_reset(self) -> None:
        """AP_Mission::reset: back to the first command, jump counters cleared, not complete."""
        self._jumps.clear()
        self.mission_current_seq = 0
        if self.mission_state == COMPLETE:
            self.mission_state = STOPPED

    def mission_set_current(self, seq: int) -> bool:
        """AP_Mission::set_current_cmd: a stored index; running, its command starts now."""
        if seq >= self.mission_count or self.mission_count == 1:
            return False
        target = self._next_nav(max(seq, 1), start_do=False)
        if target is None:
            return False
        if self.mission_state == RUNNING:
            self._start_nav(target)
        else:
            self.mission_current_seq = target
            if self.mission_state == COMPLETE:
                self.mission_state = STOPPED
        return True

    # ---- the mission's progress ----

    def _start_or_resume(self) -> None:
        """MIS_RESTART 0: resume at the current command; from the start after completion."""
        if self.mission_count < 2:
            return
        if self.mission_state == COMPLETE or self.mission_current_seq == 0:  # from the first command
            self._jumps.clear()
            self.mission_state = RUNNING
            self._advance(0)
            return
        self.mission_state = RUNNING
        self._start_nav(self.mission_current_seq)

    def _announce(self, seq: int, cmd: StoredCommand) -> None:
        self.text(Severity.INFO, f"Mission: {seq} {cmd.name}")

    def _next_nav(self, seq: int, start_do: bool = True) -> int | None:
        """The first nav command at or after ``seq``, doing the DO commands and jumps on the way."""
        guard = 0
        while 0 < seq < self.mission_count and guard < 10 * self.mission_count:
            guard += 1
            cmd = self.mission[seq]
            if cmd.command == M.MAV_CMD_DO_JUMP:
                target, times = int(cmd.params[0]), int(cmd.params[1])
                done = self._jumps.get(seq, 0)
                if 0 < target < self.mission_count and (times < 0 or done < times):
                    self._jumps[seq] = done + 1
                    if start_do:
                        shown = "unlimited" if times < 0 else str(times)
                        self.text(Severity.INFO, f"Mission: {seq} Jump {done + 1}/{shown}")
                    seq = target
                    continue
                seq += 1
                continue
            if cmd.is_nav:
                return seq
            if start_do:
                self._announce(seq, cmd)
                self._do_command(seq, cmd)
            seq += 1
        return None

    def _do_command(self, seq: int, cmd: StoredCommand) -> None:
        if cmd.command == M.MAV_CMD_DO_CHANGE_SPEED and cmd.params[1] > 0.0:
            self.auto_speed_m_s = cmd.params[1]
        self._reached = seq  # a DO command completes at once (verify_command -> reached message)

    def _advance(self, after: int) -> None:
        nxt = self._next_nav(after + 1)
        if nxt is None:
            self._mission_complete()
        else:
            self._start_nav(nxt)

    def _mission_complete(self) -> None:
        """AP_Mission::complete, then ModeAuto::exit_mission: hold if airborne, else disarm."""
        self.mission_state = COMPLETE
        self.mission_current_seq = 0  # no current nav command: MISSION_CURRENT seq 0 (measured)
        if self.land_complete:
            self.disarm(force=True)
            self.auto_sub = None
        else:
            self.auto_sub = _LOITER
            self.auto_dest_ned = self._stopping_point()

    def _cmd_destination(self, cmd: StoredCommand) -> np.ndarray:
        """ModeAuto::loc_from_cmd: NED metres; lat/lon 0 = here, altitude 0 = the current one."""
        pos = self._pos()
        if cmd.x == 0 and cmd.y == 0:
            north, east = float(pos[0]), float(pos[1])
        else:
            north, east = codec.latlon_e7_to_ned(self.origin, float(cmd.x), float(cmd.y))
        if cmd.z == 0.0:
            down = float(pos[2])
        elif cmd.frame == M.MAV_FRAME_GLOBAL:
            down = self.origin.alt_m - cmd.z
        else:  # relative to home (terrain: flat, the same)
            down = float(self.home_ned_m[2]) - cmd.z
        return np.array([north, east, down])

    def _start_nav(self, seq: int) -> None:
        cmd = self.mission[seq]
        self.mission_current_seq = seq
        self._announce(seq, cmd)
        self.auto_arrived_us = None
        c = cmd.command
        if c in (M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_VTOL_TAKEOFF):
            self.auto_sub = _TAKEOFF
            self.auto_dest_ned = self._cmd_destination(cmd)
            self._auto_takeoff_begun = False
        elif c in (M.MAV_CMD_NAV_RETURN_TO_LAUNCH,):
            self.auto_sub = _RTL
            self.hold_ned_m = self._pos().copy()
            self._start_rtl()
        elif c in (M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_VTOL_LAND):
            self.auto_sub = _LAND
            here = cmd.x == 0 and cmd.y == 0
            dest = self._cmd_destination(cmd)
            dest[2] = float(self._pos()[2])
            self.auto_dest_ned = dest
            self._auto_land_descending = here
            self.hold_ned_m = dest.copy()
        else:
            self.auto_sub = _WP
            self.auto_dest_ned = self._cmd_destination(cmd)

    def _auto_tick(self) -> None:
        """ModeAuto::run's mission part, once per logic tick (before the target is written).

        Its texts are queued behind the tick's MISSION_ITEM_REACHED, as ArduPilot's deferred
        messages go out before its text queue (measured: REACHED 2, "Reached command #2", "Mission: 3 WP").
        """
        own_queue = self.texts_deferred is None
        if own_queue:
            self.texts_deferred = []
        try:
            self._auto_progress()
            if self._reached is not None:
                reached, self._reached = self._reached, None
                self.broadcast(lambda p: p.pack(M.MAVLink_mission_item_reached_message(reached)))
        finally:
            if own_queue:
                self.flush_deferred()

    def _auto_progress(self) -> None:
        if self.armed and not self.auto_armed and self.rc.pwm(3, self.params, self.now_us) > 1050:
            self.auto_armed = True  # throttle raised (update_auto_armed)
        if self.auto_waiting:
            if not self.origin_set:
                return
            self.auto_waiting = False
            self._start_or_resume()
        if self.mission_state != RUNNING or self.mission_current_seq == 0:
            return
        seq, sub = self.mission_current_seq, self.auto_sub
        done = False
        if sub == _TAKEOFF:
            done = self._auto_takeoff_step()
        elif sub == _WP:
            done = self._auto_wp_step(seq, reached_text=True)
        elif sub in (_LAND, _RTL):
            done = not self.armed
            if sub == _LAND and not self._auto_land_descending and self._near(self.auto_dest_ned, 2.0):
                self._auto_land_descending = True
        elif sub == _LOITER:
            done = self._auto_loiter_step(seq)
        if done:
            self._reached = seq
            self._advance(seq)

    def _near(self, dest: np.ndarray, radius_m: float) -> bool:
        pos = self._pos()
        return math.hypot(pos[0] - dest[0], pos[1] - dest[1]) <= radius_m and abs(pos[2] - dest[2]) <= 1.0

    def _auto_takeoff_step(self) -> bool:
        if not (self.armed and self.auto_armed):
            return False  # auto_takeoff_run: ground idle until auto_armed
        target_alt = -float(self.auto_dest_ned[2] - self.home_ned_m[2])
        if not self._auto_takeoff_begun:
            self._auto_takeoff_begun = True
            if self.land_complete or target_alt > -float(self._pos()[2] - self.home_ned_m[2]):
                self.start_takeoff(target_alt)
            return False
        return self.takeoff_climb_us is None

    def _auto_wp_step(self, seq: int, reached_text: bool) -> bool:
        if self.auto_arrived_us is None:
            if not self._near(self.auto_dest_ned, self.params["WPNAV_RADIUS"] / 100.0):
                return False
            self.auto_arrived_us = self.now_us
        hold_s = int(self.mission[seq].params[0]) if self.mission[seq].command == M.MAV_CMD_NAV_WAYPOINT else 0
        if (self.now_us - self.auto_arrived_us) // 1_000_000 < hold_s:
            return False
        if reached_text:
            self.text(Severity.INFO, f"Reached command #{seq}")
        return True

    def _auto_loiter_step(self, seq: int) -> bool:
        cmd = self.mission[seq] if self.mission_state == RUNNING else None
        if cmd is None or cmd.command != M.MAV_CMD_NAV_LOITER_TIME:
            return False  # LOITER_UNLIM, or the hold after the mission's end: forever
        if self.auto_arrived_us is None:
            if not self._near(self.auto_dest_ned, self.params["WPNAV_RADIUS"] / 100.0):
                return False
            self.auto_arrived_us = self.now_us
        return (self.now_us - self.auto_arrived_us) // 1_000_000 >= int(cmd.params[0])

    def auto_landing(self) -> bool:
        """In AUTO's final descent (the land detector then disarms on touchdown, as in LAND)."""
        if self.auto_sub == _LAND:
            return self._auto_land_descending
        return self.auto_sub == _RTL and self.rtl_phase == RtlPhase.LAND

    def _auto_target(self, speed: float, dn: float):
        """``(velocity, position, speed, descent limit)`` of AUTO's current command."""
        if self.auto_speed_m_s is not None:
            speed = self.auto_speed_m_s
        sub = self.auto_sub
        if sub == _RTL:
            vel, pos, speed, dn = self._rtl_target()
            return vel, pos, speed, dn
        if sub == _LAND:
            if self._auto_land_descending:
                pos, dn = self._land_target(self.auto_dest_ned)
                return np.zeros(3), pos, speed, dn
            return np.zeros(3), self.auto_dest_ned, speed, dn
        if sub in (_WP, _LOITER, _TAKEOFF):
            return np.zeros(3), self.auto_dest_ned, speed, dn
        return np.zeros(3), self._pos().copy(), speed, dn
