"""The only module of the bridge that owns sockets: framed MAVLink over loopback/remote TCP.

A :class:`MavLink` wraps one connected TCP socket: ``send(msg)`` encodes with this end's identity,
``poll(timeout_s)`` returns every well-formed message that has arrived (bad frames and NaN fields
dropped by :class:`~bridge.sitl.codec.FastDecoder`), and every frame both ways goes to the link's
``.tlog`` with the injected clock's timestamp. :class:`Server` accepts links (the ground station
and the radio hub are servers; planners are clients).

URLs: ``tcp:HOST:PORT`` connects. (ArduPilot SITL and the bundled mock listen on TCP 5760+10i.)
"""

from __future__ import annotations

import errno
import select
import socket
import time
from typing import Callable

from bridge.sitl import codec
from bridge.sitl.tlog import TlogWriter


class LinkError(RuntimeError):
    """A link failed (refused, reset, closed by the peer)."""


class LinkClosed(LinkError):
    """The peer closed the link (or it was reset)."""


def parse_url(url: str) -> tuple[str, int]:
    """``tcp:HOST:PORT`` -> (host, port); raises ValueError on anything else."""
    parts = url.strip().split(":")
    if len(parts) != 3 or parts[0] != "tcp" or not parts[2].isdigit():
        raise ValueError(f"bad link URL {url!r}: expected tcp:HOST:PORT, e.g. tcp:127.0.0.1:5760")
    return parts[1], int(parts[2])


class MavLink:
    """One MAVLink link over a connected socket.

    Args:
        sock: connected TCP socket (made non-blocking here).
        sysid, compid: this end's identity for what it sends.
        clock: seconds for tlog timestamps (simulated in lockstep, wall in real time).
        tlog: optional writer receiving every frame both ways.
        name: for error messages.
    """

    def __init__(self, sock: socket.socket, sysid: int, compid: int, clock: Callable[[], float],
                 tlog: TlogWriter | None = None, name: str = "link") -> None:
        sock.setblocking(False)
        try:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError:
            pass
        self.sock = sock
        self.name = name
        self._enc = codec.new_encoder(sysid, compid)
        self._dec = codec.FastDecoder()
        self._clock = clock
        self.tlog = tlog
        self._out = bytearray()
        self.closed = False
        self.bytes_in = 0
        self.bytes_out = 0
        self.codec_s = 0.0  # time spent in MAVLink encode/decode (for the benchmark)

    @property
    def dropped(self) -> int:
        """Frames thrown away by the decoder (garbage, CRC, NaN)."""
        return self._dec.dropped

    def fileno(self) -> int:
        """For select()."""
        return self.sock.fileno()

    def send(self, msg) -> bytes:
        """Encode ``msg`` with this end's identity and send it; returns the frame."""
        t0 = time.perf_counter()
        frame = codec.pack(self._enc, msg)
        self.codec_s += time.perf_counter() - t0
        self.send_frame(frame)
        return frame

    def send_frame(self, frame: bytes) -> None:
        """Send one already-encoded frame (logged as one tlog record)."""
        if self.tlog is not None:
            self.tlog.write(frame, self._clock())
        self._write(frame)

    def send_frames(self, frames: list[bytes]) -> None:
        """Send several frames in one write (fewer syscalls), each logged."""
        if self.tlog is not None:
            now = self._clock()
            for f in frames:
                self.tlog.write(f, now)
        self._write(b"".join(frames))

    def _write(self, data: bytes) -> None:
        if self.closed:
            raise LinkClosed(f"{self.name}: closed")
        self._out += data
        self._flush_out(block=True)

    def _flush_out(self, block: bool) -> None:
        deadline = time.monotonic() + 5.0
        while self._out:
            try:
                n = self.sock.send(self._out)
                self.bytes_out += n
                del self._out[:n]
            except (BlockingIOError, InterruptedError):
                if not block or time.monotonic() > deadline:
                    return
                select.select([], [self.sock], [], 0.05)
            except OSError as exc:
                self.closed = True
                raise LinkClosed(f"{self.name}: {exc}") from None

    def poll(self, timeout_s: float = 0.0) -> list:
        """Messages that arrived (waiting up to ``timeout_s`` for the first bytes)."""
        if self.closed:
            raise LinkClosed(f"{self.name}: closed")
        if timeout_s > 0.0:
            select.select([self.sock], [], [], timeout_s)
        chunks = []
        while True:
            try:
                data = self.sock.recv(1 << 16)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:
                self.closed = True
                if chunks:
                    break
                raise LinkClosed(f"{self.name}: {exc}") from None
            if not data:
                self.closed = True
                if chunks:
                    break
                raise LinkClosed(f"{self.name}: peer closed")
            chunks.append(data)
        if not chunks:
            return []
        data = b"".join(chunks)
        self.bytes_in += len(data)
        t0 = time.perf_counter()
        msgs = self._dec.feed(data)
        self.codec_s += time.perf_counter() - t0
        if self.tlog is not None and msgs:
            now = self._clock()
            for m in msgs:
                if isinstance(m, codec.AdsbBatch):
                    for f in m.frames:
                        self.tlog.write(f, now)
                else:
                    self.tlog.write(bytes(m.get_msgbuf()), now)
        return msgs

    def close(self) -> None:
        """Close the socket and flush the tlog (idempotent)."""
        self.closed = True
        try:
            self.sock.close()
        except OSError:
            pass
        if self.tlog is not None:
            self.tlog.flush()


