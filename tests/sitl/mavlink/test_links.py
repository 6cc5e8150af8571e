"""Issue 7 item 6: the links a real vehicle uses (tcp, tcpin, udpin/udp, udpout, serial).

Unit tests parse every URL form and refuse every bad one; loopback tests check the UDP and serial
transports' framing and failure semantics; end-to-end tests fly a VehicleClient against the bundled
mock over UDP (`--out udp:`), run the whole sitl engine over UDP, talk to the mock through a
pseudo-terminal pair as if it were a UART, and (with ``SURVNET_ARDUPILOT_BIN``) talk to a real
ArduCopter SITL over ``--serial0 udpclient:``.
"""

import dataclasses
import os
import select
import socket
import subprocess
import sys
import tempfile
import termios
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.forms.urls import LinkUrl, LinkUrlError, parse_url, parse_urls, split_urls
from bridge.run.loop import RunHooks
from bridge.sitl.mavlink import codec, framing
from bridge.sitl.mavlink.link import LinkClosed, LinkError, connect, free_port
from bridge.sitl.mavlink.ports import MAX_DATAGRAM_BYTES
from bridge.sitl.mavlink.servers import UdpServer, service_planner_links
from bridge.sitl.mavlink.tlog import TlogWriter, read_tlog
from bridge.sitl.vehicle.client import VehicleClient, drive
from bridge.sitl.vehicle.connection import ClientConfig
from mock_autopilot.fleet import MockFleet
from mock_autopilot.modes import CopterMode

FORMS = "expected tcp:HOST:PORT, tcpin:HOST:PORT, udpin:HOST:PORT (or udp:HOST:PORT), udpout:HOST:PORT"


def _clock():
    return time.monotonic()


def _heartbeat_frame(sysid=7):
    enc = framing.new_encoder(sysid, 1)
    return framing.pack(enc, mavlink.MAVLink_heartbeat_message(2, 3, 81, 0, 3, 3))


@pytest.fixture
def pty_pair():
    """(master fd, slave path) of a fresh pseudo-terminal; both ends closed afterwards."""
    master, slave = os.openpty()
    path = os.ttyname(slave)
    try:
        yield master, path
    finally:
        for fd in (master, slave):
            try:
                os.close(fd)
            except OSError:
                pass


# -- URL parsing ------------------------------------------------------------------------------------

@pytest.mark.parametrize("url, want", [
    ("tcp:127.0.0.1:5760", LinkUrl("tcp", "127.0.0.1", 5760)),
    ("  tcp:localhost:1  ", LinkUrl("tcp", "localhost", 1)),
    ("TCP:example.org:65535", LinkUrl("tcp", "example.org", 65535)),
    ("tcpin:0.0.0.0:5760", LinkUrl("tcpin", "0.0.0.0", 5760)),
    ("udp:0.0.0.0:14550", LinkUrl("udpin", "0.0.0.0", 14550)),
    ("udpin:127.0.0.1:14550", LinkUrl("udpin", "127.0.0.1", 14550)),
    ("udpout:192.168.1.5:14550", LinkUrl("udpout", "192.168.1.5", 14550)),
])
def test_parse_network_urls(url, want):
    got = parse_url(url)
    assert got == want
    assert parse_url(got.url) == got  # the canonical spelling parses to the same link
    assert not got.is_serial and got.device == "" and got.baud == 0


def test_udp_is_spelled_udpin():
    assert parse_url("udp:1.2.3.4:5").url == "udpin:1.2.3.4:5"


def test_link_url_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        parse_url("tcp:h:1").port = 2


@pytest.mark.parametrize("suffix, baud", [("", 115200), (":57600", 57600), (",921600", 921600), (":9600", 9600)])
def test_parse_serial_urls(pty_pair, suffix, baud):
    _, path = pty_pair
    got = parse_url(path + suffix)
    assert got == LinkUrl("serial", device=path, baud=baud)
    assert got.is_serial and got.url == f"{path}:{baud}"


def test_serial_device_may_hold_a_colon(tmp_path, pty_pair):
    # /dev/serial/by-path names hold ':'; a path that exists as written is the device itself
    _, path = pty_pair
    link = tmp_path / "pci-0000:00:14.0-usb-0:2:1.0"
    link.symlink_to(path)
    assert parse_url(str(link)) == LinkUrl("serial", device=str(link), baud=115200)
    assert parse_url(f"{link}:57600").baud == 57600


def test_serial_url_without_device_check():
    assert parse_url("/dev/ttyUSB9:921600", check_device=False) == LinkUrl("serial", device="/dev/ttyUSB9", baud=921600)
    assert parse_url("./ttyS0", check_device=False).device == "./ttyS0"


