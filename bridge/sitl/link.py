"""The only module of the bridge that owns sockets and serial ports: framed MAVLink over TCP, UDP or a UART.

A :class:`MavLink` wraps one transport: ``send(msg)`` encodes with this end's identity,
``poll(timeout_s)`` returns every well-formed message that has arrived (bad frames and NaN fields
dropped by :class:`~bridge.sitl.codec.FastDecoder`), and every frame both ways goes to the link's
``.tlog`` with the injected clock's timestamp. The interface is the same for every transport, so
nothing above this module knows which one it has. :class:`Server` accepts TCP links and
:class:`UdpServer` one link per UDP peer address, with the same interface (the ground station and
the radio hub are servers; planners are clients).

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

Serial ports are driven through POSIX ``termios`` directly rather than pyserial: the bridge needs
only raw 8N1 at a standard rate and a file descriptor that ``select()`` accepts next to sockets,
which is about 30 lines, and that keeps the runtime dependencies to what they were (pyserial is
only pulled in by MAVProxy in the test extra). The cost: no Windows COM ports and no non-standard
rates (e.g. 250000); both are refused with a clear message.
"""

from __future__ import annotations

import errno
import os
import select
import socket
import stat
import time
from dataclasses import dataclass
from typing import Callable

from bridge.sitl import codec
from bridge.sitl.tlog import TlogWriter

try:  # POSIX only; serial URLs are refused without it
    import termios
except ImportError:  # pragma: no cover - Windows
    termios = None  # type: ignore[assignment]


class LinkError(RuntimeError):
    """A link failed (refused, reset, closed by the peer, nobody there within the timeout)."""


class LinkClosed(LinkError):
    """The peer closed the link (or it was reset, or the serial device went away)."""


#: Accepted URL forms, quoted in every refusal.
URL_FORMS = ("tcp:HOST:PORT, tcpin:HOST:PORT, udpin:HOST:PORT (or udp:HOST:PORT), udpout:HOST:PORT, "
             "or a serial DEVICE[:BAUD] / DEVICE,BAUD (e.g. /dev/ttyUSB0:921600)")
#: Baud rate of a serial URL without one (mavutil's default).
DEFAULT_BAUD = 115200
_NET_SCHEMES = {"tcp": "tcp", "tcpin": "tcpin", "udp": "udpin", "udpin": "udpin", "udpout": "udpout"}
#: Serial rates this platform's termios knows (bits/s -> termios speed constant).
SERIAL_BAUDS: dict[int, int] = {} if termios is None else {
    int(name[1:]): getattr(termios, name) for name in dir(termios)
    if name.startswith("B") and name[1:].isdigit() and int(name[1:]) > 0}


class LinkUrlError(ValueError):
    """A link URL that cannot be used: one line naming the URL, the reason and the accepted forms."""

    def __init__(self, url: str, reason: str) -> None:
        self.url, self.reason = url, reason
        super().__init__(f"bad link URL {url!r}: {reason}; expected {URL_FORMS}")


@dataclass(frozen=True)
class LinkUrl:
    """A parsed link URL (see the module doc for the semantics of each scheme).

    Attributes:
        scheme: ``tcp``, ``tcpin``, ``udpin`` (also for ``udp:``), ``udpout`` or ``serial``.
        host: network host ("" for serial).
        port: network port, 1..65535 (0 for serial).
        device: serial device path ("" for network links).
        baud: serial rate in bits/s (0 for network links).
    """

    scheme: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    @property
    def is_serial(self) -> bool:
        """True for a serial port."""
        return self.scheme == "serial"

    @property
    def url(self) -> str:
        """The canonical spelling (``udp:`` becomes ``udpin:``, a serial port always has its baud)."""
        if self.is_serial:
            return f"{self.device}:{self.baud}"
        return f"{self.scheme}:{self.host}:{self.port}"

    def __str__(self) -> str:
        return self.url


def _parse_port(url: str, text: str) -> int:
    text = text.strip()
    if not text.isdigit():  # also refuses "-5", "+5", " 5 ", "5.0"
        raise LinkUrlError(url, f"port {text!r} is not a number 1..65535")
    port = int(text)
    if not 1 <= port <= 65535:
        raise LinkUrlError(url, f"port {port} is outside 1..65535")
    return port


