"""One MAVLink channel of a vehicle: its packer, its message intervals and its clients.

A channel is what ArduPilot calls a GCS_MAVLINK instance (one per serial port). Streams and
sequence numbers are per channel; every client attached to the channel (several TCP
connections to one port, or one UDP destination) receives everything the channel sends.
"""

from __future__ import annotations

from typing import Protocol

from mock_autopilot import codec
from mock_autopilot.codec import Packer


class Sink(Protocol):
    """Anything that queues bytes for a client (a TCP connection, a UDP destination)."""

    def write(self, data: bytes) -> None: ...


class Channel:
    """Per-channel state: packer, message intervals (us) and next due times (sim us)."""

    def __init__(self, name: str, sysid: int, link_index: int = 0, signing=None) -> None:
        """``link_index``: ArduPilot's channel number (SERIAL0 = 0, the trusted link for
        signing); ``signing``: the vehicle's :class:`mock_autopilot.signing.Signing`."""
        self.name = name
        self.link_index = link_index
        self.signing = signing
        self.packer = Packer(sysid)
        if signing is not None:
            signing.attach_packer(self.packer, link_index)
        self.sinks: list[Sink] = []
        self.intervals_us: dict[int, int] = {}
        self.next_due_us: dict[int, int] = {}

    def new_parser(self):
        """A parser for one connection of this channel (checks signatures once a key is set)."""
        parser = codec.new_parser()
        if self.signing is not None:
            self.signing.attach_parser(parser, self.link_index)
        return parser

    @property
    def active(self) -> bool:
        """True when someone listens (no packing work is done for an unheard channel)."""
        return bool(self.sinks)

    def send(self, data: bytes) -> None:
        """Queue ``data`` for every client of this channel."""
        for sink in self.sinks:
            sink.write(data)

    def set_interval(self, msg_id: int, interval_us: int, now_us: int) -> None:
        """Stream ``msg_id`` every ``interval_us`` (0 or less stops it), first one now."""
        if interval_us <= 0:
            self.intervals_us.pop(msg_id, None)
            self.next_due_us.pop(msg_id, None)
            return
        self.intervals_us[msg_id] = int(interval_us)
        self.next_due_us[msg_id] = int(now_us)

    def restart_streams(self, now_us: int, keep: frozenset[int] = frozenset()) -> None:
        """Make every stream (but those in ``keep``) due at ``now_us``, then every interval
        from there: ArduPilot's scheduler starts its streams when it starts running."""
        for msg_id in self.next_due_us:
            if msg_id not in keep:
                self.next_due_us[msg_id] = int(now_us)

    def due(self, now_us: int) -> list[int]:
        """Message ids due at ``now_us``; their next due times move on by one interval."""
        out = []
        for msg_id, t in self.next_due_us.items():
            if t <= now_us:
                out.append(msg_id)
                nxt = t + self.intervals_us[msg_id]
                # Fell behind (e.g. a long lockstep step): resume from now, as ArduPilot's
                # scheduler does, rather than bursting the backlog.
                self.next_due_us[msg_id] = nxt if nxt > now_us else now_us + self.intervals_us[msg_id]
        return out
