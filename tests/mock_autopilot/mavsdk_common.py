"""What the MAVSDK child scripts (mavsdk_flight.py, mavsdk_mission.py) share; imported from their
own folder, which Python puts first on the path of a script it runs."""

from __future__ import annotations

import time


def wait(pred, wall_s: float) -> bool:
    """Poll ``pred`` every 50 ms for ``wall_s`` wall seconds; its last value."""
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return bool(pred())
