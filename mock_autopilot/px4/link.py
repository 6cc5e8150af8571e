"""PX4 SITL's MAVLink UDP links: one socket per link, bound to a local port, talking to one partner.

As ``mavlink_main.cpp`` / ``mavlink_receiver.cpp`` (v1.15.2) do for ``mavlink start -u LOCAL
-o REMOTE``: datagrams go to 127.0.0.1:REMOTE from the start; the first datagram received from
anyone makes its sender the partner (PX4 locks on while the partner is still localhost), and
from then on everything goes there. Every datagram received is read, whoever sent it. Without a
REMOTE (free-port mode) the link is silent until its first datagram.

``px4-rc.mavlink`` lays the links out per instance N: the offboard API link listens on 14580+N and
sends to 14540+N (onboard mode), the GCS link listens on 18570+N and sends to 14550.
"""

from __future__ import annotations

import errno
import socket
from dataclasses import dataclass

from mock_autopilot import codec
from mock_autopilot.channel import Channel
from mock_autopilot.transport import TransportError

_RECV_BYTES = 65536


@dataclass(frozen=True)
class Px4Ports:
    """Where the PX4 profile's links live. ``*_local_base + N`` is instance N's listening port
    (0: any free port); ``offboard_remote_base + N`` / ``gcs_remote`` where it sends unasked
    (None: nowhere until a datagram arrives). ``gcs`` False: no GCS link."""

    offboard_local_base: int = 14580
    offboard_remote_base: int | None = 14540
    gcs_local_base: int = 18570
    gcs_remote: int | None = 14550
    gcs: bool = True

    @classmethod
    def free(cls) -> "Px4Ports":
        """Free local ports, no fixed destination (tests, parallel runs): each link answers whoever
        sends to it first. No GCS link."""
        return cls(0, None, 0, None, gcs=False)

    def offboard_remote(self, n: int) -> int | None:
        """Instance n's offboard destination port; from 10 instances on PX4 uses 14549 for all."""
        if self.offboard_remote_base is None:
            return None
        return self.offboard_remote_base + (n if n <= 9 or self.offboard_remote_base != 14540 else 9)


class Px4UdpLink:
    """One PX4 MAVLink UDP link for one channel (the fleet reads, flushes and closes it)."""

    def __init__(self, channel: Channel, host: str, local_port: int, remote_port: int | None) -> None:
        self.channel = channel
        self.parser = channel.new_parser()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, local_port))
        except OSError as exc:
            self.sock.close()
            raise TransportError(exc.errno or errno.EADDRINUSE,
                                 f"cannot bind UDP {host}:{local_port}: {exc.strerror}") from exc
        self.sock.setblocking(False)
        self.fd = self.sock.fileno()
        self.host, self.port = self.sock.getsockname()[:2]
        self.partner: tuple[str, int] | None = None if remote_port is None else ("127.0.0.1", remote_port)
        self._locked = False
        self.queue: list[bytes] = []
        if self.partner is not None:
            channel.sinks.append(self)

    @property
    def endpoint(self) -> str:
        """Where a client sends to reach this link (``udpout:`` for pymavlink)."""
        return f"udp:{self.host}:{self.port}"

    def write(self, data: bytes) -> None:
        self.queue.append(data)
        if len(self.queue) > 4096:
            del self.queue[:-4096]

    def flush(self) -> None:
        # one datagram per message; nobody listening (ICMP refused) or a full buffer: dropped
        if self.partner is not None:
            for data in self.queue:
                try:
                    self.sock.sendto(data, self.partner)
                except OSError:
                    break
        self.queue.clear()

    def read(self) -> list:
        msgs: list = []
        while True:
            try:
                data, addr = self.sock.recvfrom(_RECV_BYTES)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break          # e.g. ECONNREFUSED reported for an earlier send
            if not self._locked:
                # the partner is still localhost: the first sender becomes it
                self._locked = True
                self.partner = (addr[0], addr[1])
                if self not in self.channel.sinks:
                    self.channel.sinks.append(self)
            msgs.extend(codec.parse(self.parser, data))
        return msgs

    def close(self) -> None:
        if self in self.channel.sinks:
            self.channel.sinks.remove(self)
        try:
            self.sock.close()
        except OSError:
            pass