@pytest.mark.parametrize("url, reason", [
    ("tcp:127.0.0.1:0", "port 0 is outside 1..65535"),
    ("tcp:127.0.0.1:65536", "port 65536 is outside 1..65535"),
    ("udpin:127.0.0.1:-5", "port '-5' is not a number"),
    ("udpout:127.0.0.1:abc", "port 'abc' is not a number"),
    ("tcp:127.0.0.1:57.5", "port '57.5' is not a number"),
    ("tcp:127.0.0.1:", "port '' is not a number"),
    ("tcp:5760", "expected HOST:PORT after the scheme"),
    ("tcp::5760", "expected HOST:PORT after the scheme"),
    ("tcp:a:b:5760", "bad host 'a:b'"),
    ("udpbcast:1.2.3.4:5", "unknown scheme 'udpbcast'"),
    ("http:example.org:80", "unknown scheme 'http'"),
    ("COM3", "no scheme"),
    ("127.0.0.1:5760", "unknown scheme '127.0.0.1'"),
    ("", "empty"),
    ("   ", "empty"),
    ("/dev/survnet-no-such-tty:57600", "serial device /dev/survnet-no-such-tty: No such file or directory"),
    ("/dev/survnet-no-such-tty", "serial device /dev/survnet-no-such-tty: No such file or directory"),
    ("/etc/hostname", "/etc/hostname is not a serial (character) device"),
])
def test_bad_urls_are_refused_in_one_line_naming_url_and_forms(url, reason):
    with pytest.raises(LinkUrlError) as exc:
        parse_url(url)
    msg = str(exc.value)
    assert isinstance(exc.value, ValueError)  # the CLI's `except ValueError` prints it, exit 2
    assert reason in msg and repr(url) in msg and FORMS in msg and "/dev/ttyUSB0:921600" in msg
    assert "\n" not in msg


@pytest.mark.parametrize("suffix, reason", [
    (":123", "baud rate 123 is not one of this system's rates"),
    (":0", "baud rate 0 is not one of"),
    (":fast", "baud rate 'fast' is not a number"),
    (",-9600", "baud rate '-9600' is not a number"),
    (",", "empty baud rate"),
])
def test_bad_baud_rates_are_refused(pty_pair, suffix, reason):
    _, path = pty_pair
    with pytest.raises(LinkUrlError, match=reason):
        parse_url(path + suffix)


def test_connect_refuses_a_bad_url_before_opening_anything():
    with pytest.raises(LinkUrlError, match="port 0"):
        connect("udpin:127.0.0.1:0", 255, 191, _clock)


def test_split_urls_keeps_a_serial_device_with_its_comma_baud():
    assert split_urls("/dev/ttyUSB0,57600,udpin:0.0.0.0:14551") == ["/dev/ttyUSB0,57600", "udpin:0.0.0.0:14551"]
    assert split_urls(" tcp:a:1 , tcp:b:2 ,") == ["tcp:a:1", "tcp:b:2"]
    assert split_urls("/dev/a:57600,/dev/b,921600") == ["/dev/a:57600", "/dev/b,921600"]
    assert split_urls("/dev/a,57600,9600") == ["/dev/a,57600", "9600"]  # the stray 9600 is then refused
    with pytest.raises(LinkUrlError, match="'9600': no scheme"):
        parse_urls("/dev/a,57600,9600", check_device=False)


def test_config_refuses_bad_autopilot_urls_at_load_time():
    from bridge.config import ConfigError, scenario_from_dict

    sc = scenario_from_dict({"uav": {"n_uavs": 2}, "sitl": {"autopilots": "udpin:127.0.0.1:14550,tcp:127.0.0.1:5770"}})
    assert sc.sitl.autopilots == ("udpin:127.0.0.1:14550", "tcp:127.0.0.1:5770")
    assert scenario_from_dict({"uav": {"n_uavs": 2}, "sitl": {"autopilots": list(sc.sitl.autopilots)}}) == sc
    with pytest.raises(ConfigError, match=r"sitl.autopilots: bad link URL 'udpout:127.0.0.1:65536'"):
        scenario_from_dict({"sitl": {"autopilots": "tcp:127.0.0.1:5760,udpout:127.0.0.1:65536"}})


@pytest.mark.parametrize("flag, url", [("--autopilot", "udpin:127.0.0.1:0"), ("--radio", "tcp:h:x"),
                                       ("--ground", "smoke:1:2"), ("--autopilot", "/dev/survnet-no-such-tty:57600")])
def test_survnet_plan_refuses_a_bad_url_with_exit_2_before_anything_starts(tmp_path, capsys, flag, url):
    from bridge.cli import main

    urls = {"--autopilot": "tcp:127.0.0.1:5760", "--radio": "tcp:127.0.0.1:5761", "--ground": "tcp:127.0.0.1:5762"}
    urls[flag] = url
    tlog = tmp_path / "uav0.tlog"
    argv = ["plan", "--uav", "0", "scenarios/paper_boids.yaml", "--tlog", str(tlog), "--connect-timeout", "0.1"]
    for k, v in urls.items():
        argv += [k, v]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"survnet: error: {flag}: bad link URL {url!r}") and "\n" not in err
    assert not tlog.exists()


def test_survnet_plan_never_writes_its_tlog_over_a_file(tmp_path, capsys):
    """`survnet plan --tlog thesis.tex` emptied the file before it even connected (survnet never
    deletes a file it did not write): a path that holds anything, or a folder, is exit 2 and kept."""
    from bridge.cli import main

    thesis = tmp_path / "thesis.tex"
    thesis.write_text("my thesis")
    for tlog, said in ((thesis, "exists; survnet writes a new tlog"), (tmp_path, "is a folder")):
        argv = ["plan", "--uav", "0", "scenarios/paper_boids.yaml", "--tlog", str(tlog), "--connect-timeout", "0.1",
                "--autopilot", "tcp:127.0.0.1:1", "--radio", "tcp:127.0.0.1:1", "--ground", "tcp:127.0.0.1:1"]
        assert main(argv) == 2
        assert capsys.readouterr().err.startswith(f"survnet: error: --tlog {tlog}: {said}")
    assert thesis.read_text() == "my thesis"


