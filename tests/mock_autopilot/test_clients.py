"""Third-party ground station against the mock: MAVProxy (from PyPI) as a subprocess."""

from __future__ import annotations

import importlib.util
import math
import os
import subprocess
import sys
import threading

import numpy as np
import pytest

from mock_autopilot import CopterMode, MockFleet
from mock_autopilot.codec import ned_to_latlon_e7
from tests.conftest import wait_for

pytestmark = [pytest.mark.clients, pytest.mark.e2e]

needs_mavproxy = pytest.mark.skipif(importlib.util.find_spec("MAVProxy") is None,
                                    reason="MAVProxy not importable")


class _MavProxy:
    """MAVProxy from PyPI as a subprocess on ``port``, its console collected line by line."""

    def __init__(self, tmp_path, port: int, modules: str) -> None:
        env = dict(os.environ, HOME=str(tmp_path))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=tcp:127.0.0.1:{port}",
             # --no-state: no tlog, hence no tlog-writer thread (1.8.74's can raise on a closed
             # file at exit, a MAVProxy shutdown race that has nothing to do with the vehicle).
             "--nowait", f"--state-basedir={tmp_path}", "--no-state", f"--default-modules={modules}"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env,
            cwd=str(tmp_path), text=True)
        self.lines: list[str] = []
        self.reader = threading.Thread(target=lambda: self.lines.extend(iter(self.proc.stdout.readline, "")),
                                       daemon=True)
        self.reader.start()

    def printed(self, text: str) -> bool:
        return any(text in line for line in list(self.lines))

    def send(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def stop(self) -> str:
        """End MAVProxy (EOF: `exit` needs requireexit); everything it printed."""
        try:
            self.send("exit")
            self.proc.stdin.close()
            self.proc.wait(timeout=10)
        except Exception:
            self.proc.kill()
            self.proc.wait()
        self.reader.join(timeout=5)
        return "".join(self.lines)


@needs_mavproxy
def test_mavproxy_guided_flight(tmp_path):
    fleet = MockFleet(1, base_port=0, speedup=4.0)
    fleet.start()
    v = fleet.vehicles[0]

    def pos():
        return fleet.state.position_ned_m[0]

    mp = _MavProxy(tmp_path, fleet.endpoints()[0]["serial0_port"], "cmdlong,mode,arm,param,message")
    printed, send = mp.printed, mp.send

    try:
        assert wait_for(lambda: v.ekf_ok and v.gcs_last_seen_us is not None, 20)
        # As a user would: parameters first (MAVProxy's arm module reads ARMING_CHECK when
        # the vehicle arms and says "Arming checks disabled" if it has no value yet).
        assert wait_for(lambda: printed("Received") and printed("parameters"), 30)
        send("mode guided")
        assert wait_for(lambda: v.mode == CopterMode.GUIDED, 10)
        send("arm throttle")
        assert wait_for(lambda: v.armed, 10)
        send("takeoff 10")
        assert wait_for(lambda: pos()[2] < -9.7, 15)
        # Velocity setpoint (the GUIDED main path, mask 3527), via MAVProxy's message module.
        send("message SET_POSITION_TARGET_LOCAL_NED 0 1 1 1 3527 0 0 0 2 0 0 0 0 0 0 0")
        assert wait_for(lambda: fleet.state.velocity_ned_m_s[0, 0] > 1.8, 10)
        assert wait_for(lambda: abs(fleet.state.velocity_ned_m_s[0, 0]) < 0.05, 15)  # timeout
        assert pos()[0] > 4.0
        # MAVProxy's own "velocity" command: BODY_NED, mask 4039 (velocity, accel ignored,
        # force bit set), which ArduCopter 4.7 flies (force_set only matters with accel used).
        yaw = float(fleet.state.yaw_rad[0])
        send("velocity 2 0 0")

        def speed():
            return float(np.hypot(*fleet.state.velocity_ned_m_s[0, :2]))

        assert wait_for(lambda: speed() > 1.8, 10)
        vn, ve = fleet.state.velocity_ned_m_s[0, :2]
        assert math.atan2(ve, vn) == pytest.approx(yaw, abs=0.1)     # body x = heading
        assert wait_for(lambda: speed() < 0.05, 15)                    # GUID_TIMEOUT stop
        # MAVProxy's own "position" command (BODY_NED offsets, mask 3576).
        x0 = float(pos()[0])
        send("position 10 0 0")
        assert wait_for(lambda: abs(pos()[0] - (x0 + 10.0)) < 0.3, 20)
        # MAVProxy's "guided LAT LON ALT": DO_REPOSITION (its default), then, with
        # guided_use_reposition off, a GUIDED-mode MISSION_ITEM_INT (current 2)
        for use_reposition, north, east, alt in ((1, 10.0, 15.0, 12.0), (0, 18.0, 15.0, 14.0)):
            send(f"set guided_use_reposition {use_reposition}")
            lat, lon = ned_to_latlon_e7(fleet.origin, x0 + north, east)
            send(f"guided {lat / 1e7:.7f} {lon / 1e7:.7f} {alt}")
            target = np.array([x0 + north, east, -alt])
            assert wait_for(lambda t=target: np.abs(pos() - t).max() < 0.5, 30), (use_reposition, pos())
        send("mode land")
        assert wait_for(lambda: v.mode == CopterMode.LAND, 10)
        assert wait_for(lambda: not v.armed, 30)
        assert pos()[2] == 0.0
        assert wait_for(lambda: printed("DISARMED"), 10)
    finally:
        out = mp.stop()
        fleet.close()
    assert "Received" in out and "parameters" in out      # PARAM protocol after FTP NAK
    assert "ARMED" in out and "DISARMED" in out
    # Nothing MAVProxy would not print against ArduCopter in this flight.
    for bad in ("Arming checks disabled", "Traceback", "Exception", "UNSUPPORTED", "DENIED",
                "FAILED", "timeout"):
        assert bad not in out, (bad, out[-3000:])


@needs_mavproxy
def test_mavproxy_mission_upload_list_and_auto_flight(tmp_path):
    """`wp load` (a QGC WPL file), `wp list`, then AUTO with MISSION_START, as on ArduCopter SITL:
    take off, fly the waypoint, RTL, land and disarm at home."""
    fleet = MockFleet(1, base_port=0, speedup=4.0)
    fleet.start()
    v = fleet.vehicles[0]
    lat, lon = ned_to_latlon_e7(fleet.origin, 20.0, 10.0)
    mission = tmp_path / "mission.txt"
    mission.write_text("QGC WPL 110\n"
                       "0\t1\t0\t16\t0\t0\t0\t0\t-35.363261\t149.165230\t584.0\t1\n"
                       "1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t8\t1\n"
                       f"2\t0\t3\t16\t0\t0\t0\t0\t{lat / 1e7:.7f}\t{lon / 1e7:.7f}\t8\t1\n"
                       "3\t0\t3\t20\t0\t0\t0\t0\t0\t0\t0\t1\n")
    mp = _MavProxy(tmp_path, fleet.endpoints()[0]["serial0_port"], "cmdlong,mode,arm,param,wp")
    printed, send = mp.printed, mp.send
    reached_wp = []
    try:
        assert wait_for(lambda: v.ekf_ok and v.gcs_last_seen_us is not None, 20)
        assert wait_for(lambda: printed("Received") and printed("parameters"), 30)
        send(f"wp load {mission}")
        assert wait_for(lambda: printed("Flight plan received"), 20)
        assert v.mission_count == 4
        send("wp list")  # the download prints each stored item (command, frame, lat, lon, alt)
        assert wait_for(lambda: printed("20 0 0.0000000000 0.0000000000 0.000000"), 15)
        send("mode guided")
        assert wait_for(lambda: v.mode == CopterMode.GUIDED, 10)
        send("arm throttle")
        assert wait_for(lambda: v.armed, 10)
        send("mode auto")
        assert wait_for(lambda: v.mode == CopterMode.AUTO, 10)
        send("long MISSION_START")
        target = np.array([20.0, 10.0, -8.0])

        def at_wp() -> bool:
            if np.abs(fleet.state.position_ned_m[0] - target).max() < 2.0:
                reached_wp.append(True)
            return bool(reached_wp)

        assert wait_for(at_wp, 40)
        assert wait_for(lambda: not v.armed, 60)  # RTL: home, land, disarm
        assert np.abs(fleet.state.position_ned_m[0, :2]).max() < 1.0
        assert wait_for(lambda: printed("Mission: 3 RTL"), 5)
    finally:
        out = mp.stop()
        fleet.close()
    assert "Mission: 1 Takeoff" in out and "Reached command #2" in out
    for bad in ("Traceback", "Exception", "UNSUPPORTED", "DENIED", "FAILED", "timeout", "ERROR"):
        assert bad not in out, (bad, out[-3000:])
