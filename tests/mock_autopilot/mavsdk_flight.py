"""A MAVSDK (PyPI `mavsdk` 4.x, the native C++ binding) flight, run as a child process.

Usage: python mavsdk_flight.py tcpout://127.0.0.1:PORT SPEEDUP

Connects, asks for the telemetry ArduCopter does not stream unasked, waits for health, arms,
takes off to 3 m (Action: GUIDED + NAV_TAKEOFF), flies 2 m/s north for 3 simulated seconds
with Offboard velocity setpoints (GUIDED on ArduCopter), stops offboard (Hold), flies to a point
10 m north of home with Action.goto_location (DO_REPOSITION), lands and waits for the
auto-disarm. Every MAVSDK log record (all levels) and every step is printed to stdout as one
JSON object per line; the test judges them. Exit code 0 when the script ran to the end.
"""

from __future__ import annotations

import sys
import time

from mavsdk_common import land_and_disarm, open_flight, wait  # (this folder: see mavsdk_common.py)


def main(argv: list[str]) -> int:
    url, speedup = argv[0], float(argv[1])
    out, sdk, tel, act, off = open_flight(url, 10.0)
    if tel is None:
        return 1
    from mavsdk.plugins.offboard.offboard import VelocityNedYaw

    # ArduCopter streams nothing unasked: a MAVSDK client must set the rates it needs.
    tel.set_rate_health(2.0)
    tel.set_rate_position(10.0)
    tel.set_rate_position_velocity_ned(10.0)
    tel.set_rate_landed_state(2.0)
    out(step="rates")

    if not wait(tel.health_all_ok, 30.0):
        out(step="health_timeout", health=vars(tel.health()))
        return 1
    out(step="health", health=vars(tel.health()))
    act.arm()
    out(step="armed", armed=tel.armed())
    act.set_takeoff_altitude(3.0)
    act.takeoff()
    if not wait(lambda: tel.position().relative_altitude_m >= 2.8, 30.0):
        out(step="takeoff_timeout", alt=tel.position().relative_altitude_m)
        return 1
    out(step="airborne", alt=tel.position().relative_altitude_m, in_air=tel.in_air(),
        mode=tel.flight_mode().name)

    off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    off.start()
    out(step="offboard", mode=tel.flight_mode().name)
    n0 = tel.position_velocity_ned().position.north_m
    off.set_velocity_ned(VelocityNedYaw(2.0, 0.0, 0.0, 0.0))
    time.sleep(3.0 / speedup)
    pv = tel.position_velocity_ned()
    out(step="flew", north_m=pv.position.north_m - n0, east_m=pv.position.east_m,
        vn=pv.velocity.north_m_s, ve=pv.velocity.east_m_s)
    off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    time.sleep(1.0 / speedup)
    off.stop()
    out(step="offboard_stopped", mode=tel.flight_mode().name)

    # Action.goto_location: MAV_CMD_DO_REPOSITION (COMMAND_INT), 10 m north of home at 4 m
    home = tel.home()
    lat = home.latitude_deg + 10.0 / 111_319.5
    act.goto_location(lat, home.longitude_deg, home.absolute_altitude_m + 4.0, float("nan"))
    out(step="goto_sent", mode=tel.flight_mode().name)

    def there() -> bool:
        p = tel.position()
        return abs(p.latitude_deg - lat) * 111_319.5 < 0.5 and abs(p.relative_altitude_m - 4.0) < 0.3
    out(step="goto", arrived=wait(there, 30.0), mode=tel.flight_mode().name,
        north_m=(tel.position().latitude_deg - home.latitude_deg) * 111_319.5,
        alt=tel.position().relative_altitude_m)

    return land_and_disarm(out, sdk, tel, act, 40.0)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
