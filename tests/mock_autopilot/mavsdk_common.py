"""What the MAVSDK child scripts (mavsdk_flight.py, mavsdk_px4_flight.py, mavsdk_mission.py) share;
imported from their own folder, which Python puts first on the path of a script it runs."""

from __future__ import annotations

import json
import sys
import threading
import time


def wait(pred, wall_s: float) -> bool:
    """Poll ``pred`` every 50 ms for ``wall_s`` wall seconds; its last value."""
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return bool(pred())


def open_flight(url: str, autopilot_wait_s: float):
    """The start of a flight script: a JSON-lines printer, MAVSDK's log, a connection, its plugins.

    ``out(**kw)`` prints one JSON object per line with ``t``, the wall seconds since this call
    (thread-safe: MAVSDK logs from its own threads); every MAVSDK log record, all levels, goes
    through it. Prints the ``connect`` step and then ``system`` (or ``no_autopilot`` when none
    answered within ``autopilot_wait_s`` wall seconds).

    Returns:
        ``(out, sdk, tel, act, off)``: MAVSDK's Telemetry, Action and Offboard plugins of the first
        autopilot (all three None when no autopilot answered).
    """
    t0 = time.monotonic()
    lock = threading.Lock()

    def out(**kw) -> None:
        kw["t"] = round(time.monotonic() - t0, 3)
        with lock:
            sys.stdout.write(json.dumps(kw) + "\n")
            sys.stdout.flush()

    from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe
    from mavsdk.plugins.action.action import Action
    from mavsdk.plugins.offboard.offboard import Offboard
    from mavsdk.plugins.telemetry.telemetry import Telemetry

    def on_log(level, message, file, line) -> bool:
        out(log=level.name, msg=message)
        return True                      # recorded here instead of MAVSDK's own print

    log_subscribe(on_log)
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    out(step="connect", result=str(sdk.add_any_connection(url)))
    system = sdk.first_autopilot(autopilot_wait_s)
    if system is None:
        out(step="no_autopilot")
        return out, sdk, None, None, None
    out(step="system", sysid=system.get_system_id(), autopilot=system.autopilot_type().name)
    return out, sdk, Telemetry(system), Action(system), Offboard(system)


def land_and_disarm(out, sdk, tel, act, disarm_wall_s: float, land_mode: str = "LAND") -> int:
    """The end of a flight script: land, wait for the auto-disarm, close MAVSDK; the exit code.

    ``land_mode``: the flight mode to wait for (10 wall seconds at most) before printing the
    ``landing`` step. MAVSDK's flight mode is the last HEARTBEAT's, and that comes after the land
    command's ACK: PX4 shows LAND on its next HEARTBEAT, ArduCopter sends an extra one on the mode
    change just after the ACK (reading it at once lost that race once on a loaded machine, CI 2026-12-24).
    """
    act.land()
    wait(lambda: tel.flight_mode().name == land_mode, 10.0)
    out(step="landing", mode=tel.flight_mode().name)
    if not wait(lambda: not tel.armed(), disarm_wall_s):
        out(step="disarm_timeout", alt=tel.position().relative_altitude_m)
        return 1
    wait(lambda: not tel.in_air(), 5.0)
    out(step="disarmed", in_air=tel.in_air(), alt=tel.position().relative_altitude_m)
    sdk.destroy()
    out(step="done")
    return 0