# -- open failures ----------------------------------------------------------------------------------

def test_tcp_nobody_listening_raises_link_error_after_the_timeout():
    port = free_port()
    t0 = time.monotonic()
    with pytest.raises(LinkError, match=f"cannot connect to tcp:127.0.0.1:{port}"):
        connect(f"tcp:127.0.0.1:{port}", 255, 191, _clock, timeout_s=0.3)
    assert 0.25 < time.monotonic() - t0 < 3.0


def test_tcp_unresolvable_host_raises_link_error():
    with pytest.raises(LinkError, match="cannot resolve"):
        connect("tcp:survnet-no-such-host.invalid:5760", 255, 191, _clock, timeout_s=0.3)


def test_tcpin_nobody_connecting_raises_link_error():
    port = free_port()
    with pytest.raises(LinkError, match="nobody connected within 0.2 s"):
        connect(f"tcpin:127.0.0.1:{port}", 255, 191, _clock, timeout_s=0.2)


def test_udpin_port_in_use_raises_link_error():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        with pytest.raises(LinkError, match=f"cannot listen on udpin:127.0.0.1:{port}"):
            connect(f"udpin:127.0.0.1:{port}", 255, 191, _clock)


def test_a_character_device_that_is_not_a_tty_raises_link_error():
    with pytest.raises(LinkError, match="cannot open serial /dev/null:57600"):
        connect("/dev/null:57600", 255, 191, _clock)


# -- tcpin -------------------------------------------------------------------------------------------

def test_tcpin_takes_the_peer_that_connects():
    port = free_port()
    got = {}

    def serve():
        got["link"] = connect(f"tcpin:127.0.0.1:{port}", 1, 1, _clock, timeout_s=5.0)

    t = threading.Thread(target=serve)
    t.start()
    peer = connect(f"tcp:127.0.0.1:{port}", 255, 191, _clock, timeout_s=5.0)
    t.join(5.0)
    link = got["link"]
    try:
        peer.send_frame(_heartbeat_frame())
        msgs = link.poll(1.0)
        assert [m.get_type() for m in msgs] == ["HEARTBEAT"] and msgs[0].get_srcSystem() == 7
        assert not link.datagram
        peer.close()
        with pytest.raises(LinkClosed):  # a stream's peer going away is seen at once
            for _ in range(50):
                link.poll(0.05)
    finally:
        link.close()
        peer.close()


# -- UDP semantics on loopback ----------------------------------------------------------------------

def test_udpin_replies_to_whoever_sent_last_and_udpout_hears_it():
    port = free_port(udp=True)
    server = connect(f"udpin:127.0.0.1:{port}", 1, 1, _clock)
    a = connect(f"udpout:127.0.0.1:{port}", 255, 191, _clock)
    b = connect(f"udpout:127.0.0.1:{port}", 254, 191, _clock)
    try:
        assert server.datagram and a.datagram
        # before anyone spoke there is nobody to reply to: dropped and counted, not raised
        server.send(mavlink.MAVLink_heartbeat_message(2, 3, 81, 0, 3, 3))
        assert server.frames_unsent == 1 and server.bytes_out == 0
        a.send(codec.heartbeat_gcs())
        assert [m.get_srcSystem() for m in server.poll(1.0)] == [255]
        server.send(mavlink.MAVLink_heartbeat_message(2, 3, 81, 0, 3, 3))
        assert [m.get_type() for m in a.poll(1.0)] == ["HEARTBEAT"]
        b.send(codec.heartbeat_gcs())
        assert [m.get_srcSystem() for m in server.poll(1.0)] == [254]
        server.send(mavlink.MAVLink_heartbeat_message(2, 3, 81, 0, 3, 3))
        assert [m.get_srcSystem() for m in b.poll(1.0)] == [1]
        assert a.poll(0.2) == []  # the reply went to the last sender only
        assert server.bytes_in > 0 and server.bytes_out > 0 and server.frames_unsent == 1
    finally:
        for link in (server, a, b):
            link.close()


