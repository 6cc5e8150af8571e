"""The transports under :class:`bridge.sitl.mavlink.link.MavLink`: a TCP socket, a UDP socket, a serial fd.

Each port moves whole frames (``write``) and raw bytes or datagrams (``recv``) and raises
:class:`_Gone` when its peer is gone for good; link.py frames, decodes, logs and signs on top of
them. Private to ``bridge/sitl`` (link.py and servers.py), in its own module so each reads in one
sitting.
"""

from __future__ import annotations

import errno
import os
import select
import socket
import time
from typing import Callable

from bridge.forms.urls import SERIAL_BAUDS

try:  # POSIX only; serial URLs are refused without it
    import fcntl
    import termios
except ImportError:  # pragma: no cover - Windows
    fcntl = termios = None  # type: ignore[assignment]


class _Gone(Exception):
    """The transport's peer is gone for good (EOF, reset, device removed)."""


class _StreamPort:
    """Bytes over a connected TCP socket or a serial fd: frames may be split anywhere."""

    datagram = False
    #: :meth:`recv` reads at most this much: a shorter read took everything that was there
    RECV_BYTES = 1 << 16

    def __init__(self, selectable, recv: Callable[[], bytes], send: Callable[[bytes], int],
                 close: Callable[[], None]) -> None:
        self.selectable = selectable
        self._recv, self._send, self._close = recv, send, close
        self._out = bytearray()
        self.bytes_out = 0
        self.fd = selectable.fileno()  # its own descriptor: poll() readiness is this link's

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
    return _StreamPort(sock, lambda: sock.recv(_StreamPort.RECV_BYTES), sock.send, sock.close)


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
        self.fd = sock.fileno()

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
                fcntl.ioctl(fd, termios.TIOCEXCL)
            except (OSError, AttributeError):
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
