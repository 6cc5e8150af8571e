"""Benchmark: one pymavlink probe flown against real PX4 SITL (SIH quad) and the PX4-profile mock.

The same script, step by step, against both: identity (HEARTBEAT, AUTOPILOT_VERSION), the stream
set PX4 sends unasked, OFFBOARD while disarmed and arming refused there, the health gate (ARM
every second until accepted), takeoff (default altitude), OFFBOARD refused in the air without
setpoints and accepted after 1.5 s of them, a 0 -> 5 m/s and a 3 m/s velocity step, the offboard
loss when the setpoints stop (mode, descent, landing, disarm), a takeoff to 5 m and NAV_LAND, and
malformed input. Times are vehicle seconds (time_boot_ms). Prints the figures side by side as a
Markdown table (and JSON with ``--json``). It builds nothing: it runs the binary named by
``SURVNET_PX4_BIN`` (the ``px4`` of a PX4 build with its ``etc/`` beside ``bin/``) in a temporary
folder, and stops it with SIGINT to its process group, also on errors and Ctrl-C.

    SURVNET_PX4_BIN=/opt/px4/bin/px4 .venv/bin/python benchmarks/mock_vs_px4.py [--instance 5]
        [--speed 1] [--only px4|mock] [--json FILE]

Not a test: PX4 runs in real time on a shared machine, so its figures carry scheduling noise.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as m

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

VEL_MASK = 3527       # velocity only (what MAVSDK and survnet send)
OFFBOARD, AUTO, LOITER, TAKEOFF = 6, 4, 3, 2


def main_sub(custom: int) -> tuple[int, int]:
    return (custom >> 16) & 0xFF, (custom >> 24) & 0xFF


class Probe:
    """A GCS on one UDP socket (bound where PX4 sends: 14540+N), on the vehicle's clock."""

    def __init__(self, listen_port: int, speed: float, log) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", listen_port))
        self.sock.setblocking(False)
        self.peer: tuple[str, int] | None = None
        self.mav = m.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = m.MAVLink(None)
        self.parser.robust_parsing = True
        self.speed = speed
        self.log = log
        self.vt = 0.0                 # vehicle time, s (latest time_boot_ms / time_usec seen)
        self.sysid = 1
        self.last: dict[str, object] = {}
        self.counts: Counter = Counter()
        self.texts: list[tuple[float, str]] = []
        self.hb: list[tuple[float, int, int, int]] = []   # (vt, custom_mode, base_mode, system_status)
        self.acks: list = []
        self.stream: tuple[float, float, float] | None = None
        self._next_hb = self._next_sp = self._next_trace = 0.0
        #: (vt, x, y, z, vx, vy, vz, GLOBAL_POSITION_INT relative_alt, main mode) at 10 Hz
        self.trace: list[tuple] = []
        self.sys_status: list[tuple] = []         # (vt, present, health) at each change
        self.first_seen: dict[str, float] = {}
        self.gps_fix: list[tuple] = []
        self.ekf: list[tuple] = []
        self.landed_states: list[tuple] = []

    # ---- wire ----
    def send(self, msg) -> None:
        if self.peer is not None:
            self.sock.sendto(msg.pack(self.mav), self.peer)

    def _read(self, timeout: float) -> None:
        r, _, _ = select.select([self.sock], [], [], timeout)
        while r:
            try:
                data, addr = self.sock.recvfrom(65536)
            except BlockingIOError:
                break
            self.peer = self.peer or addr
            for x in self.parser.parse_buffer(data) or []:
                if isinstance(x, m.MAVLink_bad_data):
                    continue
                t = x.get_type()
                self.counts[t] += 1
                self.last[t] = x
                if hasattr(x, "time_boot_ms") and t in ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"):
                    self.vt = max(self.vt, x.time_boot_ms / 1000.0)
                if t == "LOCAL_POSITION_NED" and self.vt >= self._next_trace:
                    g = self.last.get("GLOBAL_POSITION_INT")
                    self.trace.append((round(self.vt, 2), round(x.x, 3), round(x.y, 3), round(x.z, 3),
                                       round(x.vx, 3), round(x.vy, 3), round(x.vz, 3),
                                       None if g is None else g.relative_alt / 1000.0, self.mode()[0]))
                    self._next_trace = self.vt + 0.1
                if t == "SYS_STATUS":
                    bits = (x.onboard_control_sensors_present, x.onboard_control_sensors_health)
                    if not self.sys_status or self.sys_status[-1][1:] != bits:
                        self.sys_status.append((round(self.vt, 1), *bits))
                if t in ("HOME_POSITION", "GLOBAL_POSITION_INT", "GPS_GLOBAL_ORIGIN", "ATTITUDE") \
                        and t not in self.first_seen:
                    self.first_seen[t] = round(self.vt, 1)
                if t == "EXTENDED_SYS_STATE" and (not self.landed_states
                                                  or self.landed_states[-1][1] != x.landed_state):
                    self.landed_states.append((round(self.vt, 2), x.landed_state))
                if t == "GPS_RAW_INT" and (not self.gps_fix or self.gps_fix[-1][1] != x.fix_type):
                    self.gps_fix.append((round(self.vt, 1), x.fix_type))
                if t == "ESTIMATOR_STATUS" and (not self.ekf or self.ekf[-1][1] != x.flags):
                    self.ekf.append((round(self.vt, 1), x.flags))
                if t == "HEARTBEAT" and x.autopilot != m.MAV_AUTOPILOT_INVALID:
                    self.sysid = x.get_srcSystem()
                    self.hb.append((self.vt, x.custom_mode, x.base_mode, x.system_status))
                elif t == "STATUSTEXT":
                    self.texts.append((self.vt, x.text))
                elif t == "COMMAND_ACK":
                    self.acks.append(x)
            r, _, _ = select.select([self.sock], [], [], 0.0)

    def wait(self, vseconds: float) -> None:
        """Run for ``vseconds`` of vehicle time: GCS heartbeats 1 Hz, the setpoint stream 10 Hz."""
        end = self.vt + vseconds
        wall_end = time.monotonic() + vseconds / self.speed + 5.0
        while self.vt < end and time.monotonic() < wall_end:
            if self.vt >= self._next_hb:
                self.send(m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
                self._next_hb = self.vt + 1.0
            if self.stream is not None and self.vt >= self._next_sp:
                self.setpoint(*self.stream)
                self._next_sp = self.vt + 0.1
            self._read(0.01 / self.speed)

    def connect(self, timeout_s: float = 60.0) -> None:
        end = time.monotonic() + timeout_s
        while "HEARTBEAT" not in self.last and time.monotonic() < end:
            self._read(0.1)
        if "HEARTBEAT" not in self.last:
            raise RuntimeError("no HEARTBEAT")
        self.send(m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
        self.wait(0.3)

    def command(self, cmd: int, *params: float, target: int | None = None, wait_s: float = 1.0):
        p = list(params) + [0.0] * (7 - len(params))
        n = len(self.acks)
        self.send(m.MAVLink_command_long_message(self.sysid if target is None else target, 1, cmd, 0, *p))
        end = self.vt + wait_s
        while self.vt < end:
            self.wait(0.02)
            got = [a for a in self.acks[n:] if a.command == cmd]
            if got:
                return got[0].result
        return None

    def setpoint(self, vn: float, ve: float, vd: float) -> None:
        self.send(m.MAVLink_set_position_target_local_ned_message(
            0, self.sysid, 1, m.MAV_FRAME_LOCAL_NED, VEL_MASK, 0, 0, 0, vn, ve, vd, 0, 0, 0, 0, 0))

    def mode(self) -> tuple[int, int]:
        return main_sub(self.hb[-1][1]) if self.hb else (0, 0)

    def hb_now(self, vseconds: float = 1.2) -> tuple[int, int, int]:
        """The HEARTBEAT after ``vseconds`` (a mode change shows in the next one)."""
        self.wait(vseconds)
        return self.hb[-1][1], self.hb[-1][2], self.hb[-1][3]

    def alt(self) -> float:
        lp = self.last.get("LOCAL_POSITION_NED")
        return float("nan") if lp is None else -lp.z

    def armed(self) -> bool:
        return bool(self.hb and self.hb[-1][2] & 128)

    def until(self, pred, vseconds: float, dt: float = 0.05) -> float | None:
        """Vehicle time when ``pred()`` first holds within ``vseconds``, else None."""
        end = self.vt + vseconds
        while self.vt < end:
            if pred():
                return self.vt
            self.wait(dt)
        return None


def stream_rates(pr: Probe) -> str:
    """Every message type's rate (Hz) over the next 3 vehicle seconds, answers and texts left out."""
    pr.counts.clear()
    t0 = pr.vt
    pr.wait(3.0)
    span = max(pr.vt - t0, 1e-3)
    return ", ".join(f"{k} {v / span:.0f}" for k, v in sorted(pr.counts.items()) if k not in ("COMMAND_ACK", "STATUSTEXT"))


def sys_status(pr: Probe) -> str:
    """The latest SYS_STATUS's sensors present and healthy, in hex ("-" before the first)."""
    st = pr.last.get("SYS_STATUS")
    return f"{hex(st.onboard_control_sensors_present)}, {hex(st.onboard_control_sensors_health)}" if st else "-"


def descend_and_land(pr: Probe) -> tuple[float, float | None, float | None]:
    """A descent's rate over the next 2 vehicle seconds (m/s), then the vehicle times (s) of
    landed (EXTENDED_SYS_STATE ON_GROUND) and of disarmed, each awaited 40 s at most (else None)."""
    a1, t1 = pr.alt(), pr.vt
    pr.wait(2.0)
    rate = round((a1 - pr.alt()) / max(pr.vt - t1, 1e-3), 2)
    landed = pr.until(lambda: getattr(pr.last.get("EXTENDED_SYS_STATE"), "landed_state", 0) == 1, 40.0)
    return rate, landed, pr.until(lambda: not pr.armed(), 40.0)


def fly(pr: Probe) -> dict[str, object]:
    """The probe's script; returns its figures."""
    R: dict[str, object] = {}
    pr.connect()
    cm, bm, ss = pr.hb[-1][1:]
    hb = pr.last["HEARTBEAT"]
    R["heartbeat (autopilot, type)"] = f"{hb.autopilot}, {hb.type}"
    R["first heartbeat (main.sub, base_mode, status)"] = f"{main_sub(cm)[0]}.{main_sub(cm)[1]}, {bm}, {ss}"
    R["first data at vehicle s"] = round(pr.vt, 1)
    res = pr.command(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    av = pr.last.get("AUTOPILOT_VERSION")
    R["AUTOPILOT_VERSION (ack, caps, sw)"] = f"{res}, {getattr(av, 'capabilities', '-')}, " \
                                             f"{hex(getattr(av, 'flight_sw_version', 0))}"
    R["unasked streams (Hz)"] = stream_rates(pr)
    # OFFBOARD while disarmed, then ARM there
    R["OFFBOARD disarmed: ack, HB main"] = f"{pr.command(m.MAV_CMD_DO_SET_MODE, 1, OFFBOARD)}, " \
                                           f"{main_sub(pr.hb_now()[0])[0]}"
    R["ARM in OFFBOARD w/o setpoints (early)"] = pr.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    R["AUTO.LOITER disarmed: ack"] = pr.command(m.MAV_CMD_DO_SET_MODE, 1, AUTO, LOITER)
    R["SYS_STATUS early (present, health)"] = sys_status(pr)
    refusals = Counter()
    t_arm = None
    while pr.vt < 90:
        r = pr.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if r == 0:
            t_arm = pr.vt
            break
        refusals[r] += 1
        pr.wait(1.0)
    R["arm refusals (result: count)"] = dict(refusals)
    R["first ARM accepted at vehicle s"] = None if t_arm is None else round(t_arm, 1)
    R["status before / after arm"] = f"{ss}, {pr.hb_now(1.1)[2]}"
    R["SYS_STATUS armed (present, health)"] = sys_status(pr)
    R["DISARM on ground"] = pr.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    pr.command(m.MAV_CMD_DO_SET_MODE, 1, OFFBOARD)
    pr.wait(0.5)
    R["ARM in OFFBOARD w/o setpoints (after gate)"] = pr.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    pr.command(m.MAV_CMD_DO_SET_MODE, 1, AUTO, LOITER)
    pr.wait(0.5)
    R["ARM in AUTO.LOITER"] = pr.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    z_rest = -pr.alt()
    t_cmd = pr.vt
    R["NAV_TAKEOFF (NaN alt) ack"] = pr.command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    t_loiter = pr.until(lambda: pr.mode() == (AUTO, LOITER) and pr.alt() > 0.5, 30.0)
    t_climb = pr.until(lambda: pr.alt() >= 0.95 * 2.5, 30.0)
    pr.wait(4.0)
    R["takeoff: to AUTO.LOITER / to 95% of 2.5 m (s)"] = \
        f"{(t_loiter or math.nan) - t_cmd:.1f} / {(t_climb or math.nan) - t_cmd:.1f}"
    R["takeoff: altitude 4 s later (m above rest; GLOBAL relative)"] = \
        f"{pr.alt() + z_rest:.2f}; {pr.last['GLOBAL_POSITION_INT'].relative_alt / 1000.0:.2f}"
    R["streams in the air (Hz)"] = stream_rates(pr)
    R["OFFBOARD in air w/o setpoints: ack, main.sub"] = f"{pr.command(m.MAV_CMD_DO_SET_MODE, 1, OFFBOARD)}, " \
                                                        "%d.%d" % main_sub(pr.hb_now()[0])
    pr.stream = (0.0, 0.0, 0.0)
    pr.wait(1.5)
    R["OFFBOARD after 1.5 s of setpoints: ack, main"] = f"{pr.command(m.MAV_CMD_DO_SET_MODE, 1, OFFBOARD)}, " \
                                                        f"{main_sub(pr.hb_now()[0])[0]}"
    pr.wait(1.0)
    pr.stream = (0.0, 0.0, -1.5)           # climb to ~10 m for the steps (altitude drifts in them)
    pr.wait(5.0)
    pr.stream = (0.0, 0.0, 0.0)
    pr.wait(3.0)
    R["offboard climb 1.5 m/s for 5 s: altitude (m)"] = round(pr.alt(), 2)
    R.update(step(pr, 5.0, 15.0, "0 -> 5 m/s"))
    pr.stream = (0.0, 0.0, 0.0)
    pr.wait(5.0)
    R.update(step(pr, 3.0, 15.0, "0 -> 3 m/s"))
    pr.stream = (0.0, 0.0, 0.0)
    pr.wait(5.0)
    # offboard loss
    alt0, t_last = pr.alt(), pr.vt
    pr.stream = None
    trace, t_exit = [], None
    while pr.vt < t_last + 15.0 and (t_exit is None or pr.vt < t_exit + 1.5):
        pr.wait(0.02)
        trace.append((pr.vt, getattr(pr.last.get("LOCAL_POSITION_NED"), "vz", 0.0)))
        if t_exit is None and pr.mode()[0] != OFFBOARD:
            t_exit = pr.vt
    seen_in = max((t for t, cm, _, _ in pr.hb if main_sub(cm)[0] == OFFBOARD), default=math.nan)
    # HEARTBEAT is 1 Hz on both: the exit lies between the last one in OFFBOARD and the first out
    R["loss: left OFFBOARD after last setpoint (s, between HBs)"] = \
        "-" if t_exit is None else f"{seen_in - t_last:.2f} .. {t_exit - t_last:.2f}"
    sink = next((t for t, vz in trace if vz > 0.2), None)
    R["loss: descent starts after last setpoint (s)"] = None if sink is None else round(sink - t_last, 2)
    pr.wait(1.2)
    R["loss: then main.sub, status"] = "%d.%d, %d" % (*pr.mode(), pr.hb[-1][3])
    R["loss: descent rate (m/s)"], landed, disarmed = descend_and_land(pr)
    R["loss: landed / disarmed after last setpoint (s)"] = \
        f"{(landed or math.nan) - t_last:.1f} / {(disarmed or math.nan) - t_last:.1f} (from {alt0:.1f} m)"
    R["loss: after disarm main.sub"] = "%d.%d" % main_sub(pr.hb_now()[0])
    # takeoff to 5 m, NAV_LAND
    pr.command(m.MAV_CMD_DO_SET_MODE, 1, AUTO, LOITER)
    pr.wait(0.5)
    pr.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    home = pr.last.get("HOME_POSITION")
    amsl = (home.altitude / 1000.0 if home else float("nan")) + 5.0
    gp = pr.last["GLOBAL_POSITION_INT"]
    R["before 2nd takeoff: home AMSL, GLOBAL alt AMSL, relative, LOCAL z"] = \
        f"{amsl - 5.0:.2f}, {gp.alt / 1000.0:.2f}, {gp.relative_alt / 1000.0:.2f}, {-pr.alt():.2f}"
    z_rest = -pr.alt()
    t_cmd = pr.vt
    R["NAV_TAKEOFF 5 m ack"] = pr.command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, amsl)
    t5 = pr.until(lambda: pr.alt() >= 0.95 * 5.0, 40.0)
    R["takeoff 5 m: to 95% (s)"] = None if t5 is None else round(t5 - t_cmd, 1)
    pr.wait(5.0)
    R["takeoff 5 m: altitude (m above rest; GLOBAL relative)"] = \
        f"{pr.alt() + z_rest:.2f}; {pr.last['GLOBAL_POSITION_INT'].relative_alt / 1000.0:.2f}"
    t_land = pr.vt
    R["NAV_LAND ack"] = pr.command(m.MAV_CMD_NAV_LAND)
    R["land: descent rate (m/s)"], landed, disarmed = descend_and_land(pr)
    R["land: landed / disarmed after NAV_LAND (s)"] = \
        f"{(landed or math.nan) - t_land:.1f} / {(disarmed or math.nan) - t_land:.1f}"
    R["land: after disarm main.sub"] = "%d.%d" % main_sub(pr.hb_now()[0])
    # malformed and odd input
    R["DO_SET_MODE param1 NaN"] = pr.command(m.MAV_CMD_DO_SET_MODE, math.nan, OFFBOARD)
    R["DO_SET_MODE AUTO sub 99"] = pr.command(m.MAV_CMD_DO_SET_MODE, 1, AUTO, 99)
    R["ARM param1 NaN"] = pr.command(m.MAV_CMD_COMPONENT_ARM_DISARM, math.nan)
    R["unknown command 31999"] = pr.command(31999)
    R["SET_MESSAGE_INTERVAL HEARTBEAT"] = pr.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 1e6)
    R["SET_MESSAGE_INTERVAL id 9999"] = pr.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1e6)
    R["command to target_system 0"] = pr.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0, target=0)
    n = len(pr.texts)
    pr.send(m.MAVLink_set_position_target_local_ned_message(0, pr.sysid, 1, 1, VEL_MASK, 0, 0, 0,
                                                            math.nan, math.nan, math.nan, 0, 0, 0, 0, 0))
    pr.wait(0.5)
    R["NaN setpoint: STATUSTEXT"] = "; ".join(t for _, t in pr.texts[n:]) or "-"
    R["still answering (HEARTBEAT)"] = pr.hb_now(1.5) is not None
    R["STATUSTEXTs seen"] = len(pr.texts)
    R["boot: first ATTITUDE / GLOBAL_POSITION_INT / HOME / ORIGIN (s)"] = \
        " / ".join(str(pr.first_seen.get(k, "-")) for k in ("ATTITUDE", "GLOBAL_POSITION_INT", "HOME_POSITION",
                                                             "GPS_GLOBAL_ORIGIN"))
    R["boot: GPS fix_type changes (s, fix)"] = str(pr.gps_fix[:6])
    R["boot: ESTIMATOR_STATUS flags changes (s, flags)"] = str([(t, hex(f)) for t, f in pr.ekf[:6]])
    R["boot: SYS_STATUS changes (s, present, health)"] = str([(t, hex(a), hex(b)) for t, a, b in pr.sys_status[:8]])
    R["_trace"] = pr.trace
    R["_texts"] = pr.texts
    R["_heartbeats"] = [(round(t, 2), "%d.%d" % main_sub(cm), bm, ss) for t, cm, bm, ss in pr.hb]
    R["_extended_sys_state"] = pr.landed_states
    return R