def test_udp_never_splits_a_frame_across_datagrams_and_logs_each():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(1.0)
        port = rx.getsockname()[1]
        with tempfile.TemporaryDirectory() as d:
            tlog = TlogWriter(Path(d) / "u.tlog", 0)
            link = connect(f"udpout:127.0.0.1:{port}", 255, 191, _clock, tlog=tlog)
            enc = framing.new_encoder(3, 1)
            frames = [framing.pack(enc, mavlink.MAVLink_named_value_int_message(i, b"cov", i)) for i in range(100)]
            # a lone frame is one datagram (as ArduPilot sends)
            link.send_frame(frames[0])
            link.send(mavlink.MAVLink_named_value_int_message(7, b"cov", 7))
            assert rx.recv(65536) == frames[0]
            lone = rx.recv(65536)
            # a batch is packed into datagrams of whole frames, none above MAX_DATAGRAM_BYTES
            link.send_frames(frames)
            got = []
            while sum(map(len, got)) < sum(map(len, frames)):
                got.append(rx.recv(65536))
            assert 1 < len(got) < len(frames) and all(len(g) <= MAX_DATAGRAM_BYTES for g in got)
            assert b"".join(got) == b"".join(frames)
            for g in got:  # each datagram decodes alone: no frame was cut
                dec = codec.FastDecoder()
                assert len(dec.feed(g)) == len(g) // len(frames[0]) and dec.dropped == 0
            assert link.bytes_out == len(frames[0]) + len(lone) + sum(map(len, got))
            link.close()
            tlog.close()
            assert [f for _, f in read_tlog(Path(d) / "u.tlog")] == [frames[0], lone] + frames


def test_udp_poll_never_raises_for_a_dead_or_absent_peer():
    port = free_port(udp=True)
    dead = free_port(udp=True)  # nobody listens: sends get ICMP port unreachable
    server = connect(f"udpin:127.0.0.1:{port}", 1, 1, _clock)
    out = connect(f"udpout:127.0.0.1:{dead}", 255, 191, _clock)
    peer = connect(f"udpout:127.0.0.1:{port}", 255, 191, _clock)
    try:
        peer.send(codec.heartbeat_gcs())
        assert len(server.poll(1.0)) == 1
        peer.close()  # the peer is gone: UDP cannot tell, so the link keeps working as silence
        for _ in range(20):
            server.send(mavlink.MAVLink_heartbeat_message(2, 3, 81, 0, 3, 3))
            out.send(codec.heartbeat_gcs())
            assert server.poll(0.01) == [] and out.poll(0.01) == []
        assert not server.closed and not out.closed
        assert server.bytes_out > 0 and out.frames_unsent <= 20
    finally:
        server.close()
        out.close()
    with pytest.raises(LinkClosed):  # only closing it ourselves ends a UDP link
        server.poll()


