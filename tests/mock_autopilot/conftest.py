"""Shared helpers: a lockstep fleet on OS-chosen ports and a minimal pymavlink GCS."""

from __future__ import annotations

import math
import select
import socket

import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from mock_autopilot import MockFleet


class Gcs:
    """A ground station on one TCP channel of a lockstep fleet; it owns the clock steps."""

    def __init__(self, fleet: MockFleet, instance: int = 0, serial: int = 0,
                 sysid: int = 255, compid: int = 190, mavlink1: bool = False) -> None:
        self.fleet = fleet
        port = fleet.endpoints()[instance][f"serial{serial}_port"]
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5)
        # Lockstep needs every byte in the mock's socket before advance(): no Nagle delay
        # (pymavlink's mavtcp sets the same option).
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.setblocking(False)
        self.mav = m.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mavlink1 = mavlink1
        self.parser = m.MAVLink(None)
        self.parser.robust_parsing = True
        self.msgs: list = []
        self.target = fleet.endpoints()[instance]["sysid"]
        self.heartbeats = True
        self._hb_due = 0.0

    def send(self, msg) -> None:
        self.sock.sendall(msg.pack(self.mav, force_mavlink1=self.mavlink1))

    def send_raw(self, data: bytes) -> None:
        self.sock.sendall(data)

    def pump(self) -> list:
        new: list = []
        while True:
            r, _, _ = select.select([self.sock], [], [], 0.0)
            if not r:
                break
            data = self.sock.recv(1 << 20)
            if not data:
                break
            new += [x for x in (self.parser.parse_buffer(data) or [])
                    if not isinstance(x, m.MAVLink_bad_data)]
        self.msgs += new
        return new

    def step(self, seconds: float, dt: float = 0.1, each=None) -> list:
        """Advance the fleet in dt slices, 1 Hz GCS heartbeats, collecting what arrives."""
        got: list = []
        n = max(int(round(seconds / dt)), 1)
        for _ in range(n):
            if self.heartbeats and self.fleet.sim_time_s + 1e-9 >= self._hb_due:
                self.send(m.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
                self._hb_due = self.fleet.sim_time_s + 1.0
            if each is not None:
                each()
            self.fleet.advance(dt)
            got += self.pump()
        return got

    def command(self, command: int, *params: float, use_int: bool = False):
        """Send a command and return its COMMAND_ACK (within one 20 ms step)."""
        p = list(params) + [0.0] * (7 - len(params))
        if use_int:
            self.send(m.MAVLink_command_int_message(self.target, 1, 0, command, 0, 0, *p[:4],
                                                    int(p[4]), int(p[5]), p[6]))
        else:
            self.send(m.MAVLink_command_long_message(self.target, 1, command, 0, *p))
        got = self.step(0.02, dt=0.02)
        acks = [x for x in got if x.get_type() == "COMMAND_ACK" and x.command == command]
        assert acks, f"no COMMAND_ACK for {command}"
        return acks[0]

    def texts(self, msgs=None) -> list[str]:
        """STATUSTEXT strings, chunked ones (same non-zero id) joined."""
        out: list[str] = []
        last_id = None
        for x in (self.msgs if msgs is None else msgs):
            if x.get_type() != "STATUSTEXT":
                continue
            if x.id and x.id == last_id and x.chunk_seq > 0:
                out[-1] += x.text
            else:
                out.append(x.text)
            last_id = x.id
        return out

    def last(self, mtype: str):
        for x in reversed(self.msgs):
            if x.get_type() == mtype:
                return x
        return None

    def velocity(self, vn: float, ve: float, vd: float, frame: int = 1,
                 mask: int = 3527) -> None:
        self.send(m.MAVLink_set_position_target_local_ned_message(
            0, self.target, 1, frame, mask, 0, 0, 0, vn, ve, vd, 0, 0, 0, 0, 0))

    def set_interval(self, msg_id: int, hz: float) -> None:
        self.command(511, msg_id, 1e6 / hz if hz > 0 else -1)

    def close(self) -> None:
        self.sock.close()


def airborne(gcs: Gcs, alt_m: float = 10.0) -> None:
    """Boot, GUIDED, arm, take off to alt_m and settle there."""
    gcs.step(2.5)
    gcs.set_interval(32, 10)
    assert gcs.command(176, 1, 4).result == 0
    assert gcs.command(400, 1).result == 0
    assert gcs.command(22, 0, 0, 0, 0, 0, 0, alt_m).result == 0
    gcs.step(16.0)
    lp = gcs.last("LOCAL_POSITION_NED")
    assert lp is not None and math.isclose(lp.z, -alt_m, abs_tol=0.3)


@pytest.fixture
def fleet():
    f = MockFleet(1, base_port=0, lockstep=True)
    f.start()
    yield f
    f.close()


@pytest.fixture
def gcs(fleet):
    g = Gcs(fleet)
    yield g
    g.close()
