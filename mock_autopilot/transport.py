"""Sockets: TCP servers laid out as SITL serial ports, UDP outputs, the lockstep control port.

Every socket is non-blocking and owned by exactly one object here. Reading returns decoded
messages; writing queues bytes and flushes what the kernel takes. A client that vanishes,
sends junk or stops reading affects only itself.
"""

from __future__ import annotations

import errno
import select
import socket
import time
from dataclasses import dataclass

from mock_autopilot import codec
from mock_autopilot.channel import Channel

#: A client that stops reading keeps at most this much queued; older bytes are dropped, as a
#: serial link drops what its buffer cannot hold.
MAX_QUEUED_BYTES = 1 << 20
_RECV_BYTES = 65536
#: poll() events after which a socket must be read to its end (EOF or error), not just once.
_POLL_END = select.POLLHUP | select.POLLERR | select.POLLNVAL | getattr(select, "POLLRDHUP", 0) \
    if hasattr(select, "poll") else 0


class Readiness:
    """Which of the fleet's sockets have something to read, from one ``poll()`` per turn.

    ``snapshot(fds)`` returns ``{fd: events}`` for the ready ones (the others would only answer
    EAGAIN), or None where ``select.poll`` is missing (then every socket is tried, as before).
    """

    def __init__(self) -> None:
        self._fds: tuple[int, ...] | None = None
        self._poll = None

    def snapshot(self, fds: tuple[int, ...]) -> dict[int, int] | None:
        if not hasattr(select, "poll"):  # pragma: no cover - Windows
            return None
        if fds != self._fds:
            self._poll = select.poll()
            mask = select.POLLIN | getattr(select, "POLLRDHUP", 0)
            for fd in fds:
                if fd >= 0:
                    self._poll.register(fd, mask)
            self._fds = fds
        return dict(self._poll.poll(0))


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
        if len(parts) != 3 or parts[0].lower() not in ("udp", "udpout") or not parts[1]:
            raise ValueError(f"--out wants udp:HOST:PORT, got {text!r}")
        try:
            port = int(parts[2])
        except ValueError:
            raise ValueError(f"--out {text}: port {parts[2]!r} is not a number") from None
        if not 1 <= port <= 65535:
            raise ValueError(f"--out {text}: port {port} is not in 1..65535")
        return cls(parts[1], port)


class TcpClient:
    """One accepted TCP connection on a channel: its parser and its output queue."""

    def __init__(self, sock: socket.socket, channel: Channel) -> None:
        self.sock = sock
        self.channel = channel
        self.parser = channel.new_parser()
        self.out = bytearray()
        self.closed = False
        self.fd = sock.fileno()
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

    def read(self, events: int | None = None) -> list:
        """All messages readable now (non-blocking); closes on EOF or error.

        ``events``: what ``poll()`` reported for this socket just before (None: unknown). With
        plain POLLIN (no hang-up, no error), a read shorter than the buffer took everything
        there was, so the EAGAIN read that would follow is skipped.
        """
        msgs: list = []
        once = events is not None and not events & _POLL_END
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
            if once and len(data) < _RECV_BYTES:
                break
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
        self.fd = self.sock.fileno()
        self.host, self.port = self.sock.getsockname()[:2]

    @property
    def endpoint(self) -> str:
        return f"tcp:{self.host}:{self.port}"

    def fds(self) -> list[int]:
        """The listening socket's and every client's file descriptor (for :class:`Readiness`)."""
        return [self.fd] + [c.fd for c in self.clients]

    def accept(self) -> list[TcpClient]:
        """Accept every pending connection; returns the new clients."""
        new: list[TcpClient] = []
        while True:
            try:
                sock, _ = self.sock.accept()
            except (BlockingIOError, InterruptedError):
                return new
            except OSError:
                return new
            client = TcpClient(sock, self.channel)
            self.clients.append(client)
            self.channel.sinks.append(client)
            new.append(client)

    def read(self, ready: dict[int, int] | None = None) -> list:
        """Accept, then every message from every client (in order).

        ``ready``: :meth:`Readiness.snapshot` taken just before; sockets it does not list have
        nothing to read and are skipped (a client accepted now is always read). None: try all.
        """
        msgs: list = []
        if ready is None:
            self.accept()
            for c in self.clients:
                msgs.extend(c.read())
        else:
            new = self.accept() if self.fd in ready else ()
            for c in self.clients:
                if c in new:
                    msgs.extend(c.read())
                else:
                    ev = ready.get(c.fd)
                    if ev:
                        msgs.extend(c.read(ev))
        self.clients = [c for c in self.clients if not c.closed]
        return msgs

    def flush(self) -> None:
        if not self.clients:  # most ports have nobody connected: nothing to send or forget
            return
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

    def __init__(self, spec: UdpOutSpec, channel: Channel, bind_host: str = "127.0.0.1") -> None:
        """Bind to ``bind_host`` (the fleet's --host, any free port) and connect to the
        destination: the kernel then delivers only datagrams from that peer, so a packet
        from anyone else never reaches the vehicle."""
        self.spec = spec
        self.channel = channel
        self.parser = channel.new_parser()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((bind_host, 0))
            self.sock.connect((spec.host, spec.port))
        except OSError as exc:
            self.sock.close()
            raise TransportError(exc.errno or errno.EADDRNOTAVAIL,
                                 f"--out {spec.host}:{spec.port} from {bind_host}: {exc.strerror or exc}") from exc
        self.sock.setblocking(False)
        self.fd = self.sock.fileno()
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
                self.sock.send(data)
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