def test_udp_garbage_datagram_is_dropped_and_the_next_frame_decoded():
    port = free_port(udp=True)
    server = connect(f"udpin:127.0.0.1:{port}", 1, 1, _clock)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            frame = _heartbeat_frame()
            tx.sendto(b"\xfd\x09junk that is not mavlink", ("127.0.0.1", port))
            tx.sendto(frame[: len(frame) // 2], ("127.0.0.1", port))  # a truncated frame
            tx.sendto(frame, ("127.0.0.1", port))
            tx.sendto(frame, ("127.0.0.1", port))
            time.sleep(0.1)
            msgs = server.poll(0.5)
        assert [m.get_type() for m in msgs][-1] == "HEARTBEAT" and len(msgs) >= 1
        assert server.dropped >= 1
    finally:
        server.close()


# -- UDP server (one link per peer address) ---------------------------------------------------------

def test_udp_server_hands_out_one_link_per_peer_and_identifies_planners():
    srv = UdpServer(0, codec.GROUND_STATION_SYSID, 1, _clock)
    assert srv.url == f"udpout:127.0.0.1:{srv.port}"
    clients = [connect(srv.url, uav + 1, codec.PLANNER_COMPID, _clock) for uav in range(3)]
    links, pending, seen = {}, [], []
    try:
        for c in clients:
            c.send(codec.heartbeat_gcs())
        deadline = time.monotonic() + 2.0
        while len(links) < 3 and time.monotonic() < deadline:
            select.select([srv._sock], [], [], 0.05)  # noqa: SLF001
            pending = service_planner_links(srv, pending, links, lambda u, m: seen.append(u))
        assert sorted(links) == [0, 1, 2] and pending == []
        for uav, link in links.items():  # each reply reaches only its own peer
            link.send(codec.marker_message(1000 + uav))
        for uav, c in enumerate(clients):
            msgs = c.poll(1.0)
            assert [int(m.time_boot_ms) for m in msgs] == [1000 + uav]
        # a restarted planner (new source port) replaces the old link of the same UAV
        old = links[1]
        clients[1].close()
        clients[1] = connect(srv.url, 2, codec.PLANNER_COMPID, _clock)
        clients[1].send(codec.heartbeat_gcs())
        time.sleep(0.05)
        pending = service_planner_links(srv, pending, links, lambda u, m: seen.append(u))
        assert links[1] is not old and old.closed
        links[1].send(codec.marker_message(5))
        assert [int(m.time_boot_ms) for m in clients[1].poll(1.0)] == [5]
        # a peer that goes silent is no error (UDP); a closed server is
        assert links[0].poll() == []
        srv.close()
        with pytest.raises(LinkClosed):
            links[0].poll()
    finally:
        srv.close()
        for c in clients:
            c.close()


@pytest.mark.e2e
def test_sitl_run_with_the_ground_and_radio_links_over_udp_gives_the_tcp_run(monkeypatch):
    """The world's ground-telemetry and radio servers as UdpServers (planners on udpout: links):
    lockstep over UDP gives the same metrics and trajectories as over TCP."""
    from bridge.config import scenario_from_dict
    from bridge.sitl import ground_station as ground_telemetry
    from bridge.sitl import radio_hub as radio
    from bridge.sitl.engine import run_sitl

    sc = scenario_from_dict({"seed": 11, "steps": 40, "ground": {"n_agents": 100}, "engine": "sitl",
                             "uav": {"mobility": "multicopter"}, "planner": {"kind": "relay"},
                             "sitl": {"mock_base_port": 0}, "output": {"plots": False}})
    tcp = run_sitl(sc)
    made = []

    class CountingUdpServer(UdpServer):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            made.append(self)

    for module in (ground_telemetry, radio):  # the two world-side servers
        monkeypatch.setattr(module, "Server", CountingUdpServer)
    udp = run_sitl(sc)
    assert len(made) == 2 and all(srv.closed for srv in made)  # the ground station and the radio hub
    assert udp.steps_done == tcp.steps_done == 40 and not udp.partial
    np.testing.assert_array_equal(udp.components, tcp.components)
    np.testing.assert_array_equal(udp.coverage, tcp.coverage)
    np.testing.assert_array_equal(udp.uav_xy, tcp.uav_xy)
    assert not udp.extra["events"], udp.extra["events"]


# -- serial through a pseudo-terminal ---------------------------------------------------------------

def test_serial_link_is_raw_at_the_requested_baud(pty_pair):
    master, path = pty_pair
    link = connect(f"{path}:57600", 255, 191, _clock)
    try:
        attrs = termios.tcgetattr(link.fileno())
        assert attrs[4] == attrs[5] == termios.B57600
        assert not attrs[3] & (termios.ICANON | termios.ECHO | termios.ISIG)
        assert not attrs[1] & termios.OPOST and not attrs[0] & (termios.IXON | termios.ICRNL)
        # every byte value crosses unaltered both ways (CR, XON/XOFF, ^C are ordinary payload)
        payload = bytes(range(256)) * 4
        os.write(master, payload)
        got = b""
        deadline = time.monotonic() + 2.0
        while len(got) < len(payload) and time.monotonic() < deadline:
            select.select([link.sock], [], [], 0.1)
            try:
                got += os.read(link.fileno(), 4096)
            except BlockingIOError:
                pass
        assert got == payload
        link.send_frame(_heartbeat_frame())
        select.select([master], [], [], 1.0)
        assert os.read(master, 4096) == _heartbeat_frame()
        assert not link.datagram and link.bytes_out == len(_heartbeat_frame())
    finally:
        link.close()
    link.close()  # idempotent: the fd is not closed twice


def test_serial_device_gone_raises_link_closed(pty_pair):
    master, path = pty_pair
    link = connect(f"{path},115200", 255, 191, _clock)
    try:
        os.write(master, _heartbeat_frame())
        select.select([link.sock], [], [], 1.0)
        assert [m.get_type() for m in link.poll()] == ["HEARTBEAT"]
        assert link.poll() == []  # no data on a live port: nothing, not an error
        os.close(master)  # the far end vanishes (a USB adapter unplugged): EIO on the slave
        with pytest.raises(LinkClosed, match=path):
            for _ in range(50):
                link.poll(0.02)
        assert link.closed
    finally:
        link.close()


class _PtyToTcp:
    """A thread that pumps bytes between a pty master and a TCP endpoint (a UART cable to the mock)."""

    def __init__(self, master: int, port: int) -> None:
        self.master = master
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5.0)
        self.sock.setblocking(False)
        self.stop = threading.Event()
        self.bytes = [0, 0]  # to the mock, from the mock
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            r, _, _ = select.select([self.master, self.sock], [], [], 0.05)
            if self.master in r:
                try:
                    data = os.read(self.master, 4096)
                except OSError:  # the slave side is closed (EIO): wait for it to be reopened
                    data = b""
                    time.sleep(0.01)
                if data:
                    try:
                        self.sock.sendall(data)
                    except OSError:
                        return
                    self.bytes[0] += len(data)
            if self.sock in r:
                try:
                    data = self.sock.recv(65536)
                except BlockingIOError:
                    continue
                except OSError:  # the mock closed (end of the run): the cable is unplugged
                    return
                if not data:
                    return
                os.write(self.master, data)
                self.bytes[1] += len(data)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5.0)
        self.sock.close()


def _lockstep_tick(fleet, wall_s=0.0):
    def tick():
        fleet.advance(0.1)
        if wall_s:
            time.sleep(wall_s)  # let a pump thread carry the bytes across
    return tick


@pytest.mark.e2e
def test_vehicle_client_flies_the_mock_through_a_pty_serial_link(pty_pair, tmp_path):
    master, path = pty_pair
    fleet = MockFleet(1, base_port=0, lockstep=True)
    fleet.start()
    pump = link = None
    try:
        link = connect(f"{path}:57600", codec.PLANNER_SYSID, codec.PLANNER_COMPID, lambda: fleet.sim_time_s,
                       tlog=TlogWriter(tmp_path / "serial.tlog", 0))
        pump = _PtyToTcp(master, int(fleet.endpoints()[0]["serial0_port"]))
        # lockstep time runs while the pump thread carries bytes: generous ACK timeouts for loaded machines
        client = VehicleClient(link, lambda: fleet.sim_time_s, ClientConfig(takeoff_altitude_m=5.0, command_timeout_s=60.0))
        client.send_heartbeat()
        drive([client.prepare()], _lockstep_tick(fleet, 0.002))
        assert client.heartbeat is not None and client.target_system == 1
        assert client.armed and client.mode == CopterMode.GUIDED and client.altitude_m >= 4.75
        assert np.isfinite(client.position_ned_m).all()
        assert pump.bytes[0] > 0 and pump.bytes[1] > 0 and link.bytes_in == pump.bytes[1]
        assert link.dropped == 0
    finally:
        if link is not None:
            link.close()
        if pump is not None:
            pump.close()
        fleet.close()
    assert (tmp_path / "serial.tlog").stat().st_size > 0