def parse_url(url: str, check_device: bool = True) -> LinkUrl:
    """Parse and validate a link URL (no socket is opened).

    Args:
        url: e.g. ``tcp:127.0.0.1:5760``, ``udpin:0.0.0.0:14550``, ``/dev/ttyACM0:921600``.
        check_device: for serial URLs, also require that the device exists and is a character
            device (so a typo is refused before anything starts).

    Raises:
        LinkUrlError: (a ValueError) naming the URL, the reason and the accepted forms.
    """
    if not isinstance(url, str) or not url.strip():
        raise LinkUrlError(str(url), "empty")
    text = url.strip()
    if text.startswith(("/", "./", "../")):
        return _parse_serial(url, text, check_device)
    scheme, sep, rest = text.partition(":")
    if not sep or scheme.lower() not in _NET_SCHEMES:
        raise LinkUrlError(url, f"unknown scheme {scheme!r}" if sep else "no scheme")
    host, sep, port = rest.rpartition(":")
    if not sep or not host:
        raise LinkUrlError(url, "expected HOST:PORT after the scheme")
    if ":" in host or any(c.isspace() for c in host):
        raise LinkUrlError(url, f"bad host {host!r} (IPv6 addresses are not supported)")
    return LinkUrl(_NET_SCHEMES[scheme.lower()], host=host, port=_parse_port(url, port))


def split_urls(text: str) -> list[str]:
    """Split a comma-separated list of link URLs (``sitl.autopilots``, ``--autopilot``).

    A serial ``DEVICE,BAUD`` holds a comma itself: a piece that is only digits and follows a
    device path without a baud is that device's baud (``/dev/ttyUSB0,57600,udpin:0.0.0.0:14551``
    is two URLs). Empty pieces are dropped.
    """
    out: list[str] = []
    for piece in (p.strip() for p in text.split(",")):
        if not piece:
            continue
        prev = out[-1] if out else ""
        if piece.isdigit() and prev.startswith(("/", "./", "../")) and "," not in prev \
                and not prev.rpartition(":")[2].isdigit():
            out[-1] = f"{prev},{piece}"
        else:
            out.append(piece)
    return out


def parse_urls(text: str, check_device: bool = True) -> list[LinkUrl]:
    """:func:`parse_url` of every URL in a comma-separated list (see :func:`split_urls`)."""
    return [parse_url(u, check_device) for u in split_urls(text)]


def _parse_serial(url: str, text: str, check_device: bool) -> LinkUrl:
    if "," in text:  # MAVProxy's DEVICE,BAUD
        device, _, baud_text = text.rpartition(",")
        if not baud_text.strip():
            raise LinkUrlError(url, "empty baud rate after ','")
    elif os.path.exists(text):  # a path that itself holds ':' (/dev/serial/by-path/...:1.0)
        device, baud_text = text, ""
    else:
        head, sep, tail = text.rpartition(":")
        device, baud_text = (head, tail) if sep and head else (text, "")
    baud = DEFAULT_BAUD
    if baud_text:
        baud_text = baud_text.strip()
        if not baud_text.isdigit():
            raise LinkUrlError(url, f"baud rate {baud_text!r} is not a number")
        baud = int(baud_text)
    if not device:
        raise LinkUrlError(url, "no serial device")
    if termios is None:
        raise LinkUrlError(url, "serial links need a POSIX system (termios)")
    if baud not in SERIAL_BAUDS:
        raise LinkUrlError(url, f"baud rate {baud} is not one of this system's rates "
                                f"({', '.join(str(b) for b in sorted(SERIAL_BAUDS) if b >= 9600)})")
    if check_device:
        try:
            st = os.stat(device)
        except OSError as exc:
            raise LinkUrlError(url, f"serial device {device}: {exc.strerror}") from None
        if not stat.S_ISCHR(st.st_mode):
            raise LinkUrlError(url, f"{device} is not a serial (character) device")
    return LinkUrl("serial", device=device, baud=baud)


# -- transports --------------------------------------------------------------------------------
# Each transport is non-blocking and offers: ``selectable`` (what select() waits on), ``recv()``
# (bytes, or None when nothing is waiting; raises _Gone when the peer is gone for good),
# ``write(frames)`` and ``close()``. Streams queue and flush bytes; datagrams send frame by frame.

class _Gone(Exception):
    """The transport's peer is gone for good (EOF, reset, device removed)."""