class _Controller:
    """One lockstep controller connection: bytes in, replies not yet written out."""

    def __init__(self, sock: socket.socket, now_s: float) -> None:
        self.sock = sock
        self.inbuf = bytearray()
        self.out = bytearray()
        self.last_progress_s = now_s    # last time a reply byte got out (or it connected)
        self.closed = False

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            try:
                self.sock.close()
            except OSError:
                pass


class ControlServer:
    """The lockstep control port: line protocol, one or more controllers.

    Lines in: ``step SECONDS``, ``time``, ``quit``. Lines out: ``ok SIM_TIME_US`` or
    ``err TEXT``. The owner drives it through ``poll()``, ``reply()`` and ``flush()``.
    Nothing here ever blocks: replies are queued and written as the peer reads them; a
    controller that stops reading is dropped once MAX_PENDING_BYTES of replies wait or
    none of them has moved for STALL_TIMEOUT_S; one that sends a line longer than
    MAX_LINE_BYTES is dropped; at most MAX_LINES_PER_POLL lines are taken from one
    controller per turn, so a flood from one never starves the others.
    """

    MAX_PENDING_BYTES = 64 * 1024
    STALL_TIMEOUT_S = 5.0
    MAX_LINE_BYTES = 4096
    MAX_LINES_PER_POLL = 256

    def __init__(self, host: str, port: int) -> None:
        self._clock = time.monotonic
        self.sock = _listen(host, port, backlog=4)
        self.host, self.port = self.sock.getsockname()[:2]
        self.conns: list[_Controller] = []
        self._by_sock: dict[socket.socket, _Controller] = {}
        self.dropped = 0    # controllers dropped for not reading or for junk

    def fileno_list(self) -> list[socket.socket]:
        """Sockets to wait on for reading (listener and controllers)."""
        return [self.sock] + [c.sock for c in self.conns]

    def writers(self) -> list[socket.socket]:
        """Controller sockets with replies waiting to be written."""
        return [c.sock for c in self.conns if c.out]

    def has_pending_lines(self) -> bool:
        """True when complete lines are buffered (left over by MAX_LINES_PER_POLL)."""
        return any(b"\n" in c.inbuf for c in self.conns)

    def poll(self) -> list[tuple[socket.socket, str]]:
        """Accept controllers and return the complete command lines received."""
        self._accept()
        lines: list[tuple[socket.socket, str]] = []
        for c in self.conns:
            self._read(c)
            n = 0
            while not c.closed and n < self.MAX_LINES_PER_POLL and b"\n" in c.inbuf:
                line, _, rest = bytes(c.inbuf).partition(b"\n")
                c.inbuf[:] = rest
                lines.append((c.sock, line.decode("ascii", "replace").strip()))
                n += 1
            if len(c.inbuf) > self.MAX_LINE_BYTES and b"\n" not in c.inbuf:
                self._drop(c)
        self._prune()
        return lines

    def _accept(self) -> None:
        while True:
            try:
                s, _ = self.sock.accept()
            except (BlockingIOError, InterruptedError, OSError):
                return
            s.setblocking(False)
            c = _Controller(s, self._clock())
            self.conns.append(c)
            self._by_sock[s] = c

    def _read(self, c: _Controller) -> None:
        while not c.closed and len(c.inbuf) <= self.MAX_LINE_BYTES * self.MAX_LINES_PER_POLL:
            try:
                data = c.sock.recv(4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                c.close()
                return
            if not data:
                c.close()
                return
            c.inbuf += data

    def reply(self, sock: socket.socket, text: str) -> None:
        """Queue one reply line for the controller on ``sock`` (written by ``flush``)."""
        c = self._by_sock.get(sock)
        if c is None or c.closed:
            return
        c.out += (text + "\n").encode("ascii", "replace")

    def flush(self) -> None:
        """Write queued replies as far as each peer takes them; drop a controller whose
        replies pile up (MAX_PENDING_BYTES) or have not moved for STALL_TIMEOUT_S."""
        now = self._clock()
        for c in self.conns:
            if c.out:
                self._write(c)
                if c.out and (len(c.out) > self.MAX_PENDING_BYTES
                              or now - c.last_progress_s > self.STALL_TIMEOUT_S):
                    self._drop(c)
            elif not c.closed:
                c.last_progress_s = now
        self._prune()

    def _write(self, c: _Controller) -> None:
        while c.out and not c.closed:
            try:
                sent = c.sock.send(c.out)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                c.close()
                return
            del c.out[:sent]
            c.last_progress_s = self._clock()

    def _drop(self, c: _Controller) -> None:
        self.dropped += 1
        c.close()

    def _prune(self) -> None:
        for c in [c for c in self.conns if c.closed]:
            self.conns.remove(c)
            self._by_sock.pop(c.sock, None)

    def close(self) -> None:
        for c in self.conns:
            c.close()
        self.conns = []
        self._by_sock = {}
        self.sock.close()
