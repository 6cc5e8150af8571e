"""A MAVSDK (PyPI `mavsdk` 4.x) mission flight, run as a child process; prints one JSON object per line.

Usage: python mavsdk_mission.py tcpout://127.0.0.1:PORT SPEEDUP

MissionRaw uploads home, a takeoff to 8 m, a waypoint about 20 m north and 9 m east and an RTL,
downloads it back, arms, starts the mission (AUTO and MISSION_START on ArduPilot) and reports
the flight every 5 simulated seconds until the vehicle has disarmed. Against ArduCopter 4.7 SITL
(2026-12-22) this script took off, flew the waypoint, returned, landed and disarmed; the test
judges the same on the mock. MAVSDK's WARN and ERROR log records are printed too.
"""

from __future__ import annotations

import json
import sys
import time

from mavsdk_common import wait as wait_wall  # (this folder: see mavsdk_common.py)


def main(argv: list[str]) -> int:
    url, speedup = argv[0], float(argv[1])
    t0 = time.monotonic()

    def out(**kw) -> None:
        kw["t"] = round((time.monotonic() - t0) * speedup, 1)
        sys.stdout.write(json.dumps(kw) + "\n")
        sys.stdout.flush()

    from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe
    from mavsdk.plugins.action.action import Action
    from mavsdk.plugins.mission_raw.mission_raw import MissionItem, MissionRaw
    from mavsdk.plugins.telemetry.telemetry import Telemetry

    def on_log(level, message, file, line) -> bool:
        if level.name in ("WARN", "ERR"):
            out(log=level.name, msg=message)
        return True

    log_subscribe(on_log)

    def wait(pred, sim_s: float) -> bool:
        return wait_wall(pred, sim_s / speedup)

    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    sdk.add_any_connection(url)
    system = sdk.first_autopilot(30.0)
    if system is None:
        out(step="no_autopilot")
        return 1
    tel, act, mission = Telemetry(system), Action(system), MissionRaw(system)
    tel.set_rate_health(2.0)
    tel.set_rate_position(5.0)
    out(step="health", ok=wait(tel.health_all_ok, 120.0))
    lat0, lon0 = int(argv[2]), int(argv[3])
    items = [MissionItem(0, 0, 16, 1, 1, 0, 0, 0, 0, lat0, lon0, 0.0, 0),
             MissionItem(1, 6, 22, 0, 1, 0, 0, 0, 0, 0, 0, 8.0, 0),
             MissionItem(2, 6, 16, 0, 1, 0, 0, 0, 0, lat0 + 1800, lon0 + 1000, 8.0, 0),
             MissionItem(3, 2, 20, 0, 1, 0, 0, 0, 0, 0, 0, 0.0, 0)]
    mission.upload_mission(items)
    out(step="uploaded")
    got = mission.download_mission()
    out(step="downloaded", items=[[i.seq, i.frame, i.command, i.x, i.y, round(i.z, 2)] for i in got])
    act.arm()
    mission.start_mission()
    out(step="started", mode=tel.flight_mode().name)
    for _ in range(30):
        time.sleep(5.0 / speedup)
        p = tel.position()
        out(step="fly", mode=tel.flight_mode().name, armed=tel.armed(), alt=round(p.relative_altitude_m, 1),
            lat=p.latitude_deg, lon=p.longitude_deg)
        if not tel.armed():
            break
    sdk.destroy()
    out(step="done")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
