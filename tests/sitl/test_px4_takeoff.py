"""PX4's way up (profile_px4.fly_up) against a scripted vehicle that does what cold PX4 SIH did.

Real PX4 v1.15.2 SIH, cold on a loaded machine, sometimes arms, detects a takeoff and at once a
landing, and disarms on the ground; its altitude there reads 0.3-0.6 m above the reference survnet
measures from. survnet must take off again, not give up because the ground reads above 0.5 m.
"""

from __future__ import annotations

from types import SimpleNamespace

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.sitl.vehicle.errors import LinkTimeout
from bridge.sitl.vehicle.firmware import FlightMode
from bridge.sitl.vehicle.profile_px4 import PX4


class ScriptedPx4:
    """Enough of the vehicle client for fly_up: a clock, arming, NAV_TAKEOFF and a climb.

    The takeoffs of the first ``failed_takeoffs`` armings end with PX4's land detector disarming the vehicle 2 s after
    NAV_TAKEOFF, at ``ground_m`` (``stuck``: it stays armed on the ground instead, and only a forced
    disarm disarms it); the next climbs at 2 m/s."""

    def __init__(self, ground_m: float, failed_takeoffs: int, stuck: bool = False):
        self.cfg = SimpleNamespace(takeoff_altitude_m=10.0, takeoff_timeout_s=60.0)
        self.profile = PX4
        self.mode = PX4.custom_mode(FlightMode.HOLD)
        self.armed = False
        self.altitude_m = ground_m
        self.ground_m = ground_m
        self.failed_takeoffs = failed_takeoffs
        self.home_amsl_m = 100.0
        self.altitude_reference_amsl_m = 100.0
        self.notes: list[str] = []
        self.now = 0.0
        self.climb_since: float | None = None
        self.offboard = False
        self.takeoffs = 0
        self.stuck = stuck
        self.forced_disarms = 0
        self.arms = 0

    def autopilot_now(self) -> float:
        return self.now

    def state(self) -> str:
        return f"{'armed' if self.armed else 'disarmed'} at {self.altitude_m:.2f} m"

    def hold_mode(self, mode):
        self.mode = PX4.custom_mode(mode)
        yield

    def arm(self):
        self.armed, self.arms = True, self.arms + 1
        yield

    def disarm(self, force=False):
        assert force, "PX4's land detector says airborne: only a forced disarm disarms"
        self.armed, self.forced_disarms = False, self.forced_disarms + 1
        yield

    def _pause(self, seconds):
        until = self.now + seconds
        while self.now < until:
            yield from self._step()

    def command(self, cmd, *params):
        assert cmd == mavlink.MAV_CMD_NAV_TAKEOFF
        self.takeoffs += 1
        self.climb_since = self.now
        yield

    def enter_offboard(self):
        self.offboard = True
        yield

    def _step(self):
        self.now += 0.1
        if self.climb_since is not None and self.armed:
            if self.arms <= self.failed_takeoffs:  # NAV_TAKEOFF again does not help, arming again does
                if self.now - self.climb_since > 2.0 and not self.stuck:
                    self.armed = False  # "Takeoff detected", then "Landing detected": disarmed
            else:
                self.altitude_m = min(10.0, self.ground_m + 2.0 * (self.now - self.climb_since))
        yield


def _fly(vehicle) -> None:
    for _ in PX4.fly_up(vehicle):
        pass


@pytest.mark.parametrize("ground_m", [0.0, 0.55])
def test_a_takeoff_that_px4_disarms_on_the_ground_is_tried_again(ground_m):
    vehicle = ScriptedPx4(ground_m, failed_takeoffs=1)
    _fly(vehicle)
    assert vehicle.offboard and vehicle.altitude_m >= 9.0 and vehicle.takeoffs == 2
    assert any("did not leave the ground" in n for n in vehicle.notes)


def test_a_takeoff_stuck_armed_on_the_ground_is_disarmed_by_force_and_tried_again():
    vehicle = ScriptedPx4(0.55, failed_takeoffs=1, stuck=True)
    _fly(vehicle)
    assert vehicle.offboard and vehicle.altitude_m >= 9.0 and vehicle.takeoffs == 2 and vehicle.forced_disarms == 1


def test_takeoffs_that_never_leave_the_ground_fail_saying_what_was_seen():
    vehicle = ScriptedPx4(0.55, failed_takeoffs=99)
    with pytest.raises(LinkTimeout, match="disarmed during the takeoff"):
        _fly(vehicle)
    assert vehicle.takeoffs == 3 and not vehicle.offboard
