"""The world side's listening servers: TCP (:class:`Server`) and UDP (:class:`UdpServer`, one link per peer).

The ground station and the radio hub are servers; planners are their clients, identified by the
HEARTBEAT they send first (:func:`service_planner_links`). Every accepted link is a
:class:`~bridge.sitl.mavlink.link.MavLink`, the same interface as an outgoing one.
"""

from __future__ import annotations

import socket
from collections import deque
from typing import Callable

from bridge.sitl.mavlink.link import LinkClosed, LinkError, MavLink, Readiness
from bridge.sitl.mavlink.ports import _MAX_DATAGRAMS_PER_POLL, _UDP_TRANSIENT, _Gone, _sendto_frames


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
        self._signing: tuple[bytes, int] | None = None
        #: the listening socket for :class:`Readiness` (a pending connection reads as POLLIN)
        self.poll_fd = self._sock.fileno()
        self.readiness = Readiness()

    def sign_with(self, key: bytes, link_id: int) -> None:
        """Every link accepted from now on signs and requires signatures (``bridge/sitl/mavlink/signing.py``)."""
        self._signing = (bytes(key), link_id)

    def _new_link(self, port, name: str) -> MavLink:
        link = MavLink(port, *self._ids, self._clock, name=name)
        if self._signing is not None:
            link.sign_with(*self._signing, require=True)
        return link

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
            out.append(self._new_link(sock, f"{self.url}<-client"))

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
        self._signing: tuple[bytes, int] | None = None
        self.poll_fd = -1  # one socket for every peer: accept() and each peer link always read
        self.readiness = Readiness()

    sign_with = Server.sign_with
    _new_link = Server._new_link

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
                self._new.append(self._new_link(port, f"{self.url}<-{addr[0]}:{addr[1]}"))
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
    known = pending + list(links.values())
    rd = getattr(server, "readiness", None)
    if rd is not None:  # one poll(): the listening socket and every known link
        evs = rd.events([server, *known])
        events = {id(link): e for link, e in zip(known, evs[1:])}
        new = server.accept() if evs[0] is None or evs[0] else []
    else:
        events = {}
        new = server.accept()
    for link in pending + new:
        try:
            msgs = link.poll(events=events.get(id(link)))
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
            msgs = link.poll(events=events.get(id(link)))
        except LinkClosed:
            del links[uav]
            continue
        if msgs:
            on_messages(uav, msgs)
    return still