def connect(url: str, sysid: int, compid: int, clock: Callable[[], float], timeout_s: float = 10.0,
            tlog: TlogWriter | None = None) -> MavLink:
    """Connect to ``tcp:HOST:PORT``, retrying refused connections until ``timeout_s`` (wall seconds).

    Raises:
        LinkError: nobody listens there within ``timeout_s``.
    """
    host, port = parse_url(url)
    deadline = time.monotonic() + timeout_s
    last = None
    while True:
        try:
            sock = socket.create_connection((host, port), timeout=max(0.1, min(2.0, timeout_s)))
            return MavLink(sock, sysid, compid, clock, tlog, name=url)
        except OSError as exc:
            last = exc
            if exc.errno not in (errno.ECONNREFUSED, errno.ECONNRESET, errno.ETIMEDOUT, None) \
                    or time.monotonic() > deadline:
                raise LinkError(f"cannot connect to {url}: {last}") from None
            time.sleep(0.05)


class Server:
    """A listening TCP socket handing out :class:`MavLink` s for each accepted client.

    Args:
        port: TCP port on 127.0.0.1 (0 = a free one; see :attr:`port`).
        sysid, compid: identity of what this server sends.
        clock: timestamps for tlogs.
    """

    def __init__(self, port: int, sysid: int, compid: int, clock: Callable[[], float], host: str = "127.0.0.1") -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._sock.bind((host, port))
        self._sock.listen(64)
        self._sock.setblocking(False)
        self.host = host
        self.port = self._sock.getsockname()[1]
        self._ids = (sysid, compid)
        self._clock = clock

    @property
    def url(self) -> str:
        """``tcp:HOST:PORT`` of this server."""
        return f"tcp:{self.host}:{self.port}"

    def accept(self) -> list[MavLink]:
        """Newly connected clients (non-blocking)."""
        out = []
        while True:
            try:
                sock, _ = self._sock.accept()
            except (BlockingIOError, InterruptedError):
                return out
            out.append(MavLink(sock, *self._ids, self._clock, name=f"{self.url}<-client"))

    def close(self) -> None:
        """Stop listening."""
        try:
            self._sock.close()
        except OSError:
            pass


def service_planner_links(server: "Server", pending: list, links: dict, on_messages: Callable,
                          on_join: Callable | None = None) -> list:
    """Accept planners on a world-side server, identify them, and hand on what they sent.

    A planner identifies itself with a HEARTBEAT from sysid ``uav_id + 1``; a newer link for the
    same UAV (a restarted planner) replaces the old one. ``links`` (uav -> link) is updated in
    place; closed links are forgotten.

    Args:
        server: the listening :class:`Server`.
        pending: accepted links not identified yet.
        links: identified links by UAV id.
        on_messages: called ``(uav, msgs)`` with every non-empty batch of decoded messages.
        on_join: called ``(uav)`` when a UAV's planner (re)connects, before its first messages.

    Returns:
        The links still waiting to identify themselves.
    """
    still = []
    for link in pending + server.accept():
        try:
            msgs = link.poll()
        except LinkClosed:
            continue
        ids = [m.get_srcSystem() for m in msgs if m.get_type() == "HEARTBEAT"]
        if not ids:
            still.append(link)
            continue
        uav = ids[0] - 1
        old = links.get(uav)
        if old is not None:
            old.close()
        links[uav] = link
        if on_join is not None:
            on_join(uav)
        on_messages(uav, msgs)
    for uav, link in list(links.items()):
        try:
            msgs = link.poll()
        except LinkClosed:
            del links[uav]
            continue
        if msgs:
            on_messages(uav, msgs)
    return still


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (for tests; the OS may reuse it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
