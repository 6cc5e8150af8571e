"""The shared picture over MAVLink: frames decode to what payload_wire predicts; sitl = in-process multicopter."""

import numpy as np
import pytest

from bridge.config import scenario_from_dict
from bridge.inprocess.engine import run_inprocess
from bridge.models.picture import payload_wire
from bridge.run.loop import RunHooks
from bridge.sitl.mavlink import codec, framing
from bridge.sitl.picture_codec import PayloadCollector, PayloadSender, decode_payload
from mock_autopilot.geodesy import GeoOrigin
from planner.picture import make_payload

ORIGIN = GeoOrigin(-35.363261, 149.165230, 584.0)


def _payload(rng, k=7, m=2, plan=True):
    ground = (rng.integers(0, 100, k), rng.uniform(0, 1000, (k, 2)), rng.uniform(-1, 1, (k, 2)),
              np.floor(rng.uniform(0, 40, k)), rng.integers(0, 4, k))
    uavs = (np.arange(1, m + 1), rng.uniform(0, 1000, (m, 2)), rng.uniform(-5, 5, (m, 2)), np.full(m, 41.0),
            np.ones(m, np.int64))
    pl = (0, 35.0, np.array([0, 1, 2]), rng.uniform(0, 1000, (3, 2)), 2) if plan else None
    return make_payload(ground, uavs, pl)


def _fields(p):
    return [p.ground_ids, p.ground_xy_m, p.ground_vel_m_s, p.ground_t_s, p.ground_hops, p.uav_ids, p.uav_xy_m,
            p.uav_vel_m_s, p.uav_t_s, p.uav_hops, p.plan_leader, p.plan_t_s, p.plan_ids, p.plan_xy_m, p.plan_hops]


@pytest.mark.parametrize("plan", [True, False])
def test_frames_decode_to_payload_wire_and_fit_their_budgeted_size(plan):
    rng = np.random.default_rng(5)
    p = _payload(rng, plan=plan)
    sender = PayloadSender(1e9, 2.0)
    enc = framing.new_encoder(4, 1)
    frames = sender.frames(p, 42.0, enc, ORIGIN, 10.0)
    assert sum(len(f) for f in frames) <= p.size_bytes
    dec = codec.FastDecoder()
    col = PayloadCollector()
    msgs = dec.feed(b"".join(frames))
    open_src = 0
    for m in msgs:
        src = open_src if (open_src and m.get_type() != "NAMED_VALUE_INT") else m.get_srcSystem()
        assert col.feed(src, m)
        open_src = next(iter(col._open), 0)  # noqa: SLF001
    got = decode_payload(col.pop(4, 42000), ORIGIN)
    want = payload_wire(p, 42.0, ORIGIN)
    for a, b in zip(_fields(got), _fields(want)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_budget_cuts_frames_on_the_sending_node():
    p = _payload(np.random.default_rng(1), k=40)
    sender = PayloadSender(250.0, 2.0)
    sizes = [sum(len(f) for f in sender.frames(p, float(t), framing.new_encoder(1, 1), ORIGIN, 10.0)) for t in range(10)]
    assert all(sum(sizes[: t + 1]) <= 250.0 * (t + 1) for t in range(10))
    assert max(sizes) > 0


@pytest.mark.e2e
@pytest.mark.parametrize("ground_relay", [False, True])
def test_swarm_ga_sitl_equals_inprocess_multicopter(tmp_path, ground_relay):
    from bridge.sitl.engine import run_sitl

    radio = {"budget_bytes_s": 1000.0, "ground_relay": ground_relay}
    d = {"seed": 4, "steps": 120, "ground": {"n_agents": 100}, "uav": {"mobility": "multicopter"},
         "planner": {"kind": "swarm-ga"}, "engine": "sitl", "sitl": {"mock_base_port": 0, "radio": radio},
         "output": {"plots": False}}
    sc = scenario_from_dict(d)
    a = run_sitl(sc, RunHooks(out_dir=tmp_path))
    b = run_inprocess(sc)
    assert a.steps_done == b.steps_done == 120
    np.testing.assert_allclose(a.uav_xy, b.uav_xy, atol=1e-3)
    np.testing.assert_array_equal(a.largest, b.largest)
    assert np.abs(a.uav_xy[-1] - a.uav_xy[0]).max() > 5.0
