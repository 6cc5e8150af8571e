"""Links read only when poll() says so, and corked writes: what the speed-ups keep the same.

``Readiness`` tells which links have something waiting (a link it reports idle is not read, and a
stream with plain POLLIN is read once when the read is short); ``MavLink.corked`` holds writes
back to send them together: on a stream one write of the same bytes, over UDP each send still its
own datagrams.
"""

import select
import socket
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.sitl.mavlink.link import LinkClosed, MavLink, Readiness, connect, free_port


def _pair():
    lsock = socket.socket()
    lsock.bind(("127.0.0.1", 0))
    lsock.listen(1)
    a = MavLink(socket.create_connection(lsock.getsockname()), 1, 1, time.monotonic, name="a")
    peer, _ = lsock.accept()
    lsock.close()
    return a, MavLink(peer, 2, 1, time.monotonic, name="b")


def _hb():
    return mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)


def test_readiness_reports_waiting_links_and_hang_ups():
    a, b = _pair()
    c, d = _pair()
    r = Readiness()
    assert r.events([b, d]) == [0, 0]
    assert b.poll(events=0) == []
    a.send(_hb())
    ev_b, ev_d = r.events([b, d])
    assert ev_b & select.POLLIN and ev_d == 0
    assert [m.get_type() for m in b.poll(events=ev_b)] == ["HEARTBEAT"]
    assert r.events([b, d]) == [0, 0]
    a.send(_hb())
    a.close()  # data, then the hang-up: both seen in one poll as before
    ev_b, _ = r.events([b, d])
    assert [m.get_type() for m in b.poll(events=ev_b)] == ["HEARTBEAT"]
    try:
        b.poll(events=r.events([b, d])[0])
        raise AssertionError("a closed peer must raise")
    except LinkClosed:
        pass
    for link in (b, c, d):
        link.close()
    try:  # a closed link raises whatever readiness says
        b.poll(events=0)
        raise AssertionError("closed")
    except LinkClosed:
        pass


def test_corked_stream_sends_once_in_order():
    a, b = _pair()
    sends = []
    port_send = a._port._send  # noqa: SLF001
    a._port._send = lambda data: sends.append(bytes(data)) or port_send(data)  # noqa: SLF001
    with a.corked():
        f1 = a.send(_hb())
        f2 = a.send(mavlink.MAVLink_system_time_message(5, 6))
        assert sends == []
    assert sends == [f1 + f2]
    time.sleep(0.05)
    assert [m.get_type() for m in b.poll()] == ["HEARTBEAT", "SYSTEM_TIME"]
    a.close()
    b.close()


def test_corked_udp_keeps_one_datagram_per_send():
    port = free_port(udp=True)
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", port))
    rx.settimeout(2.0)
    link = connect(f"udpout:127.0.0.1:{port}", 1, 1, time.monotonic)
    with link.corked():
        f1 = link.send(_hb())
        f2 = link.send(mavlink.MAVLink_system_time_message(5, 6))
    assert [rx.recv(2048), rx.recv(2048)] == [f1, f2]
    link.close()
    rx.close()