def step(pr: Probe, v: float, seconds: float, name: str) -> dict[str, object]:
    """A north velocity step from the current stream: t63 (of the command), settled speed (last
    2 s), altitude change; times from the first new setpoint."""
    z0, t0 = pr.alt(), pr.vt
    pr.stream = (v, 0.0, 0.0)
    trace = []
    end = pr.vt + seconds
    while pr.vt < end:
        pr.wait(0.05)
        lp = pr.last["LOCAL_POSITION_NED"]
        trace.append((pr.vt - t0, lp.vx, -lp.z))
    t63 = next((t for t, vx, _ in trace if vx >= 0.632 * v), math.nan)
    t90 = next((t for t, vx, _ in trace if vx >= 0.9 * v), math.nan)

    def at(ts: float) -> str:
        vals = [vx for t, vx, _ in trace if ts - 0.5 <= t <= ts + 0.5]
        return f"{sum(vals) / len(vals):.2f}" if vals else "-"
    drift = max((abs(a - z0) for _, _, a in trace), default=math.nan)
    return {f"{name}: t63 / t90 (s)": f"{t63:.2f} / {t90:.2f}",
            f"{name}: speed at 3, 6, 10, {seconds - 0.5:g} s (m/s)": ", ".join(at(x) for x in (3, 6, 10, seconds - 0.5)),
            f"{name}: max altitude change (m)": round(drift, 2), f"_{name} t0": round(t0, 2)}


