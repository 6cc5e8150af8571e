"""The costed ground relay (sitl.radio.ground_mesh.model: flood, bridge/models/mesh.py)."""

from pathlib import Path

import numpy as np
import pytest

from bridge.config import ConfigError, scenario_from_dict
from bridge.inprocess.engine import run_inprocess
from bridge.models.mesh import BROADCAST_BASE_B, MeshParams, broadcast_bytes
from bridge.models.radio import RadioModel, RadioParams

UAVS = np.array([[0.0, 0.0], [700.0, 0.0], [2000.0, 0.0]])
# ground radios 250..450 m, 25 m apart (L = 30): UAV 0 hears 250-300, UAV 1 hears 400-450
CHAIN = np.column_stack([np.arange(250.0, 460.0, 25.0), np.zeros(9)])
FRAMES = [b"x" * 100]  # one 100-byte frame, as the sitl hub passes them


def _radio(seed=0, **mesh):
    p = RadioParams(ground_relay=True, ground_mesh=MeshParams(**mesh))  # the default model: flood
    return RadioModel(p, 3, np.random.default_rng(seed))


def _arrivals(r, t0=0.0, t1=3.0, dt=0.1):
    """(time, receiver, sender) of everything delivered from t0 to t1 in steps of dt."""
    out = []
    for k in range(int(round((t1 - t0) / dt)) + 1):
        t = round(t0 + k * dt, 6)
        out += [(t, rc, s) for rc, s, _ in r.deliver(t)]
    return out


def test_a_chain_delivers_after_hops_times_latency():
    r = _radio(hop_latency_s=0.1, hop_loss=0.0)
    r.send(0.0, 0, FRAMES, UAVS, 300.0, ground=(CHAIN, 30.0))
    # first hearers 250-300 forward at hop 1; 300 -> 325 -> 350 -> 375 -> 400, heard by UAV 1 at hop 5
    assert _arrivals(r) == [(0.5, 1, 0)]
    assert r.mesh.forwards == 9 and r.mesh.bytes_on_air == 9 * 100  # every radio of the chain, once
    free = RadioModel(RadioParams(ground_relay=True, ground_mesh=MeshParams(model="free")), 3, np.random.default_rng(0))
    free.send(0.0, 0, FRAMES, UAVS, 300.0, ground=(CHAIN, 30.0))
    assert free.deliver(0.0) == [(1, 0, FRAMES)]  # the idealisation: same step, nothing counted


def test_a_broken_chain_and_the_hop_limit_do_not_deliver():
    r = _radio(hop_loss=0.0)
    r.send(0.0, 0, FRAMES, UAVS, 300.0, ground=(np.delete(CHAIN, 4, axis=0), 30.0))  # 50 m gap > L
    assert _arrivals(r) == []
    short = _radio(hop_loss=0.0, max_hops=4)  # UAV 1 is 5 forwards away
    short.send(0.0, 0, FRAMES, UAVS, 300.0, ground=(CHAIN, 30.0))
    assert _arrivals(short) == []
    five = _radio(hop_loss=0.0, max_hops=5)
    five.send(0.0, 0, FRAMES, UAVS, 300.0, ground=(CHAIN, 30.0))
    assert [a[1:] for a in _arrivals(five)] == [(1, 0)]


def _line(n_radios):
    """A line of radios 25 m apart, each UAV within R of one end radio only: every path has n forwards."""
    g = np.column_stack([np.arange(n_radios) * 25.0, np.zeros(n_radios)])
    u = np.array([[-290.0, 0.0], [g[-1, 0] + 290.0, 0.0], [1e5, 0.0]])
    return g, u


def test_loss_per_hop_compounds():
    p, trials = 0.1, 1500
    rates = {}
    for n in (1, 6):
        g, u = _line(n)
        r = _radio(seed=3, hop_loss=p, hop_latency_s=0.0)
        for t in range(trials):
            r.send(float(t), 0, FRAMES, u, 300.0, ground=(g, 30.0))
        rates[n] = sum(1 for rc, _, _ in r.deliver(trials + 1.0) if rc == 1) / trials
    # n forwards = n + 1 links, each lost with p, one path: (1 - p)^(n + 1)
    assert rates[1] == pytest.approx(0.9 ** 2, abs=0.04)
    assert rates[6] == pytest.approx(0.9 ** 7, abs=0.04)
    assert rates[6] < rates[1] - 0.2


