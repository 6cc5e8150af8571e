"""MAVSDK (PyPI `mavsdk`, pinned in the test extra) against the mock, in a child process.

The acceptance criterion: MAVSDK connects, changes mode, arms, takes off, flies a velocity, goes
to a location and lands against the mock with no warnings it would not print against ArduCopter. The flight is
`mavsdk_flight.py` (MAVSDK's sync API; its C++ core runs its own threads and wall-clock
timeouts), so the mock runs in real time at a modest speed-up here.

What is asserted about MAVSDK's log (captured through `mavsdk.log_subscribe`, every level):
* no record at WARN or ERROR level. Against ArduCopter in this flight every command is ACKed
  0 within milliseconds and every SET_MESSAGE_INTERVAL is accepted, so MAVSDK has nothing to
  warn about (command timeouts, denied/unsupported results, unknown flight modes, failed
  mode translation, unexpected message sequences are all WARN/ERROR in MAVSDK);
* no record at any level mentioning a timeout, an unsupported/denied/failed command or
  parameters (MAVSDK 4 reads no parameters in this flight);
* the Python binding's own callback errors ("Error in ... callback") never appear.
"""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from mock_autopilot import CopterMode, MockFleet
from mock_autopilot.codec import ned_to_latlon_e7

pytestmark = [pytest.mark.clients, pytest.mark.e2e]

SPEEDUP = 2.0
FLIGHT = Path(__file__).with_name("mavsdk_flight.py")
SUSPECT = re.compile(r"time ?out|unsupported|denied|not supported|fail|param", re.I)


def _mavsdk_native() -> bool:
    if importlib.util.find_spec("mavsdk") is None:
        return False
    from importlib.metadata import version
    return int(version("mavsdk").split(".")[0]) >= 4


needs_mavsdk = pytest.mark.skipif(not _mavsdk_native(),
                                  reason="mavsdk>=4 (native binding) not installed")


