"""Runs against real ArduCopter SITL (``arducopter``), started cold by the tests. Skips without a binary.

    SURVNET_ARDUPILOT_BIN=/path/to/arducopter [SURVNET_ARDUPILOT_DEFAULTS=/path/copter.parm] \\
        .venv/bin/python -m pytest -m ardupilot tests/sitl/test_ardupilot.py

``SURVNET_ARDUPILOT_DEFAULTS`` defaults to ArduPilot's ``copter.parm`` when one is found (the
project's shared folder beside the checkout, or beside the binary), else survnet's own minimal
defaults (bridge/sitl/ardupilot_defaults.parm). The SITLs run at
``--speedup 10`` (4 instances keep up to about 25x on 2 cores).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.cli import main
from bridge.config import scenario_from_dict
from bridge.run.geometry import autopilot_homes, initial_uav_positions
from bridge.run.loop import RunHooks
from bridge.sitl.ardupilot import _free_block, command_line, resolve_defaults
from bridge.sitl.engine import run_sitl
from bridge.sitl.mavlink.tlog import read_tlog

pytestmark = [pytest.mark.ardupilot, pytest.mark.e2e, pytest.mark.slow]
BIN = os.environ.get("SURVNET_ARDUPILOT_BIN", "")
ROOT = Path(__file__).resolve().parents[2]
SPEEDUP = 10.0
needs_bin = pytest.mark.skipif(not (BIN and os.access(BIN, os.X_OK)),
                               reason="SURVNET_ARDUPILOT_BIN not set to an arducopter SITL binary "
                                      "(an ArduCopter SITL built from ArduPilot's source; docs/SITL.md)")


def _defaults() -> str:
    if os.environ.get("SURVNET_ARDUPILOT_DEFAULTS"):
        return os.environ["SURVNET_ARDUPILOT_DEFAULTS"]
    shared = ROOT.parent / "shared" / "ardupilot" / "copter.parm"
    return str(shared if shared.is_file() else resolve_defaults(BIN))


def _scenario(n: int, steps: int, **sitl) -> dict:
    return {"seed": 3, "steps": steps, "engine": "sitl", "ground": {"n_agents": 40},
            "uav": {"n_uavs": n, "mobility": "multicopter"}, "planner": {"kind": "relay"},
            "output": {"plots": False},
            "sitl": {"speedup": SPEEDUP, **sitl}}


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def _modes_in_tlog(path: Path, sysid: int) -> list[int]:
    """custom_mode of every HEARTBEAT from the autopilot in a tlog (8-byte timestamp + frame records)."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    data = path.read_bytes()
    modes, i = [], 0
    while i + 8 < len(data):
        i += 8
        ln = data[i + 1] + 12 + (13 if data[i + 2] & 1 else 0) if data[i] == 0xFD else data[i + 1] + 8
        for m in parser.parse_buffer(data[i:i + ln]) or []:
            if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == sysid and m.type == mavlink.MAV_TYPE_QUADROTOR:
                modes.append(int(m.custom_mode))
        i += ln
    return modes



def _unexpected(events: list[str]) -> list[str]:
    """The events a clean run must not have: all but the start-up note that a SITL keeps below its
    --speedup on a loaded machine (a ceiling, not a promise: the mission is paced by the vehicles'
    clocks and only takes longer)."""
    slow = re.compile(r"^start-up: autopilot \d+ runs at [\d.]+x real time, below sitl\.speedup [\d.]+ ")
    return [e for e in events if not slow.match(e)]

@needs_bin
def test_four_cold_sitls_started_by_survnet_take_off_fly_and_land(tmp_path):
    out = tmp_path / "run"
    rc = main(["run", str(ROOT / "scenarios/paper_boids.yaml"), "--ardupilot", BIN, "--steps", "40",
               "--out", str(out), "--quiet", "--no-plots", "--set", f"sitl.speedup={SPEEDUP:g}",
               "--set", f"sitl.ardupilot.defaults={_defaults()}", "--set", "planner.kind=relay"])
    s = _summary(out)
    assert rc == 0 and not s["partial"], s["sitl"]
    assert s["sitl"]["uavs_alive_at_end"] == 4 and not _unexpected(s["sitl"]["events"]), s["sitl"]
    rows = (out / "metrics.csv").read_text().splitlines()
    assert len(rows) == 41
    start = initial_uav_positions(4, 300.0, 1000.0)
    uav_xy = np.load(out / "trajectories.npz")["uav_xy"]
    assert np.all(np.abs(uav_xy[0] - start) < 25.0)  # each SITL booted at its UAV's start corner
    for i in range(4):
        modes = _modes_in_tlog(out / "tlogs" / f"uav{i}.tlog", i + 1)
        # GUIDED held from the mission's start to LAND at the end (nothing else in between)
        after = modes[modes.index(4):]
        assert set(after) <= {4, 9} and after[-1] == 9, sorted(set(after))
        assert (out / "ardupilot" / f"uav{i}" / "arducopter.log").stat().st_size > 0
    # every instance was stopped
    time.sleep(0.5)
    assert not _running_sitls(out)