class _StreamPort:
    """Bytes over a connected TCP socket or a serial fd: frames may be split anywhere."""

    datagram = False

    def __init__(self, selectable, recv: Callable[[], bytes], send: Callable[[bytes], int],
                 close: Callable[[], None]) -> None:
        self.selectable = selectable
        self._recv, self._send, self._close = recv, send, close
        self._out = bytearray()
        self.bytes_out = 0

    def recv(self) -> bytes | None:
        try:
            data = self._recv()
        except (BlockingIOError, InterruptedError):
            return None
        except OSError as exc:  # ECONNRESET; EIO from a serial device unplugged or a pty master closed
            raise _Gone(str(exc)) from None
        if not data:
            raise _Gone("peer closed")
        return data

    def write(self, frames: list[bytes], block: bool = True) -> int:
        """Queue the frames' bytes and flush; blocks up to 5 s on a full kernel buffer (slow UART).

        Returns 0: a stream never drops a frame silently (it raises _Gone instead).
        """
        self._out += b"".join(frames)
        deadline = time.monotonic() + 5.0
        while self._out:
            try:
                n = self._send(self._out)
                self.bytes_out += n
                del self._out[:n]
            except (BlockingIOError, InterruptedError):
                if not block or time.monotonic() > deadline:
                    break
                select.select([], [self.selectable], [], 0.05)
            except OSError as exc:
                raise _Gone(str(exc)) from None
        return 0

    def close(self) -> None:
        try:
            self._close()
        except OSError:
            pass


def _tcp_port(sock: socket.socket) -> _StreamPort:
    sock.setblocking(False)
    try:
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    except OSError:
        pass
    return _StreamPort(sock, lambda: sock.recv(1 << 16), sock.send, sock.close)


#: Datagrams read per poll at most, so a flooding peer cannot keep poll() from returning.
_MAX_DATAGRAMS_PER_POLL = 4096
#: errnos of a UDP send or receive that mean "this datagram went nowhere", not "the link is broken".
_UDP_TRANSIENT = {errno.ECONNREFUSED, errno.EHOSTUNREACH, errno.ENETUNREACH, errno.ENOBUFS,
                  errno.EAGAIN, errno.EWOULDBLOCK, errno.EINTR, errno.EMSGSIZE, errno.EPERM}


class _DatagramPort:
    """One UDP socket: ``udpin`` learns its peer from each datagram, ``udpout`` has a fixed one."""

    datagram = True

    def __init__(self, sock: socket.socket, peer: tuple | None, learn_peer: bool) -> None:
        sock.setblocking(False)
        self.selectable = sock
        self._sock = sock
        self.peer = peer
        self._learn = learn_peer
        self.bytes_out = 0
        self._n = 0  # datagrams read in the current poll

    def recv(self) -> bytes | None:
        if self._n >= _MAX_DATAGRAMS_PER_POLL:
            self._n = 0
            return None
        while True:
            try:
                data, addr = self._sock.recvfrom(1 << 16)
            except (BlockingIOError, InterruptedError):
                self._n = 0
                return None
            except OSError as exc:
                if exc.errno in _UDP_TRANSIENT:  # an ICMP error for an earlier send: not our link's end
                    continue
                raise _Gone(str(exc)) from None
            self._n += 1
            if self._learn:
                self.peer = addr  # mavutil udpin: reply to whoever sent last
            return data

    def write(self, frames: list[bytes], block: bool = True) -> int:
        """Send the frames (see :func:`_sendto_frames`); returns how many were dropped."""
        if self.peer is None:
            return len(frames)  # udpin before anyone spoke: nobody to send to
        sent, unsent = _sendto_frames(self._sock, self.peer, frames)
        self.bytes_out += sent
        return unsent

    def close(self) -> None:
        try:
            self._sock.close()
        except OSError:
            pass


#: A datagram carries several frames of one send_frames() call up to this size (bytes), below any
#: path MTU, so a batch (100 ADSB_VEHICLE of a step) is a few datagrams, not a hundred, and does
#: not overrun a receive buffer (~200 datagrams on Linux by default) while the reader is busy.
MAX_DATAGRAM_BYTES = 1200


