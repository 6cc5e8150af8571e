"""Real PX4 SITL (SIH quad) lands from 10 m with the shape the PX4 profile of the mock imitates
(tests/mock_autopilot/test_px4_landing.py; docs/MODEL.md, "PX4's landing"). Shapes, not seconds:
the machine is shared and PX4 runs at a speed factor. Skips without a binary.

    SURVNET_PX4_BIN=/opt/px4/bin/px4 .venv/bin/python -m pytest -m px4 tests/mock_autopilot/test_px4_landing_sitl.py
"""

from __future__ import annotations

import math
import os
import subprocess
import time

import numpy as np
import pytest
from pymavlink import mavutil

from bridge.sitl import px4

pytestmark = [pytest.mark.px4, pytest.mark.e2e, pytest.mark.slow]
BIN = os.environ.get("SURVNET_PX4_BIN", "")
SPEEDUP = 4.0
needs_bin = pytest.mark.skipif(not (BIN and os.access(BIN, os.X_OK)),
                               reason="SURVNET_PX4_BIN not set to a PX4 SITL px4 binary "
                                      "(PX4 v1.15.2 built from PX4's source, etc/ beside bin/; docs/SITL.md)")


class _Gcs:
    """A GCS on PX4's offboard port (heartbeats at 1 Hz of wall time), keeping what it heard."""

    def __init__(self, url: str) -> None:
        self.link = mavutil.mavlink_connection(url, source_system=255, source_component=190)
        self.msgs: list = []
        self._beat = 0.0

    def pump(self, wall_s: float) -> None:
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            if time.monotonic() - self._beat > 1.0:
                self.link.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self._beat = time.monotonic()
            m = self.link.recv_match(blocking=True, timeout=0.05)
            if m is not None and m.get_type() != "BAD_DATA":
                self.msgs.append(m)

    def last(self, mtype: str):
        return next((m for m in reversed(self.msgs) if m.get_type() == mtype), None)

    def command(self, cmd: int, *p: float, wall_s: float = 3.0) -> int | None:
        n = len(self.msgs)
        self.link.mav.command_long_send(1, 1, cmd, 0, *(list(p) + [0.0] * (7 - len(p))))
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            self.pump(0.1)
            ack = next((m for m in self.msgs[n:] if m.get_type() == "COMMAND_ACK" and m.command == cmd), None)
            if ack is not None:
                return ack.result
        return None

    def until(self, pred, wall_s: float) -> bool:
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            if pred():
                return True
            self.pump(0.2)
        return False


@needs_bin
def test_real_px4_lands_from_10_m_slowing_below_land_alt1_and_alt2_then_detects_and_disarms(tmp_path):
    n = px4.free_instance(set())
    proc = subprocess.Popen(px4.command_line(BIN, n), cwd=tmp_path,
                            env={**os.environ, **px4.environment((47.397742, 8.545594, 488.0), SPEEDUP)},
                            stdout=open(tmp_path / "px4.log", "wb"), stderr=subprocess.STDOUT, start_new_session=True)
    try:
        g = _Gcs(px4.offboard_url(n))
        assert g.until(lambda: g.last("GLOBAL_POSITION_INT") is not None and g.last("HOME_POSITION") is not None, 60)
        mode = lambda: ((g.last("HEARTBEAT").custom_mode >> 16) & 0xFF, (g.last("HEARTBEAT").custom_mode >> 24) & 0xFF)  # noqa: E731
        # the height above the ground from SIH's distance sensor: the estimate's local z is off by
        # as much as its wander when PX4 armed (CI: armed at an estimated -1.6 m, held 8.5 m local),
        # and the takeoff holds 10 m in the estimate, the truth within that wander of it
        ground_m = lambda: g.last("DISTANCE_SENSOR").current_distance / 100.0 if g.last("DISTANCE_SENSOR") else 0.0  # noqa: E731
        for _ in range(3):
            # a cold SIH sometimes sits armed in AUTO.TAKEOFF for good (docs/SITL.md, cold starts):
            # disarmed (forced), left to settle and tried again, as survnet's fly_up does
            assert g.until(lambda: g.command(400, 1) == 0, 90), "never armed"
            amsl = g.last("GLOBAL_POSITION_INT").alt / 1000.0 - g.last("GLOBAL_POSITION_INT").relative_alt / 1000.0 + 10.0
            assert g.command(22, 0, 0, 0, math.nan, math.nan, math.nan, amsl) == 0
            if g.until(lambda: ground_m() > 1.5, 20.0 / SPEEDUP * 2 + 5):
                break
            g.command(400, 0, 21196)
            g.pump(5.0 / SPEEDUP + 1.0)
        assert g.until(lambda: mode() == (4, 3) and ground_m() > 8.0, 60), "no takeoff to 10 m"
        g.pump(3.0)
        k = len(g.msgs)
        assert g.command(21, 0, 0, 0, math.nan, math.nan, math.nan, math.nan) == 0
        assert g.until(lambda: not g.last("HEARTBEAT").base_mode & 128, 60), "not disarmed"
        g.pump(2.0 / SPEEDUP + 1.0)
    finally:
        px4.stop(proc)
    seen = g.msgs[k:]
    # (height from SIH's distance sensor, the estimate's descent rate then): the estimate's height
    # is up to ~1 m off near the ground, its vz ~0.15 m/s
    rows, vz = [], None
    for m in seen:
        if m.get_type() == "LOCAL_POSITION_NED":
            vz = m.vz
        elif m.get_type() == "DISTANCE_SENSOR" and vz is not None:
            rows.append((m.current_distance / 100.0, vz))
    lp = np.array(rows)
    def rate(lo: float, hi: float) -> float:
        sel = (lp[:, 0] > lo) & (lp[:, 0] < hi)
        return float(np.median(lp[sel, 1]))
    # FlightTaskAuto's schedule: MPC_Z_VEL_MAX_DN at MPC_LAND_ALT1, MPC_LAND_SPEED below ALT2,
    # MPC_LAND_CRWL below ALT3 (1.5 -> 0.7 -> 0.3 m/s, less PositionSmoothing's stretch)
    print("descent rates (m/s) at 7.5-9, 2-4, 0.15-0.8 m:", rate(7.5, 9.0), rate(2.0, 4.0), rate(0.15, 0.8))
    assert rate(7.5, 9.0) > rate(2.0, 4.0) + 0.15
    assert rate(2.0, 4.0) > rate(0.15, 0.8) + 0.1
    assert rate(2.0, 4.0) < 1.0
    texts = [m.text for m in seen if m.get_type() == "STATUSTEXT"]
    order = [t for t in texts if t.startswith(("Landing at current position", "Landing detected", "Disarmed by landing"))]
    assert [t.split("\t")[0] for t in order] == ["Landing at current position", "Landing detected", "Disarmed by landing"]
    states = [m.landed_state for m in seen if m.get_type() == "EXTENDED_SYS_STATE"]
    assert 4 in states and states[-1] == 1 and states.index(4) < len(states) - states[::-1].index(1) - 1
    beats = [(m.custom_mode, m.base_mode, m.system_status) for m in seen if m.get_type() == "HEARTBEAT"]
    disarmed = [(cm, st) for cm, bm, st in beats if not bm & 128]
    assert disarmed and all(cm == (4 << 16 | 3 << 24) and st == 3 for cm, st in disarmed)   # AUTO.LOITER, STANDBY
