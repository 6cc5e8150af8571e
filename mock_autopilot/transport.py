"""Sockets: TCP servers laid out as SITL serial ports, UDP outputs, the lockstep control port.

Every socket is non-blocking and owned by exactly one object here. Reading returns decoded
messages; writing queues bytes and flushes what the kernel takes. A client that vanishes,
sends junk or stops reading affects only itself.
"""

from __future__ import annotations

import errno
import socket
from dataclasses import dataclass

from mock_autopilot import codec
from mock_autopilot.channel import Channel

#: A client that stops reading keeps at most this much queued; older bytes are dropped, as a
#: serial link drops what its buffer cannot hold.
MAX_QUEUED_BYTES = 1 << 20
_RECV_BYTES = 65536


class TransportError(OSError):
    """A socket could not be opened (port in use, bad address)."""


@dataclass(frozen=True)
class UdpOutSpec:
    """``--out udp:HOST:PORT``."""

    host: str
    port: int

    @classmethod
    def parse(cls, text: str) -> "UdpOutSpec":
        parts = text.split(":")
        if len(parts) != 3 or parts[0].lower() not in ("udp", "udpout"):
            raise ValueError(f"--out wants udp:HOST:PORT, got {text!r}")
        return cls(parts[1], int(parts[2]))


class TcpClient:
    """One accepted TCP connection on a channel: its parser and its output queue."""

    def __init__(self, sock: socket.socket, channel: Channel) -> None:
        self.sock = sock
        self.channel = channel
        self.parser = codec.new_parser()
        self.out = bytearray()
        self.closed = False
        sock.setblocking(False)
        try:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError:
            pass

    def write(self, data: bytes) -> None:
        if self.closed:
            return
        self.out += data
        if len(self.out) > MAX_QUEUED_BYTES:
            del self.out[:len(self.out) - MAX_QUEUED_BYTES]

    def flush(self) -> None:
        while self.out and not self.closed:
            try:
                sent = self.sock.send(self.out)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.close()
                return
            del self.out[:sent]

    def read(self) -> list:
        """All messages readable now (non-blocking); closes on EOF or error."""
        msgs: list = []
        while not self.closed:
            try:
                data = self.sock.recv(_RECV_BYTES)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.close()
                break
            if not data:
                self.close()
                break
            msgs.extend(codec.parse(self.parser, data))
        return msgs

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        _detach_and_close(self)


def _detach_and_close(sink) -> None:
    """Stop a channel sending to ``sink`` and close its socket (already-closed is fine)."""
    if sink in sink.channel.sinks:
        sink.channel.sinks.remove(sink)
    try:
        sink.sock.close()
    except OSError:
        pass


def _listen(host: str, port: int, backlog: int) -> socket.socket:
    """A non-blocking listening TCP socket; a busy port raises :class:`TransportError` naming it."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise TransportError(exc.errno or errno.EADDRINUSE, f"cannot listen on {host}:{port}: {exc.strerror}") from exc
    sock.listen(backlog)
    sock.setblocking(False)
    return sock


class TcpServer:
    """A listening socket for one channel (one SITL serial port); many clients allowed."""

    def __init__(self, host: str, port: int, channel: Channel) -> None:
        self.channel = channel
        self.clients: list[TcpClient] = []
        self.sock = _listen(host, port, backlog=16)
        self.host, self.port = self.sock.getsockname()[:2]

    @property
    def endpoint(self) -> str:
        return f"tcp:{self.host}:{self.port}"

    def accept(self) -> None:
        """Accept every pending connection."""
        while True:
            try:
                sock, _ = self.sock.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            client = TcpClient(sock, self.channel)
            self.clients.append(client)
            self.channel.sinks.append(client)

    def read(self) -> list:
        self.accept()
        msgs: list = []
        for c in self.clients:
            msgs.extend(c.read())
        self.clients = [c for c in self.clients if not c.closed]
        return msgs

    def flush(self) -> None:
        for c in self.clients:
            c.flush()
        self.clients = [c for c in self.clients if not c.closed]

    def close(self) -> None:
        for c in self.clients:
            c.close()
        self.clients = []
        try:
            self.sock.close()
        except OSError:
            pass


class UdpOut:
    """A UDP destination (``--out``): sends there, reads whatever comes back to our port."""

    def __init__(self, spec: UdpOutSpec, channel: Channel) -> None:
        self.spec = spec
        self.channel = channel
        self.parser = codec.new_parser()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1" if spec.host in ("127.0.0.1", "localhost") else "", 0))
        self.sock.setblocking(False)
        self.dest = (spec.host, spec.port)
        self.queue: list[bytes] = []
        channel.sinks.append(self)

    @property
    def endpoint(self) -> str:
        return f"udp:{self.spec.host}:{self.spec.port}"

    def write(self, data: bytes) -> None:
        self.queue.append(data)
        if len(self.queue) > 4096:
            del self.queue[:-4096]

    def flush(self) -> None:
        # One datagram per message, as ArduPilot's UDP ports send.
        for data in self.queue:
            try:
                self.sock.sendto(data, self.dest)
            except OSError:
                break   # nobody listening (ICMP refused) or buffer full: drop, like UDP
        self.queue.clear()

    def read(self) -> list:
        msgs: list = []
        while True:
            try:
                data, _ = self.sock.recvfrom(_RECV_BYTES)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break   # e.g. ECONNREFUSED from an earlier send
            msgs.extend(codec.parse(self.parser, data))
        return msgs

    def close(self) -> None:
        _detach_and_close(self)


class ControlServer:
    """The lockstep control port: line protocol, one or more controllers.

    Lines in: ``step SECONDS``, ``time``, ``quit``. Lines out: ``ok SIM_TIME_US`` or
    ``err TEXT``. The owner drives it through ``poll()`` and ``reply()``.
    """

    def __init__(self, host: str, port: int) -> None:
        self.sock = _listen(host, port, backlog=4)
        self.host, self.port = self.sock.getsockname()[:2]
        self.conns: list[tuple[socket.socket, bytearray]] = []

    def fileno_list(self) -> list[socket.socket]:
        return [self.sock] + [c for c, _ in self.conns]

    def poll(self) -> list[tuple[socket.socket, str]]:
        """Accept controllers and return every complete command line received."""
        while True:
            try:
                s, _ = self.sock.accept()
            except (BlockingIOError, InterruptedError, OSError):
                break
            s.setblocking(True)
            s.settimeout(5.0)
            s.setblocking(False)
            self.conns.append((s, bytearray()))
        lines: list[tuple[socket.socket, str]] = []
        alive = []
        for s, buf in self.conns:
            ok = True
            while True:
                try:
                    data = s.recv(4096)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    ok = False
                    break
                if not data:
                    ok = False
                    break
                buf += data
                if len(buf) > 65536:
                    buf.clear()
            while b"\n" in buf:
                line, _, rest = bytes(buf).partition(b"\n")
                buf[:] = rest
                lines.append((s, line.decode("ascii", "replace").strip()))
            if ok:
                alive.append((s, buf))
            else:
                s.close()
        self.conns = alive
        return lines

    @staticmethod
    def reply(sock: socket.socket, text: str) -> None:
        try:
            sock.setblocking(True)
            sock.sendall((text + "\n").encode("ascii"))
            sock.setblocking(False)
        except OSError:
            pass

    def close(self) -> None:
        for s, _ in self.conns:
            s.close()
        self.conns = []
        self.sock.close()
