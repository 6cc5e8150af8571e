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


# Tests that start real autopilots or third-party clients pick their ports and instance numbers
# by "free now, then bind" (as survnet does for a user); two xdist workers doing that at once could
# pick the same. They run one after another in one worker (``make test``: ``--dist loadgroup``).
SERIAL_MARKERS = ("ardupilot", "px4", "clients")


def pytest_collection_modifyitems(config, items):
    """Real-autopilot and client tests share one xdist group (:data:`SERIAL_MARKERS`); ``study`` tests
    (tens of minutes each) run only with SURVNET_STUDY=1 (``make test-study``): they would take CI
    past its budget; each says so when skipped."""
    for item in items:
        if any(m.name in SERIAL_MARKERS for m in item.iter_markers()):
            item.add_marker(pytest.mark.xdist_group("autopilots"))
    if os.environ.get("SURVNET_STUDY") == "1":
        return
    skip = pytest.mark.skip(reason="a study-length acceptance run: SURVNET_STUDY=1 (make test-study) runs it")
    for item in items:
        if "study" in item.keywords:
            item.add_marker(skip)
