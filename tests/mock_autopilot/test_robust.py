"""A mock that holds its ground: sequence numbers, a lockstep port that never blocks, sockets
bound as asked, a --params file that is never a YAML, and clean CLI errors."""

from __future__ import annotations

import os
import pathlib
import select
import signal
import socket
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as m

from mock_autopilot import CopterMode, MockFleet
from mock_autopilot.__main__ import _glue_negative_values, build_parser
from mock_autopilot.__main__ import main as mock_main

SURVNET = str(pathlib.Path(sys.executable).with_name("survnet"))
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


# ---- sequence numbers ------------------------------------------------------------------------

def test_sequence_numbers_count_per_link_so_loss_reads_zero():
    f = MockFleet(1, base_port=0, lockstep=False, speedup=5.0)
    f.start()
    try:
        conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{f.endpoints()[0]['serial0_port']}",
                                          source_system=255, source_component=190)
        for mid in (m.MAVLINK_MSG_ID_ATTITUDE, m.MAVLINK_MSG_ID_SYS_STATUS,
                    m.MAVLINK_MSG_ID_VFR_HUD, m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT):
            conn.mav.command_long_send(1, 1, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, 2e4,
                                       0, 0, 0, 0, 0)
        seqs = []
        deadline = time.monotonic() + 20.0
        while len(seqs) < 400 and time.monotonic() < deadline:
            msg = conn.recv_match(blocking=True, timeout=1.0)
            if msg is not None and msg.get_srcSystem() == 1:
                seqs.append(msg.get_seq())
        conn.close()
    finally:
        f.close()
    assert len(seqs) >= 400
    assert conn.mav_loss == 0 and conn.packet_loss() == 0.0
    assert len(set(seqs)) == 256                        # wraps through every value


# ---- lockstep control port ---------------------------------------------------------------------