def _sendto_frames(sock: socket.socket, peer: tuple, frames: list[bytes]) -> tuple[int, int]:
    """Send whole frames to ``peer``, packed greedily into datagrams of at most MAX_DATAGRAM_BYTES
    (a single larger frame goes alone); a frame is never split. A lone frame (send/send_frame) is
    one datagram, as ArduPilot sends.

    Returns:
        (bytes handed to the kernel, frames dropped because the datagram could not be sent).
    """
    sent = unsent = 0
    i = 0
    while i < len(frames):
        j, size = i + 1, len(frames[i])
        while j < len(frames) and size + len(frames[j]) <= MAX_DATAGRAM_BYTES:
            size += len(frames[j])
            j += 1
        try:
            sent += sock.sendto(frames[i] if j == i + 1 else b"".join(frames[i:j]), peer)
        except OSError as exc:
            if exc.errno not in _UDP_TRANSIENT:
                raise _Gone(str(exc)) from None
            unsent += j - i
        i = j
    return sent, unsent


class _SerialFd:
    """A serial device opened raw 8N1 at ``baud`` (select()able through :meth:`fileno`)."""

    def __init__(self, device: str, baud: int) -> None:
        fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        try:
            iflag, oflag, cflag, lflag, _, _, cc = termios.tcgetattr(fd)
            # raw: no line editing, echo, signals, CR/LF mapping or XON/XOFF, any of which would
            # eat or alter MAVLink bytes (0x0D, 0x11, 0x13 are ordinary payload bytes)
            iflag &= ~(termios.IGNBRK | termios.BRKINT | termios.PARMRK | termios.ISTRIP | termios.INLCR
                       | termios.IGNCR | termios.ICRNL | termios.IXON | termios.IXOFF | termios.INPCK
                       | getattr(termios, "IXANY", 0))
            oflag &= ~termios.OPOST
            lflag &= ~(termios.ECHO | termios.ECHONL | termios.ICANON | termios.ISIG | termios.IEXTEN)
            cflag &= ~(termios.CSIZE | termios.PARENB | termios.CSTOPB | getattr(termios, "CRTSCTS", 0))
            cflag |= termios.CS8 | termios.CREAD | termios.CLOCAL
            cc[termios.VMIN] = 1  # with O_NONBLOCK: no data is EAGAIN, so a 0-byte read means hang-up
            cc[termios.VTIME] = 0
            speed = SERIAL_BAUDS[baud]
            termios.tcsetattr(fd, termios.TCSANOW, [iflag, oflag, cflag, lflag, speed, speed, cc])
            try:  # one owner per UART (as pyserial's exclusive=True): a second survnet gets EBUSY
                import fcntl

                fcntl.ioctl(fd, termios.TIOCEXCL)
            except (ImportError, OSError, AttributeError):
                pass
        except BaseException:
            os.close(fd)
            raise
        self.fd = fd

    def fileno(self) -> int:
        return self.fd

    def read(self) -> bytes:
        return os.read(self.fd, 1 << 16)

    def write(self, data) -> int:
        return os.write(self.fd, data)

    def close(self) -> None:
        if self.fd >= 0:  # never close a number the OS may have handed to another file since
            fd, self.fd = self.fd, -1
            os.close(fd)


def _serial_port(device: str, baud: int) -> _StreamPort:
    dev = _SerialFd(device, baud)
    return _StreamPort(dev, dev.read, dev.write, dev.close)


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
        self.name = name
        self._enc = codec.new_encoder(sysid, compid)
        self._dec = codec.FastDecoder()
        self._clock = clock
        self.tlog = tlog
        self.closed = False
        self.bytes_in = 0
        self.codec_s = 0.0
        self.frames_unsent = 0

    @property
    def datagram(self) -> bool:
        """True for UDP: no connection state, a dead peer shows only as silence."""
        return self._port.datagram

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
        self._write([frame])

    def send_frames(self, frames: list[bytes]) -> None:
        """Send several frames (one write on a stream, packed whole into few datagrams over UDP), each logged."""
        if self.tlog is not None:
            now = self._clock()
            for f in frames:
                self.tlog.write(f, now)
        self._write(list(frames))

    def _write(self, frames: list[bytes]) -> None:
        if self.closed:
            raise LinkClosed(f"{self.name}: closed")
        try:
            self.frames_unsent += self._port.write(frames)
        except _Gone as exc:
            self.closed = True
            raise LinkClosed(f"{self.name}: {exc}") from None

    def poll(self, timeout_s: float = 0.0) -> list:
        """Messages that arrived (waiting up to ``timeout_s`` wall seconds for the first bytes).

        Raises:
            LinkClosed: the link was closed here, or a stream's peer went away (never for UDP
                merely because the peer is silent).
        """
        if self.closed:
            raise LinkClosed(f"{self.name}: closed")
        if timeout_s > 0.0:
            select.select([self.sock], [], [], timeout_s)
        chunks = []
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
        """Close the transport and flush the tlog (idempotent)."""
        self._port.close()  # every transport's close is idempotent
        self.closed = True
        if self.tlog is not None:
            self.tlog.flush()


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


