"""A pymavlink client for the PX4-profile mock in lockstep, on a free UDP port: it sends to the
vehicle's offboard link first (as ``udpout:``), and the vehicle answers it from then on."""

from __future__ import annotations

import math
import select
import socket

from pymavlink.dialects.v20 import ardupilotmega as m

from mock_autopilot import MockFleet

#: type_mask of a velocity-only SET_POSITION_TARGET_LOCAL_NED (what survnet and MAVSDK send)
VELOCITY_MASK = 3527


def custom_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


class Px4Gcs:
    """A ground station on instance ``instance``'s offboard link; it owns the clock steps."""

    def __init__(self, fleet: MockFleet, instance: int = 0, sysid: int = 255, compid: int = 190,
                 gcs_heartbeat: bool = True) -> None:
        self.fleet = fleet
        port = fleet.endpoints()[instance]["offboard_port"]
        self.addr = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = m.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.parser = m.MAVLink(None)
        self.parser.robust_parsing = True
        self.msgs: list = []
        self.target = fleet.endpoints()[instance]["sysid"]
        #: a GCS-type HEARTBEAT every second (PX4 sends STATUSTEXT only to a link with a GCS)
        self.heartbeats = gcs_heartbeat
        self._hb_due = 0.0
        self.streaming: tuple[float, float, float] | None = None   # velocity setpoints each step
        self.last_setpoint_s = float("nan")     # simulated time the last streamed setpoint went

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.addr)

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.addr)

    def pump(self) -> list:
        new: list = []
        while select.select([self.sock], [], [], 0.0)[0]:
            data, _ = self.sock.recvfrom(65536)
            new += [x for x in (self.parser.parse_buffer(data) or []) if not isinstance(x, m.MAVLink_bad_data)]
        self.msgs += new
        return new

    def step(self, seconds: float, dt: float = 0.1) -> list:
        """Advance in dt slices: 1 Hz GCS heartbeats, the velocity stream if set; collect."""
        got: list = []
        for _ in range(max(int(round(seconds / dt)), 1)):
            if self.heartbeats and self.fleet.sim_time_s + 1e-9 >= self._hb_due:
                self.send(m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, 8, 0, 0, 0, 3))
                self._hb_due = self.fleet.sim_time_s + 1.0
            if self.streaming is not None:
                self.velocity(*self.streaming)
                self.last_setpoint_s = self.fleet.sim_time_s
            self.fleet.advance(dt)
            got += self.pump()
        return got

    def command(self, command: int, *params: float, target: int | None = None):
        """Send a COMMAND_LONG and return its COMMAND_ACK (None if none came within 0.2 s)."""
        p = list(params) + [0.0] * (7 - len(params))
        self.send(m.MAVLink_command_long_message(self.target if target is None else target, 1,
                                                 command, 0, *p))
        got = self.step(0.2, dt=0.02)
        acks = [x for x in got if x.get_type() == "COMMAND_ACK" and x.command == command]
        return acks[0] if acks else None

    def acks_for(self, command: int) -> list:
        return [x for x in self.msgs if x.get_type() == "COMMAND_ACK" and x.command == command]

    def set_mode(self, main: int, sub: int = 0):
        return self.command(176, 1, main, sub)

    def velocity(self, vn: float, ve: float, vd: float, mask: int = VELOCITY_MASK, frame: int = 1) -> None:
        self.send(m.MAVLink_set_position_target_local_ned_message(
            0, self.target, 1, frame, mask, 0, 0, 0, vn, ve, vd, 0, 0, 0, 0, 0))

    def last(self, mtype: str):
        for x in reversed(self.msgs):
            if x.get_type() == mtype:
                return x
        return None

    def mode(self) -> tuple[int, int]:
        hb = self.last("HEARTBEAT")
        return (hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF

    def texts(self) -> list[str]:
        """STATUSTEXT strings, chunks of one text (same id, chunk_seq > 0) joined."""
        out: list[str] = []
        last_id = None
        for x in self.msgs:
            if x.get_type() != "STATUSTEXT":
                continue
            if x.chunk_seq > 0 and x.id == last_id:
                out[-1] += x.text
            else:
                out.append(x.text)
            last_id = x.id
        return out

    def altitude(self) -> float:
        return -self.last("LOCAL_POSITION_NED").z

    def wait_armable(self, timeout_s: float = 60.0) -> float:
        """Step until SYS_STATUS shows the PREARM health bit; the simulated time (s)."""
        t0 = self.fleet.sim_time_s
        while self.fleet.sim_time_s - t0 < timeout_s:
            self.step(0.5)
            st = self.last("SYS_STATUS")
            if st is not None and st.onboard_control_sensors_health & m.MAV_SYS_STATUS_PREARM_CHECK:
                return self.fleet.sim_time_s
        raise AssertionError("never armable")

    def airborne(self, alt_m: float = float("nan")) -> None:
        """Arm once healthy, take off (default altitude), wait for AUTO.LOITER."""
        self.wait_armable()
        assert self.command(400, 1).result == 0
        amsl = math.nan if math.isnan(alt_m) else self.last("HOME_POSITION").altitude * 1e-3 + alt_m
        n = len(self.msgs)
        assert self.command(22, 0, 0, 0, math.nan, math.nan, math.nan, amsl).result == 0
        seen: list[tuple[int, int]] = []
        for _ in range(300):
            self.step(0.1)
            seen = [((x.custom_mode >> 16) & 0xFF, (x.custom_mode >> 24) & 0xFF) for x in self.msgs[n:]
                    if x.get_type() == "HEARTBEAT"]
            if (4, 2) in seen and seen[-1] == (4, 3):
                break
        assert (4, 2) in seen and seen[-1] == (4, 3), seen

    def close(self) -> None:
        self.sock.close()