def run_px4(binary: str, instance: int, speed: float, log, script=None) -> dict[str, object]:
    """``script(probe)`` (default :func:`fly`) against PX4 SITL started in a temporary folder."""
    etc = Path(binary).resolve().parent.parent / "etc"
    work = tempfile.mkdtemp(prefix="px4-probe-")
    env = dict(os.environ, PX4_SYS_AUTOSTART="10040", PX4_SIM_MODEL="sihsim_quadx")
    if speed != 1.0:
        env["PX4_SIM_SPEED_FACTOR"] = f"{speed:g}"
    pr = Probe(14540 + instance, speed, log)
    with open(Path(work) / "px4.out", "w") as out:
        proc = subprocess.Popen([binary, "-i", str(instance), "-d", str(etc)], cwd=work, env=env, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True)
    try:
        return (script or fly)(pr)
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        pr.sock.close()
        log(f"px4 output kept in {work}/px4.out")


def run_mock(instance: int, speed: float, log, script=None) -> dict[str, object]:
    """``script(probe)`` (default :func:`fly`) against the PX4-profile mock in real time."""
    from mock_autopilot import MockFleet
    from mock_autopilot.px4.link import Px4Ports
    overrides = {"MAV_SYS_ID": instance + 1}
    if speed != 1.0:
        overrides["COM_OF_LOSS_T"] = 0.5 * speed   # what PX4's rcS sets with PX4_SIM_SPEED_FACTOR
    fleet = MockFleet(1, firmware="px4", speedup=speed, param_overrides=overrides,
                      px4_ports=Px4Ports(14580 + instance, 14540 + instance, 0, None, gcs=False))
    pr = Probe(14540 + instance, speed, log)
    fleet.start()
    try:
        return (script or fly)(pr)
    finally:
        fleet.close()
        pr.sock.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instance", type=int, default=5, help="PX4 instance N: ports 14540+N, 14580+N, 18570+N")
    ap.add_argument("--speed", type=float, default=1.0, help="PX4_SIM_SPEED_FACTOR and the mock's speed-up")
    ap.add_argument("--only", choices=("px4", "mock"))
    ap.add_argument("--json", help="also write the figures here")
    args = ap.parse_args()
    binary = os.environ.get("SURVNET_PX4_BIN", "")
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; cpus={os.cpu_count()}",
          file=sys.stderr)
    results: dict[str, dict] = {}
    if args.only != "mock":
        if not (binary and os.access(binary, os.X_OK)):
            print("error: set SURVNET_PX4_BIN to a PX4 SITL binary (or --only mock)", file=sys.stderr)
            return 2
        results["PX4 v1.15.2 SIH"] = run_px4(binary, args.instance, args.speed, log)
    if args.only != "px4":
        results["mock (px4 profile)"] = run_mock(args.instance, args.speed, log)
    names = list(results)
    keys = [k for k in dict.fromkeys(k for r in results.values() for k in r) if not k.startswith("_")]
    print("| probe | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for k in keys:
        print(f"| {k} | " + " | ".join(str(results[n].get(k, "-")) for n in names) + " |")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
