"""Same vehicle, same observations, both engines (loopback MAVLink against the bundled mock)."""

import numpy as np
import pytest

from bridge.config import scenario_from_dict
from bridge.inprocess.engine import run_inprocess
from bridge.run.loop import RunHooks
from bridge.sitl.engine import run_sitl
from bridge.sitl.mavlink.tlog import read_tlog

pytestmark = pytest.mark.e2e


def _scenario(steps=300, **over):
    d = {"seed": 3, "steps": steps, "ground": {"n_agents": 100}, "uav": {"mobility": "multicopter"},
         "engine": "sitl", "sitl": {"mock_base_port": 0}, "output": {"plots": False}}
    d.update(over)
    return scenario_from_dict(d)


def test_sitl_equals_inprocess_multicopter_path(tmp_path):
    sc = _scenario()
    a = run_sitl(sc, RunHooks(out_dir=tmp_path))
    b = run_inprocess(sc)
    assert a.steps_done == b.steps_done == 300 and not a.partial
    # up to float32 (the wire type); in practice bit-identical
    np.testing.assert_allclose(a.uav_xy, b.uav_xy, atol=1e-3)
    np.testing.assert_array_equal(a.components, b.components)
    assert np.abs(a.uav_xy[-1] - a.uav_xy[0]).max() > 5.0  # they did fly
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    for i in range(4):
        frames = read_tlog(tmp_path / "tlogs" / f"uav{i}.tlog")
        mav = mavlink.MAVLink(None)
        msgs = [mav.parse_buffer(f)[0] for _, f in frames]
        sp = [m for m in msgs if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
        assert len(sp) >= 300 and all(m.type_mask == 3527 and m.coordinate_frame == 1 for m in sp)
        assert any(m.get_type() == "LOCAL_POSITION_NED" for m in msgs)  # both directions logged


def test_sitl_equals_inprocess_when_eight_uavs_share_their_neighbours_broadcasts():
    """paper-ga's broadcasts carry no payload, so every UAV in range takes the pair another receiver
    already decoded and made (bridge/sitl/node.py pump_radio): still the in-process path step for step."""
    sc = _scenario(steps=200, uav={"mobility": "multicopter", "n_uavs": 8}, planner={"kind": "paper-ga"})
    a, b = run_sitl(sc), run_inprocess(sc)
    assert a.steps_done == b.steps_done == 200 and not a.partial
    np.testing.assert_allclose(a.uav_xy, b.uav_xy, atol=1e-3)
    np.testing.assert_array_equal(a.components, b.components)
