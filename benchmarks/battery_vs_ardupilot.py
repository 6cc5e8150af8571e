"""Benchmark: the bundled mock's battery, failsafe and wind against ArduCopter SITL, side by side.

Flies the same script over MAVLink (pymavlink, TCP SERIAL0) against a mock started with
``python -m mock_autopilot`` and against a cold ``arducopter --model quad`` (both in real time at
``--speedup``), and prints a markdown table:

* ``energy``: take off to 10 m, hover, fly north at 5 then 10 m/s, stop, climb at 2.5 m/s, hover;
  BATTERY_STATUS current averaged over the second half of each phase;
* ``wind``: SIM_WIND_SPD 8 from the north (SIM_WIND_T 1: the same wind at every height), hover,
  5 m/s into the wind, 5 m/s with it, 10 m/s into it: current and ground speed;
* ``failsafe``: BATT_CAPACITY 600 mAh, BATT_LOW_MAH 300 with BATT_FS_LOW_ACT 2 (RTL), BATT_CRT_MAH
  150 with BATT_FS_CRT_ACT 1 (LAND), hovering: vehicle seconds from arming to each STATUSTEXT and
  the mode that follows.

Times are the vehicle's own (``time_boot_ms``). Not a test: real time on a shared machine; the
load average is printed.

    .venv/bin/python benchmarks/battery_vs_ardupilot.py [--binary /opt/ardupilot/arducopter]
        [--defaults /opt/ardupilot/copter.parm] [--speedup 5] [--only mock|ardupilot]
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as m

PORT = 15760   # outside the kernel's ephemeral range (see /work/shared/ardupilot/README.md)
HOME = "-35.363261,149.165230,584,90"


class Link:
    """A minimal GCS on TCP: heartbeats, commands, params, velocity setpoints, the vehicle clock."""

    def __init__(self, port: int, timeout_s: float = 60.0) -> None:
        t0 = time.monotonic()
        while True:
            try:
                self.sock = socket.create_connection(("127.0.0.1", port), timeout=2)
                break
            except OSError:
                if time.monotonic() - t0 > timeout_s:
                    raise
                time.sleep(0.2)
        self.sock.setblocking(False)
        self.mav = m.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = m.MAVLink(None)
        self.parser.robust_parsing = True
        self.boot_ms = 0
        self.last: dict[str, object] = {}
        self.texts: list[tuple[float, str]] = []
        self.modes: list[tuple[float, int]] = []
        self.acks: list = []
        self._hb = 0.0

    def send(self, msg) -> None:
        self.sock.sendall(msg.pack(self.mav))

    @property
    def t(self) -> float:
        """Vehicle seconds since boot (the newest time_boot_ms seen)."""
        return self.boot_ms / 1000.0

    def pump(self, wall_s: float = 0.02) -> None:
        end = time.monotonic() + wall_s
        while True:
            if time.monotonic() - self._hb > 0.2:
                self.send(m.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
                self._hb = time.monotonic()
            try:
                data = self.sock.recv(1 << 16)
            except BlockingIOError:
                data = b""
            for x in self.parser.parse_buffer(data) or []:
                if isinstance(x, m.MAVLink_bad_data) or x.get_srcSystem() != 1:
                    continue
                kind = x.get_type()
                if hasattr(x, "time_boot_ms"):
                    self.boot_ms = max(self.boot_ms, int(x.time_boot_ms))
                self.last[kind] = x
                if kind == "STATUSTEXT":
                    self.texts.append((self.t, x.text))
                elif kind == "HEARTBEAT" and x.get_srcComponent() == 1:
                    if not self.modes or self.modes[-1][1] != x.custom_mode:
                        self.modes.append((self.t, int(x.custom_mode)))
                elif kind == "COMMAND_ACK":
                    self.acks.append(x)
            if time.monotonic() >= end:
                return
            time.sleep(0.005)

    def wait(self, vehicle_s: float, each=None) -> None:
        t_end = self.t + vehicle_s
        while self.t < t_end:
            if each is not None:
                each()
            self.pump(0.05)

    def command(self, cmd: int, *p: float) -> int:
        p = list(p) + [0.0] * (7 - len(p))
        self.acks.clear()
        self.send(m.MAVLink_command_long_message(1, 1, cmd, 0, *p))
        t0 = time.monotonic()
        while time.monotonic() - t0 < 3.0:
            self.pump(0.02)
            for a in self.acks:
                if a.command == cmd:
                    return int(a.result)
        return -1

    def param(self, name: str, value: float) -> None:
        self.send(m.MAVLink_param_set_message(1, 1, name.encode(), float(value), m.MAV_PARAM_TYPE_REAL32))
        self.pump(0.1)

    def velocity(self, vn: float, ve: float, vd: float) -> None:
        self.send(m.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 3527, 0, 0, 0, vn, ve, vd,
                                                                   0, 0, 0, 0, 0))


def take_off(link: Link, alt_m: float = 10.0) -> float:
    """Streams, GUIDED (after the mode switch has been read), arm (retrying until the EKF lets it),
    NAV_TAKEOFF; returns the vehicle time of arming."""
    for msg_id, hz in ((147, 4), (1, 4), (33, 10), (32, 10)):
        link.command(511, msg_id, 1e6 / hz)
    t0 = time.monotonic()
    while True:
        link.command(176, 1, 4)
        link.wait(1.0)
        if link.command(400, 1) == 0:
            break
        if time.monotonic() - t0 > 240:
            raise RuntimeError("could not arm")
        link.wait(2.0)
    armed_t = link.t
    for msg_id, hz in ((147, 4), (1, 4), (33, 10), (32, 10)):   # again: SITL drops what came while it booted
        link.command(511, msg_id, 1e6 / hz)
    link.command(176, 1, 4)
    assert link.command(22, 0, 0, 0, 0, 0, 0, alt_m) == 0, "takeoff refused"
    while link.last.get("GLOBAL_POSITION_INT") is None or link.last["GLOBAL_POSITION_INT"].relative_alt < 950 * alt_m:
        link.pump(0.05)
    link.wait(3.0)
    return armed_t


def phase(link: Link, name: str, seconds: float, v: tuple[float, float, float], rows: dict) -> None:
    """Hold a velocity setpoint (10 Hz) for ``seconds``; mean current and ground speed of the second half."""
    amps, speeds = [], []
    half = link.t + seconds / 2
    t_end = link.t + seconds
    while link.t < t_end:
        link.velocity(*v)
        link.pump(0.1 / 5)
        if link.t >= half:
            b, g = link.last.get("BATTERY_STATUS"), link.last.get("GLOBAL_POSITION_INT")
            if b is not None:
                amps.append(b.current_battery / 100.0)
            if g is not None:
                speeds.append((g.vx ** 2 + g.vy ** 2) ** 0.5 / 100.0)
    rows[name] = (sum(amps) / max(len(amps), 1), sum(speeds) / max(len(speeds), 1))


def fly_energy(link: Link) -> dict:
    rows: dict = {}
    take_off(link)
    b = link.last.get("BATTERY_STATUS")
    rows["voltage at takeoff (V)"] = (b.voltages[0] / 1000.0, float("nan"))
    phase(link, "hover", 16, (0, 0, 0), rows)
    phase(link, "cruise 5 m/s", 20, (5, 0, 0), rows)
    phase(link, "cruise 10 m/s", 24, (10, 0, 0), rows)
    phase(link, "stop", 10, (0, 0, 0), rows)
    phase(link, "climb 2.5 m/s", 6, (0, 0, -2.5), rows)
    phase(link, "hover again", 10, (0, 0, 0), rows)
    link.param("SIM_WIND_T", 1)
    link.param("SIM_WIND_DIR", 0)
    link.param("SIM_WIND_SPD", 8)
    phase(link, "wind 8: hover", 16, (0, 0, 0), rows)
    # SIM_WIND_DIR 0: from the north, so north is into it
    phase(link, "wind 8: 5 m/s into it", 20, (5, 0, 0), rows)
    phase(link, "wind 8: 5 m/s with it", 20, (-5, 0, 0), rows)
    phase(link, "wind 8: 10 m/s with it", 16, (-10, 0, 0), rows)
    b = link.last.get("BATTERY_STATUS")
    rows["consumed at the end (mAh)"] = (float(b.current_consumed), float("nan"))
    return rows


def fly_failsafe(link: Link) -> dict:
    for name, value in (("BATT_CAPACITY", 600), ("BATT_LOW_MAH", 300), ("BATT_FS_LOW_ACT", 2),
                        ("BATT_CRT_MAH", 150), ("BATT_FS_CRT_ACT", 1)):
        link.param(name, value)
    armed_t = take_off(link)
    t_end = link.t + 120
    while link.t < t_end and not any("critical" in s for _, s in link.texts):
        link.pump(0.1)
    link.wait(5.0)
    out = {}
    for t, s in link.texts:
        if t >= armed_t and ("Battery" in s):
            out.setdefault(s.split(" used")[0] if "used" in s else s, t - armed_t)
    for t, mode in link.modes:
        if t >= armed_t:
            out.setdefault(f"mode {mode}", t - armed_t)
    return out


def start(kind: str, args, tmp: Path, failsafe: bool) -> subprocess.Popen:
    if kind == "mock":
        cmd = [sys.executable, "-m", "mock_autopilot", "--base-port", str(PORT), "--speedup", str(args.speedup)]
        return subprocess.Popen(cmd, cwd=Path(__file__).resolve().parents[1], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    cmd = [args.binary, "--model", "quad", "--speedup", str(args.speedup), "--defaults", args.defaults,
           "-I", "0", "--base-port", str(PORT), "--sysid", "1", "--home", HOME, "-w"]
    return subprocess.Popen(cmd, cwd=tmp, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def run(kind: str, args, what: str) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        proc = start(kind, args, Path(tmp), what == "failsafe")
        try:
            link = Link(PORT)
            return fly_energy(link) if what == "energy" else fly_failsafe(link)
        finally:
            proc.terminate()       # SITL exits 0 on SIGTERM
            proc.wait(timeout=20)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--binary", default=os.environ.get("SURVNET_ARDUPILOT_BIN", "/opt/ardupilot/arducopter"))
    ap.add_argument("--defaults", default="/opt/ardupilot/copter.parm")
    ap.add_argument("--speedup", type=float, default=5.0)
    ap.add_argument("--only", choices=("mock", "ardupilot"), default=None)
    args = ap.parse_args()
    kinds = [args.only] if args.only else ["mock", "ardupilot"]
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    results = {k: (run(k, args, "energy"), run(k, args, "failsafe")) for k in kinds}
    print(f"load average after: {os.getloadavg()[0]:.2f}\n")
    print("| phase | " + " | ".join(f"{k} A | {k} ground m/s" for k in kinds) + " |")
    print("|---|" + "---|---|" * len(kinds))
    for name in results[kinds[0]][0]:
        cells = []
        for k in kinds:
            a, s = results[k][0].get(name, (float("nan"), float("nan")))
            cells += [f"{a:.2f}", f"{s:.2f}"]
        print(f"| {name} | " + " | ".join(cells) + " |")
    print("\n| failsafe event (s after arming) | " + " | ".join(kinds) + " |")
    print("|---|" + "---|" * len(kinds))
    names = list(dict.fromkeys(n for k in kinds for n in results[k][1]))
    for name in names:
        print(f"| {name} | " + " | ".join(f"{results[k][1].get(name, float('nan')):.1f}" for k in kinds) + " |")


if __name__ == "__main__":
    main()