@pytest.mark.e2e
def test_survnet_plan_on_a_companion_computer_talks_to_its_autopilot_over_a_uart(pty_pair):
    """`survnet plan` with ``--autopilot DEVICE:921600``: the planner's autopilot link is a pty whose
    far end is pumped to the world's mock (a UART to the flight controller), ground and radio on TCP."""
    from bridge.config import scenario_from_dict
    from bridge.sitl.engine import run_sitl
    from bridge.sitl.external import run_plan

    master, path = pty_pair
    sc = scenario_from_dict({"seed": 3, "steps": 30, "ground": {"n_agents": 60}, "uav": {"mobility": "multicopter"},
                             "engine": "sitl", "output": {"plots": False},
                             "sitl": {"mock_base_port": 0, "external_planners": "1",
                                      "external_step_timeout_s": 60.0}})  # generous: CI machines are shared
    urls, started, result = {}, threading.Event(), {}

    def announce(u):
        urls.update(u)
        started.set()

    world = threading.Thread(target=lambda: result.update(r=run_sitl(sc, RunHooks(announce=announce))))
    world.start()
    pump = None
    try:
        assert started.wait(30)
        pump = _PtyToTcp(master, parse_url(urls[1]["autopilot"]).port)
        logs = []
        assert run_plan(sc, 1, f"{path}:921600", urls[1]["radio"], urls[1]["ground"], log=logs.append) == 0, logs
        assert any(f"autopilot {path}:921600" in m for m in logs), logs
    finally:
        world.join(120)
        if pump is not None:
            pump.close()
    r = result["r"]
    assert r.steps_done == 30 and not r.partial, r.extra["events"]
    assert not any("killed" in e for e in r.extra["events"]), r.extra["events"]
    assert float(np.hypot(*(r.uav_xy[-1, 1] - r.uav_xy[0, 1]))) > 2.0  # the UART-linked UAV flew its mission
    assert pump.bytes[0] > 1000 and pump.bytes[1] > 1000


# -- UDP end to end against the bundled mock --------------------------------------------------------

@pytest.mark.e2e
def test_vehicle_client_over_udpin_gets_heartbeat_position_and_acks_from_the_mock(tmp_path):
    port = free_port(udp=True)
    link = connect(f"udpin:127.0.0.1:{port}", codec.PLANNER_SYSID, codec.PLANNER_COMPID, lambda: 0.0)
    fleet = MockFleet(1, base_port=0, lockstep=True, outs=[f"udp:127.0.0.1:{port}"])
    fleet.start()
    try:
        # lockstep time runs while the pump thread carries bytes: generous ACK timeouts for loaded machines
        client = VehicleClient(link, lambda: fleet.sim_time_s, ClientConfig(takeoff_altitude_m=5.0, command_timeout_s=60.0))
        drive([client.wait_heartbeat()], _lockstep_tick(fleet))
        assert client.heartbeat.type == mavlink.MAV_TYPE_QUADROTOR and client.target_system == 1
        # SET_MESSAGE_INTERVAL, ACKed 0 over UDP, then LOCAL_POSITION_NED at the requested 2 Hz
        drive([client.request_streams()], _lockstep_tick(fleet))
        t0 = fleet.sim_time_s
        seen = []
        while fleet.sim_time_s < t0 + 5.0:
            fleet.advance(0.1)
            seen += [m for m in client.pump() if m.get_type() == "LOCAL_POSITION_NED"]
        # (the mock, like ArduCopter, sends it once its EKF has a position, a little after boot)
        gaps = np.diff([m.time_boot_ms for m in seen])
        assert len(seen) >= 5 and np.all(gaps == 500), [m.time_boot_ms for m in seen]
        assert np.isfinite(client.position_ned_m).all()
        drive([client.prepare()], _lockstep_tick(fleet))  # GUIDED, arm, takeoff: every ACK over UDP
        assert client.armed and client.altitude_m >= 4.75
        # velocity setpoints over UDP move it
        x0 = client.position_ned_m[0]
        for _ in range(40):
            client.send_velocity(np.array([3.0, 0.0, 0.0]), int(fleet.sim_time_s * 1000))
            fleet.advance(0.25)
            client.pump()
        assert client.position_ned_m[0] - x0 > 10.0
        assert link.frames_unsent == 0 and link.dropped == 0
    finally:
        link.close()
        fleet.close()