def _start_cli(*args: str) -> tuple[subprocess.Popen, dict[str, str]]:
    """`survnet mock ARGS` in a child; returns it and its printed endpoint lines."""
    proc = subprocess.Popen([SURVNET, "mock", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV)
    lines: dict[str, str] = {}
    want = 2 if "--lockstep-port" in args else 1
    for _ in range(want):
        line = proc.stdout.readline()            # the child prints its endpoints at once
        if not line:
            proc.kill()
            raise AssertionError(f"mock did not start: {proc.stderr.read()}")
        lines["control" if line.startswith("lockstep control:") else "instance0"] = line.strip()
    return proc, lines


def _control_addr(lines) -> tuple[str, int]:
    host, port = lines["control"].split("tcp:", 1)[1].rsplit(":", 1)
    return host, int(port)


def _ask(addr, text: str, timeout: float = 5.0) -> str:
    with socket.create_connection(addr, timeout=timeout) as s:
        s.sendall(text.encode() + b"\n")
        buf = b""
        while not buf.endswith(b"\n"):
            chunk = s.recv(4096)
            if not chunk:
                break
            buf += chunk
    return buf.decode().strip()


def test_controller_that_never_reads_cannot_freeze_the_mock():
    proc, lines = _start_cli("--base-port", "0", "--lockstep-port", "0",
                             "--home", "-35.3,149.1,584,90")   # negative, no "=": parses
    try:
        addr = _control_addr(lines)
        flood = socket.socket()
        flood.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        flood.connect(addr)
        flood.setblocking(False)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 2.0:               # sends and sends, never reads
            try:
                flood.send(b"time\n" * 4096)
            except BlockingIOError:
                time.sleep(0.005)
            except OSError:
                break                                    # dropped already
        t1 = time.monotonic()
        assert _ask(addr, "step 0.5").startswith("ok ")  # another controller is served
        assert time.monotonic() - t1 < 5.0
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0                # SIGTERM still works
        flood.close()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_controller_that_stops_reading_is_dropped():
    from mock_autopilot.transport import ControlServer
    server = ControlServer("127.0.0.1", 0)
    slow = socket.socket()
    slow.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    slow.connect((server.host, server.port))
    slow.setblocking(False)
    good = socket.create_connection((server.host, server.port), timeout=5)
    try:
        t0 = time.monotonic()
        while server.dropped == 0 and time.monotonic() - t0 < 20.0:
            try:
                slow.send(b"time\n" * 1024)
            except (BlockingIOError, OSError):
                pass
            for sock, _line in server.poll():
                server.reply(sock, "ok 0")
            for c in server.conns:
                c.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
            server.flush()
        assert server.dropped == 1 and len(server.conns) == 1     # only the slow one
        good.sendall(b"time\n")
        for _ in range(100):
            for sock, _line in server.poll():
                server.reply(sock, "ok 0")
            server.flush()
            r, _, _ = select.select([good], [], [], 0.01)
            if r:
                break
        assert good.recv(100) == b"ok 0\n"
    finally:
        slow.close()
        good.close()
        server.close()


# ---- UDP outputs -------------------------------------------------------------------------------

def test_udp_out_binds_and_sends_as_asked_and_hears_only_its_peer():
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.2", 0))
    peer.settimeout(2.0)
    port = peer.getsockname()[1]
    f = MockFleet(1, base_port=0, lockstep=True, outs=[f"udp:127.0.0.2:{port}"])
    f.start()
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.1", 0))
    try:
        udp = f.instances[0].udp[0]
        assert udp.sock.getsockname()[0] == "127.0.0.1"       # the fleet's --host
        assert udp.sock.getpeername() == ("127.0.0.2", port)
        f.advance(2.5)
        data, src = peer.recvfrom(65536)
        assert src == udp.sock.getsockname()
        mav = m.MAVLink(None, srcSystem=255, srcComponent=190)
        mode = m.MAVLink_command_long_message(1, 1, m.MAV_CMD_DO_SET_MODE, 0, 1,
                                              CopterMode.LOITER, 0, 0, 0, 0, 0)
        stranger.sendto(mode.pack(mav), src)                   # not the peer: ignored
        f.advance(0.2)
        assert f.vehicles[0].mode == CopterMode.STABILIZE
        peer.sendto(mode.pack(mav), src)                       # the peer: obeyed
        f.advance(0.2)
        assert f.vehicles[0].mode == CopterMode.LOITER
    finally:
        f.close()
        peer.close()
        stranger.close()


# ---- --params ----------------------------------------------------------------------------------

def test_params_never_overwrites_a_file_that_is_not_a_parameter_file(tmp_path, capsys):
    yaml = tmp_path / "scenario.yaml"
    yaml.write_text("name: paper\nuav:\n  altitude_m: 30\n")
    assert mock_main(["--base-port", "0", "--params", str(yaml)], prog="survnet") == 2
    assert "survnet: error: --params" in capsys.readouterr().err
    assert yaml.read_text() == "name: paper\nuav:\n  altitude_m: 30\n"
    assert mock_main(["--base-port", "0", "--params", str(tmp_path)], prog="survnet") == 2
    assert "is a directory" in capsys.readouterr().err
    assert mock_main(["--params", str(tmp_path / "no" / "x.parm")], prog="survnet") == 2


def test_params_file_written_when_new_or_holding_parameters(tmp_path):
    new = tmp_path / "new.parm"
    f = MockFleet(1, base_port=0, lockstep=True, params_file=str(new))
    f.vehicles[0].params.set("RTL_ALT", 2000)
    assert "RTL_ALT 2000" in new.read_text()
    old = tmp_path / "old.parm"
    old.write_text("# saved\nRTL_ALT,3000\nSOME_OTHER_PARAM 1.5e+01\n\n")
    f = MockFleet(1, base_port=0, lockstep=True, params_file=str(old))
    assert f.vehicles[0].params["RTL_ALT"] == 3000
    f.vehicles[0].params.set("RTL_ALT", 2500)
    text = old.read_text()
    assert text.startswith("# saved\nRTL_ALT,2500\nSOME_OTHER_PARAM 1.5e+01\n\n")   # nothing lost, in place


def test_saving_the_params_keeps_the_users_comments_and_layout(tmp_path):
    """A save wrote the mock's table and the other names' lines alone: a hand-written file lost
    every comment and blank line, and a line's trailing note."""
    path = tmp_path / "mine.parm"
    mine = ("# my copter, tuned 2026-12-20\n\nWPNAV_SPEED 800   # slower near the team\n"
            "  RTL_ALT,3000\n# LAND_SPEED 30  (tried, too fast)\nSERVO9_FUNCTION 1 # ArduPilot's, not the mock's\n")
    path.write_text(mine)
    f = MockFleet(1, base_port=0, lockstep=True, params_file=str(path))
    f.vehicles[0].params.set("WPNAV_SPEED", 650)
    lines = path.read_text().splitlines()
    assert lines[:6] == ["# my copter, tuned 2026-12-20", "", "WPNAV_SPEED 650   # slower near the team",
                         "  RTL_ALT,3000", "# LAND_SPEED 30  (tried, too fast)",
                         "SERVO9_FUNCTION 1 # ArduPilot's, not the mock's"]
    rest = dict(line.split() for line in lines[6:])  # the mock's other parameters, after the user's lines
    assert "WPNAV_SPEED" not in rest and "RTL_ALT" not in rest and rest["LAND_SPEED"] == "50"
    f2 = MockFleet(1, base_port=0, lockstep=True, params_file=str(path))
    assert f2.vehicles[0].params["WPNAV_SPEED"] == 650 and f2.vehicles[0].params["RTL_ALT"] == 3000


def test_saving_the_params_touches_no_other_file(tmp_path):
    """A save went through a fixed PATH.tmp: a file of that name (someone's) was written over and
    renamed away. Now a hidden temporary of its own, and the file keeps its mode."""
    path = tmp_path / "mock.parm"
    path.write_text("RTL_ALT 3000\n")
    path.chmod(0o640)
    theirs = tmp_path / "mock.parm.tmp"
    theirs.write_text("someone's notes")
    f = MockFleet(1, base_port=0, lockstep=True, params_file=str(path))
    f.vehicles[0].params.set("RTL_ALT", 2500)
    assert "RTL_ALT 2500" in path.read_text() and path.stat().st_mode & 0o777 == 0o640
    assert theirs.read_text() == "someone's notes"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mock.parm", "mock.parm.tmp"]


# ---- CLI errors --------------------------------------------------------------------------------

def test_home_with_a_negative_first_number_parses_without_equals():
    args = build_parser().parse_args(_glue_negative_values(["--home", "-35.3,149.1,584,90"]))
    assert args.home == (-35.3, 149.1, 584.0)


@pytest.mark.parametrize("home", ["1,2", "a,b,c", "nan,0,0", "0,0,inf", "91,0,0", "0,0,0,abc",
                                  "-35,149", "0,0,1e9"])
def test_malformed_home_is_an_error(home, capsys):
    assert mock_main(["--base-port", "0", "--home", home], prog="survnet") == 2
    err = capsys.readouterr().err
    assert "survnet: error:" in err and "--home" in err and "Traceback" not in err


def _bad(args: list[str]) -> str:
    r = subprocess.run([SURVNET, "mock", *args], capture_output=True, text=True, timeout=60,
                       env=ENV)
    assert r.returncode == 2, (args, r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("survnet: error: "), r.stderr
    return last


def test_every_bad_survnet_mock_option_is_a_clean_error(tmp_path, capsys):
    # Through the survnet console script (the "survnet:" prefix comes from its argv[0]) ...
    assert "65543" in _bad(["--base-port", "65530", "--instances", "2"])
    assert "NOT_A_PARAM" in _bad(["--set", "NOT_A_PARAM=1"])
    # ... and the rest in process, as `survnet mock` calls it.
    cases = [(["--base-port", "65536"], "65536"), (["--base-port", "-5"], "-5"),
             (["--lockstep-port", "99999"], "99999"), (["--out", "udp:127.0.0.1:99999"], "99999"),
             (["--params", str(tmp_path)], "directory"), (["--speedup", "nan"], "speedup"),
             (["--instances", "0"], "instances"), (["--boot", "slow"], "--boot")]
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        cases.append((["--base-port", str(busy.getsockname()[1])], "cannot listen"))
        for args, needle in cases:
            assert mock_main(args, prog="survnet") == 2, args
            err = capsys.readouterr().err
            last = err.strip().splitlines()[-1]
            assert last.startswith("survnet: error: ") and needle in last, (args, err)
            assert "Traceback" not in err


def test_every_socket_binds_to_the_host_asked_for():
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    f = MockFleet(1, base_port=0, lockstep=True, host="127.0.0.2",
                  outs=[f"udp:127.0.0.1:{peer.getsockname()[1]}"])
    f.start(lockstep_port=0)
    try:
        socks = [s.sock for s in f.instances[0].servers] + [u.sock for u in f.instances[0].udp]
        socks.append(f.control.sock)
        assert {s.getsockname()[0] for s in socks} == {"127.0.0.2"}
    finally:
        f.close()
        peer.close()