def _fly(fleet, script: str, url, speedup: float, wall_s: float, watch) -> SimpleNamespace:
    """Run the MAVSDK child ``script`` (this folder) against the started ``fleet``, then close it.

    ``url()`` is the connection the script gets (asked inside the fleet's try); ``watch()`` is
    sampled every 20 ms while the script runs (``wall_s`` wall seconds at most: then killed).

    Returns:
        ``returncode``, ``steps`` (step name -> its record), ``logs`` ((level, message) of every
        MAVSDK log record), ``out``/``err`` (the script's), ``seen`` (the values of ``watch``, each
        change once, in order), ``final_pos`` (vehicle 0, NED m), its ``armed`` and handler ``errors``.
    """
    v = fleet.vehicles[0]
    seen: list[int] = []
    try:
        proc = subprocess.Popen([sys.executable, str(FLIGHT.with_name(script)), url(), str(speedup)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        end = time.monotonic() + wall_s
        while proc.poll() is None and time.monotonic() < end:
            w = watch()
            if not seen or seen[-1] != w:
                seen.append(w)
            time.sleep(0.02)
        if proc.poll() is None:
            proc.kill()
        out, err = proc.communicate(timeout=10)
        final_pos = fleet.state.position_ned_m[0].copy()
        armed, errors = v.armed, v.handler_errors
    finally:
        fleet.close()
    records = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    return SimpleNamespace(returncode=proc.returncode, steps={r["step"]: r for r in records if "step" in r},
                           logs=[(r["log"], r["msg"]) for r in records if "log" in r], out=out, err=err,
                           seen=seen, final_pos=final_pos, armed=armed, errors=errors)


def _assert_quiet(f: SimpleNamespace) -> None:
    """No warnings MAVSDK would not print against the real firmware (see the module docstring)."""
    assert [(lv, m) for lv, m in f.logs if lv in ("WARN", "ERROR")] == []
    assert [m for _, m in f.logs if SUSPECT.search(m)] == []
    assert "Error in" not in f.out + f.err and "Traceback" not in f.err, f.err[-3000:]


@needs_mavsdk
def test_mavsdk_guided_flight():
    fleet = MockFleet(1, base_port=0, speedup=SPEEDUP)
    fleet.start()
    v = fleet.vehicles[0]
    f = _fly(fleet, "mavsdk_flight.py", lambda: f"tcpout://127.0.0.1:{fleet.endpoints()[0]['serial0_port']}",
             SPEEDUP, 90, lambda: int(v.mode))
    steps, modes, final_pos = f.steps, f.seen, f.final_pos
    assert f.returncode == 0, (steps, f.logs, f.err[-3000:])
    assert "done" in steps

    # The flight, as MAVSDK saw it ...
    assert steps["system"]["sysid"] == 1 and steps["system"]["autopilot"] == "ARDUPILOT"
    assert all(steps["health"]["health"].values())
    assert steps["airborne"]["in_air"] is True
    assert steps["offboard"]["mode"] == "OFFBOARD"          # MAVSDK's name for GUIDED
    assert steps["landing"]["mode"] == "LAND"
    fl = steps["flew"]
    assert fl["vn"] == pytest.approx(2.0, abs=0.15) and abs(fl["ve"]) < 0.1
    assert fl["north_m"] > 3.0
    # Action.goto_location (DO_REPOSITION over COMMAND_INT; ArduCopter 4.7 flies it: measured)
    assert steps["goto"]["arrived"] is True and steps["goto"]["mode"] == "OFFBOARD", steps["goto"]
    assert steps["disarmed"]["in_air"] is False
    # ... and as the mock flew it: GUIDED (takeoff and offboard), LAND, moved north, landed.
    assert int(CopterMode.GUIDED) in modes and int(CopterMode.LAND) in modes
    assert final_pos[0] > 9.0 and abs(final_pos[1]) < 0.5 and final_pos[2] == 0.0
    assert not f.armed and f.errors == 0
    _assert_quiet(f)  # no warnings MAVSDK would not print against ArduCopter


@needs_mavsdk
def test_mavsdk_mission_upload_download_and_flight():
    """MissionRaw against the mock as against ArduCopter SITL (mavsdk_mission.py): the download
    gives back what AP_Mission stores, and start_mission flies it to the end, disarmed at home."""
    fleet = MockFleet(1, base_port=0, speedup=4.0)
    fleet.start()
    v = fleet.vehicles[0]
    lat0, lon0 = ned_to_latlon_e7(fleet.origin, 0.0, 0.0)
    try:
        port = fleet.endpoints()[0]["serial0_port"]
        proc = subprocess.run([sys.executable, str(FLIGHT.with_name("mavsdk_mission.py")),
                               f"tcpout://127.0.0.1:{port}", "4.0", str(lat0), str(lon0)],
                              capture_output=True, text=True, timeout=120)
        final_pos = fleet.state.position_ned_m[0].copy()
        current = v.mission_current_seq  # the mission finished: no current command
    finally:
        fleet.close()
    records = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    steps = [r for r in records if "step" in r]
    assert proc.returncode == 0 and steps[-1]["step"] == "done", (records, proc.stderr[-2000:])
    assert not [r for r in records if "log" in r], records
    down = next(r for r in steps if r["step"] == "downloaded")["items"]
    # home item from home; the _INT frames come back as GLOBAL_RELATIVE_ALT; RTL without a location
    assert [d[:3] for d in down] == [[0, 0, 16], [1, 3, 22], [2, 3, 16], [3, 0, 20]]
    assert down[2][3:] == [lat0 + 1800, lon0 + 1000, 8.0] and down[3][3:] == [0, 0, 0.0]
    fly = [r for r in steps if r["step"] == "fly"]
    assert {r["mode"] for r in fly} == {"MISSION"}
    assert max(r["alt"] for r in fly) >= 14.0           # RTL climbs to RTL_ALT on its way home
    far = max(abs(r["lat"] * 1e7 - lat0) for r in fly)
    assert far > 1500                                   # it went to the waypoint
    assert not fly[-1]["armed"] and abs(final_pos[:2]).max() < 1.0 and current == 0


@needs_mavsdk
def test_mavsdk_flies_the_px4_profile_as_it_flies_px4():
    """MAVSDK listening where PX4 sends (udpin), as PX4 users connect: health, arm, takeoff,
    Offboard velocity, Hold, land and disarm against MockFleet(firmware="px4"), with no warning."""
    import socket

    from mock_autopilot.px4.link import Px4Ports
    from mock_autopilot.px4.modes import NavState
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()                        # MAVSDK binds it next (a race only with another binder)
    speedup = 2.0
    fleet = MockFleet(1, speedup=speedup, firmware="px4", boot="fast",
                      px4_ports=Px4Ports(0, port, 0, None, gcs=False))
    fleet.start()
    v = fleet.vehicles[0]
    f = _fly(fleet, "mavsdk_px4_flight.py", lambda: f"udpin://127.0.0.1:{port}", speedup, 120, lambda: int(v.nav_state))
    steps, states, final_pos = f.steps, f.seen, f.final_pos
    assert f.returncode == 0, (steps, f.logs, f.err[-3000:])
    assert steps["system"]["autopilot"] == "PX4" and steps["system"]["sysid"] == 1
    assert all(steps["health"]["health"].values())
    assert steps["takeoff_altitude"]["alt"] == pytest.approx(3.0)    # MIS_TAKEOFF_ALT, set by parameter
    assert steps["airborne"]["in_air"] is True and steps["airborne"]["mode"] == "HOLD"
    assert steps["offboard"]["mode"] == "OFFBOARD"
    fl = steps["flew"]
    assert 1.4 <= fl["vn"] < 1.97 and abs(fl["ve"]) < 0.15       # PX4 settles below the command (2 m/s)
    assert steps["offboard_stopped"]["mode"] == "HOLD" and steps["landing"]["mode"] == "LAND"
    assert steps["disarmed"]["in_air"] is False
    assert {int(NavState.AUTO_TAKEOFF), int(NavState.AUTO_LOITER), int(NavState.OFFBOARD),
            int(NavState.AUTO_LAND)} <= set(states)
    assert final_pos[0] > 3.0 and final_pos[2] == 0.0 and not f.armed and f.errors == 0
    _assert_quiet(f)
