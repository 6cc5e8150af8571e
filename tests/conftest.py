"""Shared fixtures for survnet's tests."""

import os

# Headless figures everywhere.
os.environ.setdefault("MPLBACKEND", "Agg")


import time  # noqa: E402

import pytest  # noqa: E402


def wait_for(pred, timeout_s: float) -> bool:
    """Poll ``pred`` every 50 ms for up to ``timeout_s`` wall seconds; its last value."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return pred()


@pytest.fixture
def ap_fleet():
    """One bundled mock in lockstep that boots as ArduCopter SITL was measured to."""
    from mock_autopilot.fleet import MockFleet

    f = MockFleet(1, base_port=0, lockstep=True, boot="ardupilot")
    f.start()
    yield f
    f.close()
