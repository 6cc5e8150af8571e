"""Framed MAVLink over TCP, UDP or a UART: with its transports (ports.py), the bridge's only socket code.

A :class:`MavLink` wraps one transport: ``send(msg)`` encodes with this end's identity,
``poll(timeout_s)`` returns every well-formed message that has arrived (bad frames and NaN fields
dropped by :class:`~bridge.sitl.mavlink.codec.FastDecoder`), and every frame both ways goes to the link's
``.tlog`` with the injected clock's timestamp. The interface is the same for every transport, so
nothing above this module knows which one it has. :class:`Server` accepts TCP links and
:class:`UdpServer` one link per UDP peer address, with the same interface (the ground station and
the radio hub are servers, ``bridge/sitl/mavlink/servers.py``; planners are clients).

URLs (:func:`parse_url`), with pymavlink's ``mavutil`` semantics:

- ``tcp:HOST:PORT``: connect (retrying refused connections until the timeout); ArduPilot SITL and
  the bundled mock listen on TCP 5760+10i.
- ``tcpin:HOST:PORT``: listen there and take the first peer that connects (ArduPilot
  ``--serial0 tcpclient:``).
- ``udpin:HOST:PORT`` (``udp:`` is the same): bind there and reply to whoever sent last
  (ArduPilot ``--serial0 udpclient:HOST:PORT``, ``mavlink-routerd`` ``UdpEndpoint`` in normal mode,
  the mock's ``--out udp:HOST:PORT``); nothing is sent before the first datagram arrives.
- ``udpout:HOST:PORT``: send there (from an ephemeral port) and read whatever comes back; the peer
  learns our address from our first frame, so the caller should speak first (a GCS HEARTBEAT).
- ``DEVICE[:BAUD]`` or ``DEVICE,BAUD`` (an absolute or ``./`` path, e.g. ``/dev/ttyUSB0:921600``):
  a serial port, raw 8N1 without flow control, default 115200 baud.

Framing: a byte stream (TCP, serial) may split frames anywhere and the decoder reassembles them;
over UDP a frame is never split across datagrams: ``send``/``send_frame`` put one frame in one
datagram (as ArduPilot sends), ``send_frames`` packs whole frames into datagrams of at most
:data:`MAX_DATAGRAM_BYTES`. UDP has no connection: a UDP link never raises :class:`LinkClosed` because a peer
went away (``poll()`` keeps returning ``[]``; a dead peer shows as telemetry silence) and a frame
that cannot be delivered (no peer yet, ICMP refused, socket buffer full) is dropped and counted in
:attr:`MavLink.frames_unsent`, as UDP drops it.

Signing (:meth:`MavLink.sign_with`, ``bridge/sitl/mavlink/signing.py``): a signed link signs every frame it
sends (``send``, ``send_frame`` and ``send_frames`` alike, so pre-packed frames are signed too) and
its decoder checks every received signature; docs/SITL.md "Signing".

Serial ports are driven through POSIX ``termios`` directly rather than pyserial: the bridge needs
only raw 8N1 at a standard rate and a file descriptor that ``select()`` accepts next to sockets,
which is about 30 lines, and that keeps the runtime dependencies to what they were (pyserial is
only pulled in by MAVProxy in the test extra). The cost: no Windows COM ports and no non-standard
rates (e.g. 250000); both are refused with a clear message.
"""

from __future__ import annotations

import errno
import functools
import select
import socket
import threading
import time
from contextlib import contextmanager
from typing import Callable

from bridge.forms.urls import LinkUrl, LinkUrlError, parse_url
from bridge.sitl.mavlink import codec
from bridge.sitl.mavlink.ports import (
    _DatagramPort,
    _Gone,
    _serial_port,
    _StreamPort,
    _tcp_port,
    termios,
)
from bridge.sitl.mavlink.signing import LinkSigning
from bridge.sitl.mavlink.tlog import TlogWriter

#: One thread at a time in any link's encoder, signing, tlog and socket: the setpoint keeper
#: (bridge/sitl/keeper.py) re-sends setpoints from its own thread, and a tlog may be shared
#: (sitl.gcs_out taps them all). Re-entrant: a send inside a send is the same thread.
_IO = threading.RLock()


def _serialized(method):
    @functools.wraps(method)
    def serialized(*args, **kwargs):
        with _IO:
            return method(*args, **kwargs)
    return serialized


class LinkError(RuntimeError):
    """A link failed (refused, reset, closed by the peer, nobody there within the timeout)."""


class LinkClosed(LinkError):
    """The peer closed the link (or it was reset, or the serial device went away)."""