def _running_sitls(out: Path) -> list[int]:
    pids = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            text = cmdline.read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if "--home" in text and any(f"--base-port {p}" in text for p in _ports(out)):
            pids.append(int(cmdline.parent.name))
    return pids


def _ports(out: Path) -> list[int]:
    ports = []
    for cmd in (out / "ardupilot").glob("uav*/command.txt"):
        parts = cmd.read_text().split()
        ports.append(int(parts[parts.index("--base-port") + 1]))
    return ports


def _start_by_hand(tmp_path: Path, n: int) -> tuple[list[subprocess.Popen], list[int]]:
    """What a user does with --print-homes: each arducopter cold, in its own folder, on free ports."""
    homes = autopilot_homes(scenario_from_dict({"uav": {"n_uavs": n}}))
    procs, bases, taken = [], [], set()
    for i in range(n):
        base = _free_block(taken)
        wd = tmp_path / f"sitl{i}"
        wd.mkdir()
        cmd = command_line(BIN, i, i + 1, homes[i], SPEEDUP, Path(_defaults()), base)
        log = open(wd / "arducopter.log", "wb")
        procs.append(subprocess.Popen(cmd, cwd=wd, stdout=log, stderr=subprocess.STDOUT))
        bases.append(base)
    return procs, bases


def _stop(procs) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()


@needs_bin
def test_sitls_started_by_hand_on_free_ports_then_at_once_autopilot_urls(tmp_path):
    procs, bases = _start_by_hand(tmp_path, 4)
    try:
        urls = ",".join(f"tcp:127.0.0.1:{b}" for b in bases)
        sc = scenario_from_dict(_scenario(4, 30, autopilots=urls))
        r = run_sitl(sc, RunHooks(out_dir=tmp_path / "run"))
        assert r.steps_done == 30 and not r.partial, (r.extra, _logs(tmp_path))
        assert r.extra["uavs_alive_at_end"] == 4 and not _unexpected(r.extra["events"]), (r.extra, _logs(tmp_path))
    finally:
        _stop(procs)


def _logs(tmp_path: Path) -> dict[str, str]:
    """The tail of each hand-started arducopter's console, for a failure message."""
    return {p.parent.name: p.read_text(errors="replace")[-600:] for p in sorted(tmp_path.glob("sitl*/arducopter.log"))}


def _rc_override_when_guided(port: int, stop: threading.Event, seen: list) -> None:
    """A second GCS on SERIAL1: once the vehicle is in GUIDED, move the flight-mode channel (RC 5).

    RC_CHANNELS_OVERRIDE of channel 5 to 1165 (switch position 1) makes ArduCopter change mode as
    a pilot's switch would; the override times out after RC_OVERRIDE_TIME (3 s) and the channel
    returns to SITL's 1800 (position 6), a second switch change.
    """
    import socket

    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    enc = mavlink.MAVLink(None, srcSystem=254, srcComponent=190)
    deadline = time.monotonic() + 120
    while not stop.is_set() and time.monotonic() < deadline:
        try:
            sock = socket.create_connection(("127.0.0.1", port), timeout=1.0)
            break
        except OSError:
            time.sleep(0.2)
    else:
        return
    sock.settimeout(0.2)
    sent = False
    try:
        while not stop.is_set() and time.monotonic() < deadline:
            try:
                data = sock.recv(4096)
            except socket.timeout:
                continue
            for m in parser.parse_buffer(data) or []:
                if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 and m.type == mavlink.MAV_TYPE_QUADROTOR:
                    seen.append(int(m.custom_mode))
                    if int(m.custom_mode) == 4 and not sent:
                        ch = [65535] * 18
                        ch[4] = 1165
                        sock.sendall(enc.rc_channels_override_encode(1, 1, *ch).pack(enc))
                        sent = True
    finally:
        sock.close()


@needs_bin
def test_a_flight_mode_switch_moved_during_start_up_is_undone_and_the_mission_flies(tmp_path):
    procs, bases = _start_by_hand(tmp_path, 1)
    stop, seen = threading.Event(), []
    spy = threading.Thread(target=_rc_override_when_guided, args=(bases[0] + 2, stop, seen), daemon=True)
    spy.start()
    try:
        sc = scenario_from_dict(_scenario(1, 20, autopilots=f"tcp:127.0.0.1:{bases[0]}"))
        r = run_sitl(sc, RunHooks(out_dir=tmp_path / "run"))
    finally:
        stop.set()
        spy.join(timeout=5)
        _stop(procs)
    # the switch took the vehicle out of GUIDED at least once during start-up ...
    first_guided = seen.index(4)
    assert any(m != 4 for m in seen[first_guided:]), seen
    # ... and the run still flew its whole mission in GUIDED
    assert r.steps_done == 20 and not r.partial, r.extra
    assert not r.extra["uavs_released"] and not _unexpected(r.extra["events"]), r.extra


