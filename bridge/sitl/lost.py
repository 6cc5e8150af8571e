"""Lost UAVs: vehicles the mission stopped commanding, kept within reach until they are safe.

The watchdog loses a UAV whose autopilot went silent (``sitl.telemetry_timeout_s``) or whose link
closed: its planner stops and it no longer relays. Its vehicle may still fly: a frozen autopilot
that resumes (measured: a mock SIGSTOPped and SIGCONTed was still armed in GUIDED at 10 m, holding
its last setpoint), a radio link that comes back. So the engine keeps its autopilot link open (a
closed one is opened again, at most once a wall second) and, once the vehicle's HEARTBEAT is heard
again, tells it to LAND, or RTL (``sitl.lost_uav_action``): DO_SET_MODE re-sent every second of the
vehicle's clock until a HEARTBEAT shows the mode, at most :data:`MAX_COMMANDS` times. Each step of
that is an event (``step T: UAV i answered again: LAND sent``, ``... LAND confirmed``).

At the end of the run (landing or abort) every lost UAV not yet down gets one more try
(:meth:`LostUavs.final_tasks`): one that answers lands with the others (LAND, wait for disarm) or
is set to RTL; one still silent gets the command anyway, so a frozen autopilot finds it in its
socket when it resumes; one whose link cannot be opened is an event.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Iterator

from bridge.sitl.mavlink.link import LinkError
from bridge.sitl.vehicle.client import VehicleClient
from bridge.sitl.vehicle.errors import VehicleError
from bridge.sitl.vehicle.firmware import FlightMode

#: DO_SET_MODE commands sent to a lost vehicle that answered again before giving up on it.
MAX_COMMANDS = 10
#: Wall seconds between attempts to open a lost vehicle's closed link again.
REOPEN_EVERY_WALL_S = 1.0
#: Wall seconds the end of a run reads silent lost UAVs' links before calling them still silent.
SILENT_GRACE_WALL_S = 1.0
#: Modes that count as made safe (RTL lands at home; LAND set by anyone is as good).
SAFE_MODES = (FlightMode.LAND, FlightMode.RTL)


@dataclass
class LostUav:
    """One lost UAV's state.

    Attributes:
        uav: its id; step: the mission step it was lost at.
        client: its autopilot client (link kept open), None while the link is closed.
        beats: the client's HEARTBEAT count when lost (a larger count = it answered again).
        outcome: ``silent`` (not heard since), ``sent`` (told, not yet confirmed), ``safe``
            (confirmed in LAND/RTL, or disarmed), ``gave up`` (never confirmed), ``landed``
            (disarmed after the final LAND), ``unreachable`` (at the end: link could not be opened).
        commands: DO_SET_MODE sent so far; last_command_s: the vehicle clock at the last one (s).
    """

    uav: int
    step: int
    client: VehicleClient | None
    beats: int
    outcome: str = "silent"
    commands: int = 0
    last_command_s: float = -1e18
    next_open_wall: float = 0.0


class LostUavs:
    """The run's lost UAVs (see the module doc).

    Args:
        action: ``"land"`` or ``"rtl"`` (``sitl.lost_uav_action``).
        reopen: opens UAV ``i``'s autopilot link again, at once or not at all (raises LinkError).
        events: the run's event log (appended to).
    """

    def __init__(self, action: str, reopen: Callable[[int], VehicleClient], events: list[str]) -> None:
        self.mode = FlightMode.RTL if action == "rtl" else FlightMode.LAND
        self.reopen = reopen
        self.events = events
        self.uavs: dict[int, LostUav] = {}

    def add(self, uav: int, step: int, client: VehicleClient | None) -> None:
        """UAV ``uav`` was lost at ``step``; ``client``: its autopilot client, if its link is still open."""
        if client is not None and client.link.closed:
            client = None
        self.uavs[uav] = LostUav(uav, step, client, client.n_heartbeats if client is not None else 0)

    def outcomes(self) -> dict[str, str]:
        """``{uav: outcome}`` (summary.json ``sitl.lost_uavs``)."""
        return {str(i): u.outcome for i, u in sorted(self.uavs.items())}

    # -- during the mission --------------------------------------------------------------------
    def service(self, step: int) -> None:
        """Read every lost UAV's link (opening closed ones again when due); tell those that answered
        again to LAND/RTL and confirm it from their HEARTBEAT. Never raises, never blocks."""
        for u in self.uavs.values():
            if u.outcome in ("safe", "gave up", "landed"):
                continue
            if not self._reach(u, time.monotonic() >= u.next_open_wall):
                continue
            if u.client.n_heartbeats <= u.beats:
                continue  # not heard again yet
            self._judge(u, f"step {step}")

    def _reach(self, u: LostUav, may_open: bool) -> bool:
        """Read ``u``'s link (opened again if closed and ``may_open``); False if it is not open."""
        if u.client is None or u.client.link.closed:
            u.client = None
            if not may_open:
                return False
            u.next_open_wall = time.monotonic() + REOPEN_EVERY_WALL_S
            try:
                u.client = self.reopen(u.uav)
            except (LinkError, OSError):
                return False
            u.beats = 0
        try:
            u.client.pump()
        except (LinkError, OSError):
            u.client.link.close()
            u.client = None
            return False
        return True

    def _judge(self, u: LostUav, when: str) -> None:
        c = u.client
        name = c.mode_label(self.mode)
        if not c.armed or any(c.profile.is_mode(c.mode, m) for m in SAFE_MODES):
            if u.outcome == "sent":
                self.events.append(f"{when}: UAV {u.uav} answered again: {name} confirmed "
                                   f"(HEARTBEAT: {c.state()})")
            else:
                self.events.append(f"{when}: UAV {u.uav} answered again: already safe ({c.state()})")
            u.outcome = "safe"
            return
        if c.autopilot_now() - u.last_command_s < 1.0:
            return  # wait a second of its clock for the HEARTBEAT to show it
        if u.commands >= MAX_COMMANDS:
            u.outcome = "gave up"
            self.events.append(f"{when}: UAV {u.uav}: {name} not confirmed after {u.commands} commands "
                               f"({c.state()}); tried again at the end")
            return
        try:
            c.send_mode(self.mode)
        except (LinkError, OSError):
            return
        u.commands += 1
        u.last_command_s = c.autopilot_now()
        if u.outcome != "sent":
            u.outcome = "sent"
            self.events.append(f"{when}: UAV {u.uav} answered again: {name} sent ({c.state()})")

    # -- at the end ----------------------------------------------------------------------------
    def final_tasks(self) -> list[Iterator[None]]:
        """One more try for every lost UAV not yet down (see the module doc): the tasks to drive
        with the others' landing; silent or unreachable ones are handled here and are events."""
        tasks, silent = [], []
        for u in self.uavs.values():
            if u.outcome == "landed" or (u.outcome == "safe" and u.client is not None and not u.client.armed):
                continue
            if not self._reach(u, True):
                self._unreachable(u, "its link cannot be opened")
            elif u.client.n_heartbeats <= u.beats:  # silent: the command waits in its socket
                try:
                    u.client.send_mode(self.mode)
                    silent.append(u)
                except (LinkError, OSError):
                    self._unreachable(u, "its link closed")
            else:
                tasks.append(self._final(u))
        return tasks + self._settle_silent(silent)

    def _settle_silent(self, silent: list[LostUav]) -> list[Iterator[None]]:
        """Read the silent ones for up to :data:`SILENT_GRACE_WALL_S`: a killed autopilot's sockets
        close one by one as its process exits (on a loaded machine tens of ms apart), so a link
        still open when its sibling closed may close now (unreachable), or a frozen one answer."""
        tasks = []
        deadline = time.monotonic() + SILENT_GRACE_WALL_S
        while silent and time.monotonic() < deadline:
            time.sleep(0.02)
            for u in list(silent):
                if not self._reach(u, False):
                    silent.remove(u)
                    self._unreachable(u, "its link closed")
                elif u.client.n_heartbeats > u.beats:
                    silent.remove(u)
                    tasks.append(self._final(u))
        for u in silent:
            self.events.append(f"end: lost UAV {u.uav} still silent: {u.client.mode_label(self.mode)} sent "
                               "without an answer")
        return tasks

    def _unreachable(self, u: LostUav, why: str) -> None:
        u.outcome = "unreachable"
        self.events.append(f"end: lost UAV {u.uav} cannot be reached ({why}): not made safe")

    def _final(self, u: LostUav) -> Iterator[None]:
        """LAND and wait for disarm, or RTL set (it lands at home on its own)."""
        try:
            if self.mode == FlightMode.LAND:
                yield from u.client.land()
                u.outcome = "landed"
            elif not u.client.profile.is_mode(u.client.mode, FlightMode.RTL):
                yield from u.client.set_mode(FlightMode.RTL)
                u.outcome = "safe"
            self.events.append(f"end: lost UAV {u.uav} {u.outcome} ({u.client.state()})")
        except (VehicleError, LinkError) as exc:
            self.events.append(f"end: lost UAV {u.uav}: {exc}")

    def close(self) -> None:
        """Close every kept link (flushes their tlogs)."""
        for u in self.uavs.values():
            if u.client is not None:
                try:
                    u.client.link.close()
                except (OSError, LinkError):
                    pass