#: poll() events after which a link must be read to its end (EOF or error), not just once.
_POLL_END = (select.POLLHUP | select.POLLERR | select.POLLNVAL | getattr(select, "POLLRDHUP", 0)
             if hasattr(select, "poll") else 0)


class Readiness:
    """One ``poll()`` over several links: ``events(links)`` gives per link its descriptor's poll
    events (0: nothing to read) or None when that cannot be told (a UDP server's peer link shares
    the server's socket; no ``select.poll``); pass it to :meth:`MavLink.poll`."""

    def __init__(self) -> None:
        self._fds: tuple[int, ...] | None = None
        self._poll = None

    def events(self, links) -> list[int | None]:
        fds = tuple(getattr(link, "poll_fd", -1) for link in links)
        if not hasattr(select, "poll"):  # pragma: no cover - Windows
            return [None] * len(fds)
        if fds != self._fds:
            self._poll = select.poll()
            mask = select.POLLIN | getattr(select, "POLLRDHUP", 0)
            for fd in set(fds):
                if fd >= 0:
                    self._poll.register(fd, mask)
            self._fds = fds
        ready = dict(self._poll.poll(0))
        return [None if fd < 0 else ready.get(fd, 0) for fd in fds]


class MavLink:
    """One MAVLink link over any transport (the same interface for TCP, UDP and serial).

    Args:
        sock: a connected TCP socket (made non-blocking here), or a transport built by
            :func:`connect`.
        sysid, compid: this end's identity for what it sends.
        clock: seconds for tlog timestamps (simulated in lockstep, wall in real time).
        tlog: optional writer receiving every frame both ways.
        name: for error messages (the URL).

    Attributes:
        sock: what ``select()`` waits on (the socket, or the serial port object).
        bytes_in, bytes_out: bytes received and handed to the kernel.
        codec_s: seconds spent in MAVLink encode/decode (for the benchmark).
        frames_unsent: UDP frames dropped on the way out (no peer yet, ICMP refused, buffer full);
            always 0 on streams, which raise :class:`LinkClosed` instead.
    """

    def __init__(self, sock, sysid: int, compid: int, clock: Callable[[], float],
                 tlog: TlogWriter | None = None, name: str = "link") -> None:
        self._port = _tcp_port(sock) if isinstance(sock, socket.socket) else sock
        self.sock = self._port.selectable
        #: this link's own descriptor for :class:`Readiness` (-1: shared or unknown, always read)
        self.poll_fd = getattr(self._port, "fd", -1)
        self.name = name
        self._enc = codec.new_encoder(sysid, compid)
        self._dec = codec.FastDecoder()
        self._clock = clock
        self.tlog = tlog
        self.closed = False
        self.bytes_in = 0
        self.codec_s = 0.0
        self.frames_unsent = 0
        self.signing: LinkSigning | None = None
        self._corked: list[list[bytes]] | None = None  # writes held back by corked()
        self._cork_owner = 0  # the thread that corked: another one's writes go out at once

    def sign_with(self, key: bytes, link_id: int, require: bool = True) -> LinkSigning:
        """Sign every frame sent from now on and check received signatures (``bridge/sitl/mavlink/signing.py``).

        Args:
            key: the 32-byte secret key.
            link_id: the signature's link byte (``signing.LINK_ID_*``).
            require: drop unsigned/wrong-key/replayed frames at once (False on an autopilot link
                until the autopilot has the key: ``signing.setup_autopilot``).
        """
        self.signing = LinkSigning(key, link_id, require)
        self._dec.signing = self.signing
        return self.signing

    @property
    def datagram(self) -> bool:
        """True for UDP: no connection state, a dead peer shows only as silence."""
        return self._port.datagram

    @property
    def joins_frames(self) -> bool:
        """True when frames sent back to back may go as one pre-joined block (the same bytes): an
        unsigned, unlogged stream (signing and the tlog take each frame on its own, UDP fits whole
        frames into datagrams)."""
        return self.signing is None and self.tlog is None and not self._port.datagram

    @property
    def bytes_out(self) -> int:
        """Bytes handed to the kernel so far."""
        return self._port.bytes_out

    @property
    def dropped(self) -> int:
        """Frames thrown away by the decoder (garbage, CRC, NaN)."""
        return self._dec.dropped

    def fileno(self) -> int:
        """For select()."""
        return self.sock.fileno()

    @_serialized
    def send(self, msg) -> bytes:
        """Encode ``msg`` with this end's identity and send it; returns the frame."""
        t0 = time.perf_counter()
        frame = codec.pack(self._enc, msg)
        if self.signing is not None:
            frame = self.signing.sign(frame)
        self.codec_s += time.perf_counter() - t0
        self.send_frame(frame)
        return frame

    @_serialized
    def send_fields(self, cls, *args) -> bytes:
        """``send(cls(*args))`` without building the message object (codec.pack_fields); returns the frame."""
        t0 = time.perf_counter()
        frame = codec.pack_fields(self._enc, cls, *args)
        if self.signing is not None:
            frame = self.signing.sign(frame)
        self.codec_s += time.perf_counter() - t0
        self.send_frame(frame)
        return frame

    @_serialized
    def send_frame(self, frame: bytes) -> None:
        """Send one already-encoded frame (logged as one tlog record; signed first on a signed link)."""
        if self.signing is not None:
            frame = self.signing.sign(frame)
        if self.tlog is not None:
            self.tlog.write(frame, self._clock())
        self._write([frame])

    @_serialized
    def send_frames(self, frames: list[bytes]) -> None:
        """Send several frames (one write on a stream, packed whole into few datagrams over UDP), each logged."""
        if self.signing is not None:
            sign = self.signing.sign
            frames = [sign(f) for f in frames]
        if self.tlog is not None:
            _log_all(self.tlog, frames, self._clock())
        self._write(list(frames))

    @contextmanager
    def corked(self):
        """Frames sent inside go out together when the block ends: one write on a stream (the
        same bytes in the same order), each send's frames as their own datagrams over UDP (as
        without the cork). Logged as they are sent; a closed link still raises at once."""
        if self._corked is not None:  # already corked: the outer block writes
            yield
            return
        self._corked, self._cork_owner = [], threading.get_ident()
        try:
            yield
        finally:
            held, self._corked = self._corked, None
            if held:
                if self._port.datagram:
                    for frames in held:
                        self._write(frames)
                else:
                    self._write([f for frames in held for f in frames])

    @_serialized
    def _write(self, frames: list[bytes]) -> None:
        if self.closed:
            raise LinkClosed(f"{self.name}: closed")
        if self._corked is not None and threading.get_ident() == self._cork_owner:
            self._corked.append(frames)
            return
        try:
            self.frames_unsent += self._port.write(frames)
        except _Gone as exc:
            self.closed = True
            raise LinkClosed(f"{self.name}: {exc}") from None

    @_serialized
    def poll(self, timeout_s: float = 0.0, events: int | None = None) -> list:
        """Messages that arrived (waiting up to ``timeout_s`` wall seconds for the first bytes).

        Args:
            events: what :class:`Readiness` saw on this link just before (None: not known). 0
                means nothing to read: no read is tried. Plain POLLIN on a stream (no hang-up,
                no error): a read shorter than the buffer took all there was, so the read that
                would only answer EAGAIN is skipped.

        Raises:
            LinkClosed: the link was closed here, or a stream's peer went away (never for UDP
                merely because the peer is silent).
        """
        if self.closed:
            raise LinkClosed(f"{self.name}: closed")
        if timeout_s > 0.0:
            select.select([self.sock], [], [], timeout_s)
        elif events is not None and not events:
            return []
        chunks = []
        once = events is not None and not events & _POLL_END and not self._port.datagram
        while True:
            try:
                data = self._port.recv()
            except _Gone as exc:
                self.closed = True
                if chunks:  # hand over what came before the end; the next poll raises
                    break
                raise LinkClosed(f"{self.name}: {exc}") from None
            if data is None:
                break
            chunks.append(data)
            if once and len(data) < _StreamPort.RECV_BYTES:
                break
        if not chunks:
            return []
        data = b"".join(chunks)
        self.bytes_in += len(data)
        t0 = time.perf_counter()
        msgs = self._dec.feed(data)
        self.codec_s += time.perf_counter() - t0
        if self.tlog is not None and msgs:
            frames: list[bytes] = []
            for m in msgs:
                if isinstance(m, codec.AdsbBatch):
                    frames += m.frames
                else:
                    frames.append(bytes(m.get_msgbuf()))
            _log_all(self.tlog, frames, self._clock())
        return msgs

    @_serialized
    def close(self) -> None:
        """Close the transport and flush the tlog (idempotent)."""
        self._port.close()  # every transport's close is idempotent
        self.closed = True
        if self.tlog is not None:
            self.tlog.flush()