@needs_bin
def test_a_sitl_killed_mid_run_is_a_lost_uav_and_the_others_land(tmp_path):
    out = tmp_path / "run"
    killed = []

    def progress(n: int, state={"t": 0}) -> None:  # noqa: B006 - a counter across calls
        state["t"] += n
        if state["t"] == 10 and not killed:
            pid = [p for p in _running_sitls(out) if "--sysid 2 " in Path(f"/proc/{p}/cmdline").read_bytes()
                   .replace(b"\0", b" ").decode()]
            os.kill(pid[0], signal.SIGKILL)
            killed.append(pid[0])

    sc = scenario_from_dict(_scenario(2, 40, ardupilot={"binary": BIN, "defaults": _defaults()},
                                      telemetry_timeout_s=3.0))
    r = run_sitl(sc, RunHooks(out_dir=out, progress=progress))
    assert killed
    assert r.steps_done == 40 and not r.partial, r.extra
    assert r.extra["uavs_alive_at_end"] == 1
    lost = [e for e in r.extra["events"] if "UAV 1 lost" in e]
    assert lost, r.extra["events"]
    assert any("arducopter 1 exited" in e for e in r.extra["events"]), r.extra["events"]
    assert not any("landing UAV 0" in e for e in r.extra["events"]), r.extra["events"]
    assert r.extra["uav_steps_alive"][0] == 40 and r.extra["uav_steps_alive"][1] < 40


@needs_bin
def test_a_signed_run_against_ardupilot_signs_the_autopilot_links(tmp_path):
    from pymavlink import mavutil

    key = tmp_path / "survnet.key"
    assert main(["keys", "new", str(key)]) == 0
    out = tmp_path / "run"
    sc = scenario_from_dict(_scenario(1, 15, ardupilot={"binary": BIN, "defaults": _defaults()},
                                      signing={"key_file": str(key)}))
    r = run_sitl(sc, RunHooks(out_dir=out))
    assert r.steps_done == 15 and not r.partial and not _unexpected(r.extra["events"]), r.extra
    log = mavutil.mavlink_connection(str(out / "tlogs" / "uav0.tlog"), dialect="ardupilotmega")
    signed = []
    while (m := log.recv_match(type="HEARTBEAT")) is not None:
        if m.get_srcSystem() == 1 and m.type == mavutil.mavlink.MAV_TYPE_QUADROTOR:
            signed.append(bool(m.get_header().incompat_flags & mavutil.mavlink.MAVLINK_IFLAG_SIGNED))
    # ArduPilot took the key (SETUP_SIGNING on SERIAL0 at start-up) and signs from then on
    assert len(signed) > 10 and all(signed[-10:]), signed


@needs_bin
def test_with_arming_checks_off_survnet_arms_as_soon_as_arducopter_can(tmp_path):
    """ARMING_CHECK 0: ArduCopter never reports the pre-arm bit healthy (it is not enabled), so a
    start-up that waits for it would wait ``arm_timeout_s`` (90 s of vehicle time) before arming."""
    defaults = tmp_path / "no_checks.parm"
    defaults.write_text(Path(_defaults()).read_text() + "\nARMING_CHECK 0\n")
    sc = scenario_from_dict(_scenario(1, 5, ardupilot={"binary": BIN, "defaults": str(defaults)}))
    r = run_sitl(sc, RunHooks(out_dir=tmp_path / "run"))
    assert r.steps_done == 5 and not r.partial, r.extra
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    boot_ms, armed_at_ms, texts = 0, None, []
    for _, frame in read_tlog(tmp_path / "run" / "tlogs" / "uav0.tlog"):
        for m in mav.parse_buffer(frame) or []:
            if m.get_srcSystem() != 1:
                continue
            if m.get_type() == "SYSTEM_TIME":
                boot_ms = m.time_boot_ms
            elif m.get_type() == "STATUSTEXT":
                texts.append(m.text)
            elif m.get_type() == "HEARTBEAT" and m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED and armed_at_ms is None:
                armed_at_ms = boot_ms
    assert "Warning: Arming Checks Disabled" in texts  # the build honoured the setting
    assert armed_at_ms is not None and armed_at_ms < 60_000, armed_at_ms  # GUIDED arms at ~42 s