def test_the_airtime_cut_bites_at_the_stated_bandwidth():
    g, u = _line(6)
    both = np.array([u[0], u[1], u[0] + [0.0, 1.0]])  # UAVs 0 and 2 side by side at one end
    # a forward occupies its own channel and its neighbours' (25 m < L): a middle radio's channel
    # carries 3 forwards per broadcast: the first flood needs 200 B/s, the second 500 B/s
    for bw, expect in ((300.0, [(1, 0)]), (499.0, [(1, 0)]), (500.0, [(1, 0), (1, 2)])):
        r = _radio(hop_loss=0.0, hop_latency_s=0.0, bandwidth_bytes_s=bw)
        r.send_all(0.0, {0: FRAMES, 2: FRAMES}, both, 300.0, ground=(g, 30.0))
        got = sorted((rc, s) for rc, s, _ in r.deliver(0.0) if rc == 1)
        assert got == expect, bw
    r = _radio(hop_loss=0.0, hop_latency_s=0.0, bandwidth_bytes_s=199.0)  # less than one flood needs
    r.send(0.0, 0, FRAMES, u, 300.0, ground=(g, 30.0))
    assert r.deliver(0.0) == [] and r.mesh.refused > 0
    r = _radio(hop_loss=0.0, hop_latency_s=0.0, bandwidth_bytes_s=300.0)
    for t in range(3):  # the airtime comes back every second: nothing queued, nothing lost
        r.send_all(float(t), {0: FRAMES, 2: FRAMES}, both, 300.0, ground=(g, 30.0))
        assert [(rc, s) for rc, s, _ in r.deliver(float(t)) if rc == 1] == [(1, 0)]
    assert r.mesh.bytes_on_air == 3 * (6 + 1) * 100  # the second flood: its first forward only


def test_same_seed_same_deliveries():
    ground = np.random.default_rng(1).uniform(0, 1000, (100, 2))
    uavs = np.array([[100.0, 100.0], [900.0, 900.0], [100.0, 900.0], [900.0, 100.0]])
    outs = []
    for seed in (5, 5, 6):
        r = RadioModel(RadioParams(loss=0.1, ground_relay=True,
                                   ground_mesh=MeshParams(model="flood", hop_loss=0.3, hop_latency_s=0.2)),
                       4, np.random.default_rng(seed))
        got = []
        for t in range(20):
            r.send_all(float(t), {i: FRAMES for i in range(4)}, uavs, 300.0, ground=(ground, 100.0))
            got.append(r.deliver(float(t)))
        outs.append((got, r.mesh.bytes_on_air))
    assert outs[0] == outs[1] and outs[0] != outs[2]
    assert sum(len(x) for x in outs[0][0]) > 0


def test_broadcast_bytes_counts_frames_or_the_picture():
    class B:  # an in-process broadcast without a picture
        payload = None
    assert broadcast_bytes([b"ab", b"cde"]) == 5
    assert broadcast_bytes(B()) == BROADCAST_BASE_B


def test_bad_mesh_keys_are_refused():
    for mesh in ({"model": "mesh"}, {"hop_loss": 1.5}, {"bandwidth_bytes_s": -1}, {"max_hops": 0},
                 {"hop_latency_s": "fast"}):
        with pytest.raises(ConfigError, match="sitl.radio.ground_mesh"):
            scenario_from_dict({"sitl": {"radio": {"ground_relay": True, "ground_mesh": mesh}}})


def _scenario(engine="inprocess", relay=True, **mesh):
    radio = {"ground_relay": True, "ground_mesh": {"model": "flood", **mesh}} if relay else {}
    return scenario_from_dict({
        "seed": 4, "steps": 60, "ground": {"n_agents": 100}, "network": {"ground_link_range_m": 50.0},
        "uav": {"mobility": "multicopter"}, "planner": {"kind": "swarm-ga"}, "engine": engine,
        "sitl": {"mock_base_port": 0, "radio": radio}, "output": {"plots": False}})


def test_inprocess_flies_with_it_and_no_airtime_is_no_relay():
    costed = run_inprocess(_scenario())
    assert costed.steps_done == 60
    none = run_inprocess(_scenario(bandwidth_bytes_s=0.0, hop_loss=0.0))
    off = run_inprocess(_scenario(relay=False))
    # a mesh with no airtime forwards nothing: the run is the one without the relay, byte for byte
    np.testing.assert_array_equal(none.uav_xy, off.uav_xy)
    np.testing.assert_array_equal(none.largest, off.largest)