@pytest.mark.e2e
def test_mock_command_line_out_udp_talks_to_a_udpin_link():
    """``survnet mock --out udp:HOST:PORT`` (a separate process, real time) answers a udpin link."""
    port = free_port(udp=True)
    link = connect(f"udpin:127.0.0.1:{port}", codec.PLANNER_SYSID, codec.PLANNER_COMPID, _clock)
    proc = subprocess.Popen([sys.executable, "-m", "bridge.cli", "mock", "--base-port", "0", "--speedup", "5",
                             "--out", f"udp:127.0.0.1:{port}"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        client = VehicleClient(link, _clock, ClientConfig(heartbeat_timeout_s=20.0))
        wait = lambda: select.select([link.sock], [], [], 0.05)  # noqa: E731 - real time passes
        drive([client.wait_heartbeat()], wait)
        drive([client.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                              200_000)], wait)
        assert client.heartbeat is not None
    finally:
        link.close()
        proc.terminate()
        out, err = proc.communicate(timeout=10)
    assert b"udp:127.0.0.1:%d (out)" % port in out, (out, err)


@pytest.mark.e2e
def test_sitl_run_over_udp_against_real_time_mocks(tmp_path):
    """The whole sitl engine with ``sitl.autopilots=udpin:...``: one real-time mock per UAV, each
    sending to its own UDP port (as four ArduCopters with ``--serial0 udpclient:``)."""
    from bridge.config import scenario_from_dict
    from bridge.run.geometry import geodetic_origin, initial_uav_positions
    from bridge.sitl.engine import run_sitl

    n, speedup = 2, 5.0
    ports = [free_port(udp=True) for _ in range(n)]
    sc = scenario_from_dict({
        "seed": 3, "steps": 15, "ground": {"n_agents": 40}, "engine": "sitl", "output": {"plots": False},
        "uav": {"n_uavs": n, "mobility": "multicopter"},
        "sitl": {"autopilots": ",".join(f"udpin:127.0.0.1:{p}" for p in ports), "speedup": speedup},
    })
    origin = geodetic_origin(sc)
    start = initial_uav_positions(n, sc.uav.initial_square_m, sc.field_size_m)
    fleets = []
    try:
        for i in range(n):
            f = MockFleet(1, base_port=0, lockstep=False, speedup=speedup, outs=[f"udp:127.0.0.1:{ports[i]}"],
                          home=(origin.lat_deg, origin.lon_deg, origin.alt_m), start_ned_m=[[*start[i], 0.0]],
                          param_overrides={"SYSID_THISMAV": i + 1})
            f.start()
            fleets.append(f)
        t0 = time.monotonic()
        r = run_sitl(sc, RunHooks(out_dir=tmp_path))
        wall = time.monotonic() - t0
        assert r.steps_done == 15 and not r.partial, r.extra
        assert np.all(np.abs(r.uav_xy[0] - start) < 20.0)
        assert r.extra["autopilots"] == [f"udpin:127.0.0.1:{p}" for p in ports]
        for i in range(n):
            assert (tmp_path / "tlogs" / f"uav{i}.tlog").stat().st_size > 0
        print(f"sitl over UDP, {n} real-time mocks at {speedup}x: {wall:.1f} s wall")
    finally:
        for f in fleets:
            f.close()


# -- ArduCopter SITL over UDP -----------------------------------------------------------------------

BIN = os.environ.get("SURVNET_ARDUPILOT_BIN")
DEFAULTS = os.environ.get("SURVNET_ARDUPILOT_DEFAULTS", "/work/shared/ardupilot/copter.parm")


def _free_base_port() -> int:
    """A base port P with TCP P, P+2, P+3 free (SITL's SERIAL0..2), never a fixed one."""
    for _ in range(50):
        p = free_port() // 10 * 10
        if p + 3 > 65535:
            continue
        try:
            for off in (0, 1, 2, 3):
                with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                    s.bind(("127.0.0.1", p + off))
            return p
        except OSError:
            continue
    raise RuntimeError("no free base port")


@pytest.fixture
def arducopter_udp(tmp_path):
    """A cold arducopter in a temp dir sending SERIAL0 to a udpin link; killed afterwards."""
    if not BIN:
        pytest.skip("SURVNET_ARDUPILOT_BIN not set (path to an arducopter SITL binary)")
    port = free_port(udp=True)
    link = connect(f"udpin:127.0.0.1:{port}", codec.PLANNER_SYSID, codec.PLANNER_COMPID, _clock)
    cmd = [BIN, "--model", "quad", "--speedup", "5", "-I", "0", "--base-port", str(_free_base_port()),
           "--sysid", "1", "--home", "-35.363261,149.165230,584,90", "-w",
           "--serial0", f"udpclient:127.0.0.1:{port}"]
    if DEFAULTS and os.path.exists(DEFAULTS):
        cmd[1:1] = ["--defaults", DEFAULTS]
    log = open(tmp_path / "arducopter.log", "wb")
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=log, stderr=subprocess.STDOUT)
    try:
        yield link, proc, t0, tmp_path / "arducopter.log"
    finally:
        link.close()
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        log.close()


