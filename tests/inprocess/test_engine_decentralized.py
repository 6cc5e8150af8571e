"""Issue 23's decentralization check, on the built-in swarm-ga as the in-process engine runs it.

A UAV's decision must be a function of its own Observation and its own planner (its state and its
random stream) only. Here each UAV's decision at a step of a ground-relay run (every UAV hearing
the others, plans travelling in the payloads) is taken once alone, then again while every other
UAV's planner draws from another stream, sees other agents and decides before and after it: it
must stay bit-identical. (Any path that decides several UAVs at once must pass the same check.)
"""

import pickle

import numpy as np

from bridge.config import load_scenario
from bridge.inprocess import engine as eng
from bridge.inprocess.engine import InProcessEngine
from bridge.run.streams import spawn_streams
from groundsim import boids
from planner.types import make_local_view, make_observation

STEP = 150


def _captured():
    """``(the planners pickled at the start of STEP, STEP's views, STEP's observations)``."""
    sc = load_scenario("scenarios/paper_boids.yaml", {"planner.kind": "swarm-ga", "seed": 4, "output.plots": False,
                                                     "sitl.radio.ground_relay": True})
    streams = spawn_streams(sc.seed, sc.uav.n_uavs)
    engine = InProcessEngine(sc, streams)
    got = {}
    real = eng.make_observations_batched

    def spy(views, delivered, receivers, *rest):
        obs = real(views, delivered, receivers, *rest)
        if views[0].step == STEP:
            got.update(views=views, obs=obs)
        return obs

    ground = boids.initial_state(sc.ground, streams.ground_init)
    eng.make_observations_batched = spy  # (as bridge.run.loop steps the engine and the ground)
    try:
        for t in range(STEP + 1):
            if t == STEP:
                got["planners"] = pickle.dumps(engine.observation.planners)
            engine.step(t, ground)
            ground = boids.step(ground, sc.ground, streams.ground_motion)
    finally:
        eng.make_observations_batched = real
    return got["planners"], got["views"], got["obs"]


def _shifted(view, dx_m):
    """Another view for the same UAV: its heard agents moved by ``dx_m`` (what a perturbed world shows it)."""
    return make_local_view(view.uav_id, view.step, view.time_s, view.position_xy_m, view.velocity_xy_m_s,
                           view.ground_xy_m + dx_m, view.ground_velocity_xy_m_s, view.ground_ids,
                           view.radio_range_m, view.field_size_m, view.dt_s, view.radio_budget_bytes_s)


def _bits(decision) -> bytes:
    return np.asarray(decision.velocity_xy_m_s, dtype=np.float64).tobytes() + np.asarray(decision.genes).tobytes()


def test_a_uavs_decision_depends_on_its_own_observation_and_stream_only():
    state, views, obs = _captured()
    # the step exercises what could leak: broadcasts heard, payloads carrying tracks and a plan
    assert sum(o.n_neighbours for o in obs) >= len(obs)
    assert any(p is not None and p.plan_leader >= 0 for o in obs for p in o.neighbour_payloads)

    def alone(i):
        p = pickle.loads(state)[i]
        p.broadcast(views[i])
        return _bits(p.decide(obs[i]))

    for i in range(len(obs)):
        planners = pickle.loads(state)
        others = [j for j in range(len(obs)) if j != i]
        for j in others:
            planners[j].rng = np.random.default_rng(1000 + j)  # another stream
            planners[j].broadcast(_shifted(views[j], 7.0))  # other agents seen
        planners[i].broadcast(views[i])
        for j in others[: len(others) // 2]:
            planners[j].decide(make_observation(_shifted(views[j], 7.0), []))  # other broadcasts heard
        mine = _bits(planners[i].decide(obs[i]))
        for j in others[len(others) // 2 :]:
            planners[j].decide(make_observation(_shifted(views[j], 7.0), []))
        assert mine == alone(i), f"UAV {i}'s decision changed with what the other UAVs saw and drew"
        # and the perturbation did reach the others: their pictures hold other tracks than they would
        for j in others:
            reference = pickle.loads(state)[j]
            reference.broadcast(views[j])
            assert not np.array_equal(planners[j].picture.ground.xy, reference.picture.ground.xy)