@pytest.mark.e2e
def test_sitl_on_the_mocks_flies_with_it_as_inprocess_does(tmp_path):
    from bridge.run.loop import RunHooks
    from bridge.sitl.engine import run_sitl

    sc = _scenario(engine="sitl")
    a = run_sitl(sc, RunHooks(out_dir=tmp_path))
    b = run_inprocess(sc)
    assert a.steps_done == b.steps_done == 60
    # the bandwidth does not bind here, so the two engines' flood draws line up
    np.testing.assert_allclose(a.uav_xy, b.uav_xy, atol=1e-3)
    np.testing.assert_array_equal(a.largest, b.largest)


def test_the_mesh_team_scenario_is_paper_boids_with_swarm_ga_and_the_costed_relay():
    from pathlib import Path

    from bridge.config import load_scenario, scenario_to_dict

    root = Path(__file__).resolve().parents[2] / "scenarios"
    team = scenario_to_dict(load_scenario(root / "mesh_team_boids.yaml"))
    paper = scenario_to_dict(load_scenario(root / "paper_boids.yaml"))
    radio = team["sitl"].pop("radio")
    assert radio["ground_relay"] is True and radio["ground_mesh"] == {
        "model": "flood", "bandwidth_bytes_s": 375000.0, "hop_latency_s": 0.005, "hop_loss": 0.05, "max_hops": 31}
    paper["sitl"].pop("radio")
    assert team.pop("name") == "mesh_team_boids" and team["planner"].pop("kind") == "swarm-ga"
    paper.pop("name"), paper["planner"].pop("kind")
    assert team == paper  # every other key as the paper's scenario


@pytest.mark.parametrize("engine", [[], ["--engine", "sitl", "--set", "sitl.mock_base_port=0"]])
def test_summary_json_reports_the_airtime_the_ground_relay_spent(tmp_path, engine):
    """summary.json ``ground_mesh`` (in process at the top, in sitl in its ``sitl`` block): bytes,
    forwards and refusals of the costed relay, per second against one radio's bandwidth."""
    import json

    from bridge import cli

    root = Path(__file__).resolve().parents[2]
    out = {}
    for relay in ("true", "false"):
        d = tmp_path / relay
        assert cli.main(["run", str(root / "scenarios/paper_boids.yaml"), "--planner", "swarm-ga", "--steps", "40",
                         "--out", str(d), "--quiet", "--no-plots", "--set", f"sitl.radio.ground_relay={relay}",
                         *engine]) == 0
        s = json.loads((d / "summary.json").read_text())
        out[relay] = s.get("ground_mesh") or s.get("sitl", {}).get("ground_mesh")
    m = out["true"]
    assert out["false"] is None and m["forwards"] > 0 and m["bytes_on_air"] > 0
    assert m["bytes_per_s"] == pytest.approx(m["bytes_on_air"] / 40, rel=1e-6)
    assert 0 < m["peak_channel_bytes"] <= m["bandwidth_bytes_s"] and m["refused_frac"] == 0.0


@pytest.mark.parametrize("seed", range(10))
def test_the_floods_ground_links_are_hearings(seed):
    """The flood's adjacency lists (a cell grid) hold exactly the links groundsim.telemetry.hearing
    finds between the ground radios: radios on a grid of exactly L (links at exactly L), in flocks,
    spread thin, on one spot, with a NaN position, L = 0."""
    from bridge.models.mesh import _link_lists
    from groundsim.telemetry import hearing

    r = np.random.default_rng(seed)
    link_m = [30.0, 30.0, 12.5, 0.0, 300.0][seed % 5]
    n = int(r.integers(0, 160))
    kind = seed % 4
    if kind == 0:  # a grid of spacing L (and half L)
        side = max(int(np.sqrt(n)), 1)
        g = np.array([[i, j] for i in range(side) for j in range(side)], dtype=np.float64) * (link_m or 1.0)
        g[::2] *= 0.5
    elif kind == 1:  # flocks
        g = np.vstack([r.normal(r.uniform(0, 1000, 2), 20.0, (n // 3 + 1, 2)) for _ in range(3)])
    elif kind == 2:  # spread thin, some on one spot
        g = r.uniform(-5000, 5000, (n, 2))
        g[: n // 4] = 17.0
    else:
        g = r.uniform(0, 1000, (n, 2))
        if n:
            g[int(r.integers(n))] = [np.nan, 3.0]
    want = hearing(g, g, link_m)
    np.fill_diagonal(want, False)
    start, nbr = _link_lists(np.ascontiguousarray(g), link_m)
    for a in range(len(g)):
        assert sorted(nbr[start[a] : start[a + 1]].tolist()) == np.flatnonzero(want[a]).tolist(), (seed, a)
