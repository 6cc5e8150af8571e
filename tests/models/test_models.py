"""World-side link models (ground telemetry, radio) and the in-process multicopter path."""

import numpy as np
import pytest

from bridge.config import scenario_from_dict
from bridge.inprocess.engine import run_inprocess
from bridge.models.mesh import MeshParams
from bridge.models.radio import RadioModel, RadioParams
from bridge.models.telemetry import GroundTelemetryModel, GroundTelemetryParams


def test_ground_telemetry_range_rate_latency():
    m = GroundTelemetryModel(GroundTelemetryParams(rate_hz=0.5, latency_s=1.0), 2, 1.0, np.random.default_rng(0))
    g = np.array([[0.0, 0.0], [500.0, 0.0]])
    u = np.array([[0.0, 10.0], [500.0, 10.0]])
    for step in range(4):
        m.measure(step, float(step), g, np.zeros_like(g), u, 100.0)
        got = m.deliver(float(step))
        if step in (1, 3):
            assert [(b.uav, b.ids.tolist(), b.time_s) for b in got] == [(0, [0], step - 1.0), (1, [1], step - 1.0)]
        else:
            assert got == []


def test_radio_range_and_loss_seeded():
    xy = np.array([[0.0, 0.0], [100.0, 0.0], [1000.0, 0.0]])
    r = RadioModel(RadioParams(), 3, np.random.default_rng(0))
    r.send(0.0, 0, "hello", xy, 300.0)
    assert r.deliver(0.0) == [(1, 0, "hello")]
    lossy = [RadioModel(RadioParams(loss=0.5), 3, np.random.default_rng(7)) for _ in range(2)]
    outs = []
    for model in lossy:
        for t in range(50):
            model.send(float(t), 0, t, xy, 300.0)
        outs.append(model.deliver(100.0))
    assert outs[0] == outs[1] and 10 < len(outs[0]) < 40


FREE = MeshParams(model="free")  # the idealised relay (the costed one: tests/models/test_mesh.py)


def test_radio_ground_relay_reaches_uavs_a_ground_cluster_bridges():
    """With the free ground relay a broadcast crosses the ground network; without, only R counts."""
    uavs = np.array([[0.0, 0.0], [700.0, 0.0], [2000.0, 0.0]])
    chain = np.column_stack([np.arange(250.0, 460.0, 25.0), np.zeros(9)])  # 250..450 m, 25 m apart
    for relay, expect in ((False, []), (True, [(1, 0, "hi")])):
        r = RadioModel(RadioParams(ground_relay=relay, ground_mesh=FREE), 3, np.random.default_rng(0))
        r.send(0.0, 0, "hi", uavs, 300.0, ground=(chain, 30.0))
        assert r.deliver(0.0) == expect
    r = RadioModel(RadioParams(ground_relay=True, ground_mesh=FREE), 3, np.random.default_rng(0))
    r.send(0.0, 0, "hi", uavs, 300.0, ground=(np.delete(chain, 4, axis=0), 30.0))  # a gap of 50 m > L
    assert r.deliver(0.0) == []
    # a lost UAV relays nothing: UAV 1 is the only bridge from UAV 0 to UAV 2 here
    uavs2 = np.array([[0.0, 0.0], [700.0, 0.0], [1400.0, 0.0]])
    both = np.vstack([chain, chain + [700.0, 0.0]])
    for alive, expect in (([True, True, True], [(1, 0, "hi"), (2, 0, "hi")]), ([True, False, True], [])):
        r = RadioModel(RadioParams(ground_relay=True, ground_mesh=FREE), 3, np.random.default_rng(0))
        r.send(0.0, 0, "hi", uavs2, 300.0, alive=np.array(alive), ground=(both, 30.0))
        assert r.deliver(0.0) == expect
    with pytest.raises(ValueError, match="ground_relay"):
        RadioModel(RadioParams(ground_relay=True, ground_mesh=FREE), 3, np.random.default_rng(0)).send(0.0, 0, "hi", uavs, 300.0)


def _scenario(**over):
    base = {"seed": 3, "steps": 60, "ground": {"n_agents": 40}, "uav": {"mobility": "multicopter"},
            "output": {"plots": False}}
    base.update(over)
    return scenario_from_dict(base)


def test_multicopter_path_deterministic_and_moves():
    a = run_inprocess(_scenario())
    b = run_inprocess(_scenario())
    np.testing.assert_array_equal(a.uav_xy, b.uav_xy)
    assert np.abs(a.uav_xy[-1] - a.uav_xy[0]).max() > 1.0
    noisy = {"sitl": {"ground_telemetry": {"position_noise_m": 1.0, "loss": 0.2}, "radio": {"loss": 0.3}}}
    c = run_inprocess(_scenario(**noisy))
    d = run_inprocess(_scenario(**noisy))
    np.testing.assert_array_equal(c.uav_xy, d.uav_xy)
