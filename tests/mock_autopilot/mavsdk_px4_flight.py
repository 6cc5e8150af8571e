"""A MAVSDK (PyPI `mavsdk` 4.x) flight of a PX4 autopilot, run as a child process.

Usage: python mavsdk_px4_flight.py udpin://127.0.0.1:PORT SPEEDUP

What a PX4 user does with MAVSDK: listen where PX4 sends (udpin), wait for the system and for
``health_all_ok`` (PX4 streams SYS_STATUS and HOME_POSITION unasked; nothing to request), arm,
take off to 3 m (MIS_TAKEOFF_ALT through set_takeoff_altitude, then NAV_TAKEOFF), stream Offboard
velocity setpoints before starting Offboard, fly 2 m/s north for 3 simulated seconds, stop
Offboard (Hold), land and wait for the auto-disarm. Every MAVSDK log record and step is printed
as one JSON object per line for the test to judge; exit code 0 when it ran to the end.
"""

from __future__ import annotations

import sys
import time

from mavsdk_common import land_and_disarm, open_flight, wait  # (this folder: see mavsdk_common.py)


def main(argv: list[str]) -> int:
    url, speedup = argv[0], float(argv[1])
    out, sdk, tel, act, off = open_flight(url, 20.0)
    if tel is None:
        return 1
    from mavsdk.plugins.offboard.offboard import VelocityNedYaw

    if not wait(tel.health_all_ok, 60.0):
        out(step="health_timeout", health=vars(tel.health()))
        return 1
    out(step="health", health=vars(tel.health()), armable=tel.health().is_armable)
    act.set_takeoff_altitude(3.0)
    out(step="takeoff_altitude", alt=act.get_takeoff_altitude())
    act.arm()
    out(step="armed", armed=tel.armed(), mode=tel.flight_mode().name)
    act.takeoff()
    if not wait(lambda: tel.position().relative_altitude_m >= 2.8, 30.0):
        out(step="takeoff_timeout", alt=tel.position().relative_altitude_m)
        return 1
    wait(lambda: tel.flight_mode().name == "HOLD", 20.0)
    out(step="airborne", alt=tel.position().relative_altitude_m, in_air=tel.in_air(),
        mode=tel.flight_mode().name)

    off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    time.sleep(1.0 / speedup)          # PX4 needs the stream before the switch (it refuses otherwise)
    off.start()
    wait(lambda: tel.flight_mode().name == "OFFBOARD", 5.0)   # (the next 1 Hz HEARTBEAT shows it)
    out(step="offboard", mode=tel.flight_mode().name)
    n0 = tel.position_velocity_ned().position.north_m
    off.set_velocity_ned(VelocityNedYaw(2.0, 0.0, 0.0, 0.0))
    time.sleep(3.0 / speedup)
    pv = tel.position_velocity_ned()
    out(step="flew", north_m=pv.position.north_m - n0, vn=pv.velocity.north_m_s, ve=pv.velocity.east_m_s,
        mode=tel.flight_mode().name)
    off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    time.sleep(1.0 / speedup)
    off.stop()
    wait(lambda: tel.flight_mode().name == "HOLD", 10.0)
    out(step="offboard_stopped", mode=tel.flight_mode().name)
    return land_and_disarm(out, sdk, tel, act, 60.0)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