def _log_all(tlog, frames: list[bytes], time_s: float) -> None:
    """Log ``frames`` at ``time_s``: one write_all() on a TlogWriter, else frame by frame."""
    write_all = getattr(tlog, "write_all", None)
    if write_all is not None:
        write_all(frames, time_s)
    else:
        for f in frames:
            tlog.write(f, time_s)


def _is_loopback(host: str) -> bool:
    return host == "localhost" or host.startswith("127.")


def _resolve(url: str, host: str, port: int, kind: int) -> tuple:
    try:
        infos = socket.getaddrinfo(host, port, socket.AF_INET, kind)
    except socket.gaierror as exc:
        raise LinkError(f"{url}: cannot resolve {host!r}: {exc.strerror}") from None
    return infos[0][4]


def connect(url: str | LinkUrl, sysid: int, compid: int, clock: Callable[[], float], timeout_s: float = 10.0,
            tlog: TlogWriter | None = None) -> MavLink:
    """Open the link ``url`` names (see the module doc for every form).

    ``tcp:`` retries refused connections and ``tcpin:`` waits for its peer, both until
    ``timeout_s`` wall seconds; ``udpin:``/``udpout:`` and serial ports open at once (UDP has
    nobody to wait for: the first datagram is the peer's hello).

    Raises:
        LinkUrlError: (a ValueError) the URL is malformed or names a missing serial device.
        LinkError: the link cannot be opened (refused until the timeout, nobody connected to
            ``tcpin:``, address in use, device busy or not a serial port).
    """
    u = url if isinstance(url, LinkUrl) else parse_url(url)
    name = str(url)
    if u.scheme == "tcp":
        return MavLink(_tcp_connect(name, u, timeout_s), sysid, compid, clock, tlog, name=name)
    if u.scheme == "tcpin":
        return MavLink(_tcp_accept_one(name, u, timeout_s), sysid, compid, clock, tlog, name=name)
    if u.scheme in ("udpin", "udpout"):
        return MavLink(_udp_port(name, u), sysid, compid, clock, tlog, name=name)
    try:
        port = _serial_port(u.device, u.baud)
    except FileNotFoundError:
        raise LinkUrlError(name, f"serial device {u.device}: no such file or directory") from None
    except (OSError, termios.error) as exc:  # EBUSY (TIOCEXCL held elsewhere), ENOTTY, EACCES
        raise LinkError(f"cannot open serial {u.url}: {exc}") from None
    return MavLink(port, sysid, compid, clock, tlog, name=name)


