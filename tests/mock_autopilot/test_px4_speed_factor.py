"""PX4 run faster than real time lengthens its offboard-loss timeout; the PX4-profile mock does too.

PX4 v1.15.2's ROMFS/px4fmu_common/init.d-posix/rcS sets COM_OF_LOSS_T to 0.5 x PX4_SIM_SPEED_FACTOR
whenever that variable is set (measured: PX4 at 5x left OFFBOARD 2.5 s of its clock after the last
setpoint). The mock at 1 s whatever its speed-up made a survnet run against it at 10x lose OFFBOARD
after 0.1 wall s of a loaded machine's pause, where real PX4 at 10x waits 0.5 wall s.
"""

from __future__ import annotations

import pytest

from mock_autopilot import MockFleet
from mock_autopilot.px4.link import Px4Ports


@pytest.mark.parametrize("speedup, overrides, want_s", [(5.0, {}, 2.5), (10.0, {}, 5.0), (1.0, {}, 1.0),
                                                        (5.0, {"COM_OF_LOSS_T": 0.7}, 0.7)])
def test_a_real_time_px4_mock_sets_the_offboard_loss_timeout_as_px4s_rcs_does(speedup, overrides, want_s):
    fleet = MockFleet(1, base_port=0, lockstep=False, speedup=speedup, boot="fast", firmware="px4",
                      px4_ports=Px4Ports.free(), param_overrides=overrides)
    fleet.start()
    try:
        assert fleet.vehicles[0].params["COM_OF_LOSS_T"] == pytest.approx(want_s)
    finally:
        fleet.close()


def test_a_lockstep_px4_mock_keeps_px4s_default_offboard_loss_timeout():
    fleet = MockFleet(1, base_port=0, lockstep=True, boot="fast", firmware="px4", px4_ports=Px4Ports.free())
    fleet.start()
    try:
        assert fleet.vehicles[0].params["COM_OF_LOSS_T"] == pytest.approx(1.0)
    finally:
        fleet.close()