#: Datagrams a UDP server keeps for one peer that is not reading; older ones are dropped, as a
#: full socket buffer drops them.
_MAX_QUEUED_DATAGRAMS = 4096


class _PeerPort:
    """One peer of a :class:`UdpServer`: datagrams from its address, replies to it, on the shared socket."""

    datagram = True

    def __init__(self, server: "UdpServer", peer: tuple) -> None:
        from collections import deque

        self._srv = server
        self.selectable = server._sock  # noqa: SLF001 - the server's socket wakes every peer's select
        self.peer = peer
        self.queue: deque[bytes] = deque(maxlen=_MAX_QUEUED_DATAGRAMS)
        self.bytes_out = 0

    def recv(self) -> bytes | None:
        if not self.queue:
            self._srv._pump()  # noqa: SLF001 - the demultiplexer fills every peer's queue
        return self.queue.popleft() if self.queue else None

    def write(self, frames: list[bytes], block: bool = True) -> int:
        if self._srv.closed:
            raise _Gone("server closed")
        sent, unsent = _sendto_frames(self._srv._sock, self.peer, frames)  # noqa: SLF001
        self.bytes_out += sent
        return unsent

    def close(self) -> None:
        self._srv._forget(self)  # noqa: SLF001 - the next datagram from this address is a new peer


class UdpServer:
    """A bound UDP socket handing out one :class:`MavLink` per peer address, like :class:`Server`.

    UDP has no accept: the first datagram from a new (address, port) is a new client, whose link
    :meth:`accept` returns; every later datagram from it goes to that link, and its replies go
    back to that address. A restarted client (new source port) is a new link; closing a link
    makes its address new again. A client that goes silent is not noticed here (no connection):
    whoever uses the links must watch for silence. Same constructor and interface as
    :class:`Server`.

    Args:
        port: UDP port on ``host`` (0 = a free one; see :attr:`port`).
        sysid, compid: identity of what this server sends.
        clock: timestamps for tlogs.
    """

    def __init__(self, port: int, sysid: int, compid: int, clock: Callable[[], float], host: str = "127.0.0.1") -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            raise LinkError(f"cannot listen on udpin:{host}:{port}: {exc.strerror}") from None
        self._sock.setblocking(False)
        self.host = host
        self.port = self._sock.getsockname()[1]
        self._ids = (sysid, compid)
        self._clock = clock
        self._peers: dict[tuple, _PeerPort] = {}
        self._new: list[MavLink] = []
        self.closed = False

    @property
    def url(self) -> str:
        """``udpout:HOST:PORT``: what a client passes to :func:`connect` to reach this server."""
        return f"udpout:{self.host}:{self.port}"

    def _pump(self) -> None:
        """Read every waiting datagram into its peer's queue (new peers become pending links)."""
        if self.closed:
            raise _Gone("server closed")
        for _ in range(_MAX_DATAGRAMS_PER_POLL):
            try:
                data, addr = self._sock.recvfrom(1 << 16)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                if exc.errno in _UDP_TRANSIENT:
                    continue
                raise _Gone(str(exc)) from None
            port = self._peers.get(addr)
            if port is None:
                port = self._peers[addr] = _PeerPort(self, addr)
                self._new.append(MavLink(port, *self._ids, self._clock, name=f"{self.url}<-{addr[0]}:{addr[1]}"))
            port.queue.append(data)

    def _forget(self, port: _PeerPort) -> None:
        if self._peers.get(port.peer) is port:
            del self._peers[port.peer]

    def accept(self) -> list[MavLink]:
        """Links of peers heard for the first time since the last call (non-blocking)."""
        if not self.closed:
            self._pump()
        out, self._new = self._new, []
        return out

    def close(self) -> None:
        """Stop listening; every peer's link then raises LinkClosed."""
        self.closed = True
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


def free_port(udp: bool = False) -> int:
    """A TCP (or UDP) port on 127.0.0.1 that was free a moment ago (for tests; the OS may reuse it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM if udp else socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