def _tcp_connect(name: str, u: LinkUrl, timeout_s: float) -> socket.socket:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return socket.create_connection((u.host, u.port), timeout=max(0.1, min(2.0, timeout_s)))
        except socket.gaierror as exc:
            raise LinkError(f"cannot connect to {name}: cannot resolve {u.host!r}: {exc.strerror}") from None
        except OSError as exc:
            if exc.errno not in (errno.ECONNREFUSED, errno.ECONNRESET, errno.ETIMEDOUT, None) \
                    or time.monotonic() > deadline:
                raise LinkError(f"cannot connect to {name}: {exc}") from None
            time.sleep(0.05)


def _tcp_accept_one(name: str, u: LinkUrl, timeout_s: float) -> socket.socket:
    addr = _resolve(name, u.host, u.port, socket.SOCK_STREAM)
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as lsock:
        lsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            lsock.bind(addr)
        except OSError as exc:
            raise LinkError(f"cannot listen on {name}: {exc.strerror}") from None
        lsock.listen(1)
        ready, _, _ = select.select([lsock], [], [], max(0.0, timeout_s))
        if not ready:
            raise LinkError(f"{name}: nobody connected within {timeout_s:g} s")
        sock, _ = lsock.accept()
        return sock


def _udp_port(name: str, u: LinkUrl) -> _DatagramPort:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        if u.scheme == "udpin":
            addr = _resolve(name, u.host, u.port, socket.SOCK_DGRAM)
            try:
                sock.bind(addr)
            except OSError as exc:
                raise LinkError(f"cannot listen on {name}: {exc.strerror}") from None
            return _DatagramPort(sock, None, learn_peer=True)
        dest = _resolve(name, u.host, u.port, socket.SOCK_DGRAM)
        # an ephemeral source port, on loopback only when the peer is local
        sock.bind(("127.0.0.1" if _is_loopback(u.host) else "", 0))
        return _DatagramPort(sock, dest, learn_peer=False)
    except BaseException:
        sock.close()
        raise


def free_port(udp: bool = False) -> int:
    """A TCP (or UDP) port on 127.0.0.1 that was free a moment ago (for tests; the OS may reuse it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM if udp else socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