@pytest.mark.e2e
@pytest.mark.ardupilot
@pytest.mark.slow
def test_arducopter_serial0_udpclient_boots_at_once_and_acks_over_udpin(arducopter_udp):
    link, proc, t0, log = arducopter_udp
    client = VehicleClient(link, _clock, ClientConfig(heartbeat_timeout_s=30.0, position_source="global"))

    def tick():
        if proc.poll() is not None:
            raise AssertionError(f"arducopter exited {proc.returncode}: {log.read_bytes()[-2000:]!r}")
        select.select([link.sock], [], [], 0.05)

    # nobody connected to anything: with SERIAL0 on UDP it boots and talks at once
    drive([client.wait_heartbeat()], tick)
    t_hb = time.monotonic() - t0
    assert client.heartbeat.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA and client.target_system == 1
    client.send_heartbeat()  # as a GCS would; not needed for the replies (udpclient knows our port)
    t1 = time.monotonic()
    drive([client.request_streams()], tick)  # SET_MESSAGE_INTERVAL GLOBAL_POSITION_INT 2 Hz, ACK 0
    t_ack = time.monotonic() - t1
    n = 0
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        tick()
        n += sum(m.get_type() == "GLOBAL_POSITION_INT" for m in client.pump())
    # 2 Hz of vehicle time at --speedup 5 over 2 s of wall: ~20 (ArduPilot rates are exact)
    assert 14 <= n <= 26, n
    # SERIAL0 is also the console: the boot text ("Init ArduCopter ...") arrives as datagrams of
    # plain text and is dropped as garbage; HOME_POSITION is dropped for its NaN quaternion
    assert link.frames_unsent == 0 and link.bytes_in > 0
    print(f"arducopter over udpin: first HEARTBEAT {t_hb:.2f} s after start, ACK in {t_ack * 1000:.0f} ms, "
          f"{n} GLOBAL_POSITION_INT in 2 s wall")


@pytest.mark.e2e
@pytest.mark.ardupilot
@pytest.mark.slow
@pytest.mark.skipif(not BIN, reason="SURVNET_ARDUPILOT_BIN not set (path to an arducopter SITL binary)")
def test_sitl_run_against_two_arducopters_over_udp(tmp_path):
    """The whole mission (GUIDED, arm, takeoff, 20 steps of setpoints, LAND) with every autopilot
    link on ``udpin:``, each arducopter sending SERIAL0 there (``--serial0 udpclient:``)."""
    from bridge.config import scenario_from_dict
    from bridge.run.geometry import autopilot_homes, initial_uav_positions
    from bridge.sitl.engine import run_sitl

    n, speedup = 2, 5
    ports = [free_port(udp=True) for _ in range(n)]
    sc = scenario_from_dict({
        "seed": 1, "steps": 20, "ground": {"n_agents": 50}, "engine": "sitl", "output": {"plots": False},
        "uav": {"n_uavs": n, "mobility": "multicopter"},
        "sitl": {"autopilots": ",".join(f"udpin:127.0.0.1:{p}" for p in ports), "speedup": float(speedup),
                 "position_source": "global", "arm_timeout_s": 120.0, "takeoff_timeout_s": 90.0,
                 "heartbeat_timeout_s": 60.0},
    })
    homes = autopilot_homes(sc)
    procs, logs = [], []
    try:
        for i in range(n):
            d = tmp_path / f"ap{i}"
            d.mkdir()
            logs.append(open(d / "arducopter.log", "wb"))
            cmd = [BIN, "--model", "quad", "--speedup", str(speedup), "-I", str(i), "--base-port",
                   str(_free_base_port()), "--sysid", str(i + 1), "--home", homes[i], "-w",
                   "--serial0", f"udpclient:127.0.0.1:{ports[i]}"]
            if DEFAULTS and os.path.exists(DEFAULTS):
                cmd[1:1] = ["--defaults", DEFAULTS]
            # they start sending at once: the engine's udpin links bind within a second, and
            # whatever came before (boot text, a HEARTBEAT) is simply not heard
            procs.append(subprocess.Popen(cmd, cwd=d, stdout=logs[-1], stderr=subprocess.STDOUT))
        # With SERIAL0 on UDP they boot without a client. Let them pass "ArduPilot Ready" and the
        # one-off flight-mode RC read that follows it (which silently overrides a GUIDED set
        # before it; docs/SITL.md) before the engine sets GUIDED: 3 s wall = 15 s vehicle.
        time.sleep(3.0)
        t0 = time.monotonic()
        r = run_sitl(sc, RunHooks(out_dir=tmp_path))
        wall = time.monotonic() - t0
        dead = [(i, p.returncode) for i, p in enumerate(procs) if p.poll() is not None]
        assert not dead, (dead, [(tmp_path / f"ap{i}" / "arducopter.log").read_bytes()[-1500:] for i, _ in dead])
        assert r.steps_done == 20 and not r.partial, r.extra
        start = initial_uav_positions(n, 300.0, 1000.0)
        assert np.all(np.abs(r.uav_xy[0] - start) < 20.0)
        assert not any("landing:" in e for e in r.extra["events"]), r.extra["events"]
        for i in range(n):
            assert (tmp_path / "tlogs" / f"uav{i}.tlog").stat().st_size > 0
        print(f"sitl run over UDP against {n} arducopters at {speedup}x: {wall:.1f} s wall")
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)
        for f in logs:
            f.close()
