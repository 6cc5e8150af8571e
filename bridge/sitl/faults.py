"""Faults injected into a sitl run (tests and fault drills): which UAV, at which mission step."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from bridge.sitl.vehicle.client import drive


@dataclass
class Faults:
    """Faults to inject (tests): step -> list of UAV ids.

    Attributes:
        kill_planner: planner of UAV i killed (links closed) at this step...
        restart_planner: ...and a fresh one started at this step (same seed stream, new tracker).
        drop_link: UAV i's autopilot link closed at this step and reconnected at the next.
        lose_uav: UAV i lost for good at this step (its planner stops, the vehicle is left to its
            failsafe; it no longer relays in the metrics).
        setpoint_gap: UAV i's setpoints stop for ``gap_s`` seconds of the clock from this step (its
            planner lives on): longer than PX4's offboard-loss timeout (1 s), PX4 leaves OFFBOARD.
        kill_autopilot: UAV i's launched SITL process killed (SIGKILL) at this step (``--ardupilot``/``--px4``).
        stall: step -> wall seconds the step loop is busy before that step (a planner's first
            call loading its kernels, a disk that stalls), every vehicle flying on in real time.
    """

    kill_planner: dict[int, list[int]] = field(default_factory=dict)
    restart_planner: dict[int, list[int]] = field(default_factory=dict)
    drop_link: dict[int, list[int]] = field(default_factory=dict)
    lose_uav: dict[int, list[int]] = field(default_factory=dict)
    setpoint_gap: dict[int, list[int]] = field(default_factory=dict)
    gap_s: float = 3.0
    kill_autopilot: dict[int, list[int]] = field(default_factory=dict)
    stall: dict[int, float] = field(default_factory=dict)


def apply_faults(run, t: int) -> None:
    """Inject ``run.faults`` scheduled at step ``t`` into a :class:`bridge.sitl.engine.SitlRun`.

    ``lose_uav`` is a UAV gone (shot down, crashed): nothing of it is reached again, unlike a UAV
    the watchdog loses (bridge/sitl/lost.py)."""
    f = run.faults
    if t in f.stall:
        run.events.append(f"step {t}: the step loop stalls for {f.stall[t]:g} wall s")
        time.sleep(f.stall[t])
    for i in f.lose_uav.get(t, []):
        if run.remote is not None and i in run.external_ids:
            run.remote.step = t
            run.remote.kill(i, "lost with its UAV")
    for i in [i for i in f.kill_planner.get(t, []) if i not in run.external_ids]:
        run.events.append(f"step {t}: planner {i} killed")
        run.nodes[i].close()
        run.nodes[i] = None
    for i in [i for i in f.restart_planner.get(t, []) if i not in run.external_ids]:
        run.events.append(f"step {t}: planner {i} restarted")
        rng = np.random.default_rng(np.random.SeedSequence(run.sc.seed, spawn_key=(5, i, t)))
        run.nodes[i] = run.new_node(i, rng)
        run.prepare([i])
    for i in [i for i in f.drop_link.get(t, []) if i not in run.external_ids]:
        node = run.nodes[i]
        if node is None:
            continue
        run.events.append(f"step {t}: autopilot link {i} dropped and reconnected")
        node.client.link.close()
        run.tick(0.0)
        old, node.client = node.client, run.connect_autopilot(i)
        node.client.adopt_setpoints(old)  # the same vehicle: its setpoint stream goes on
        node.client.send_heartbeat()
        drive([node.client.prepare()], run.tick)
    for i in f.setpoint_gap.get(t, []):
        if run.nodes[i] is not None:
            run.events.append(f"step {t}: UAV {i}'s setpoints stop for {f.gap_s:g} s")
            run.nodes[i].client.mute_setpoints(run.now() + f.gap_s)
    for i in f.kill_autopilot.get(t, []):
        run.events.append(f"step {t}: UAV {i}'s autopilot process killed")
        run.autopilots.kill(i)
    for i in f.lose_uav.get(t, []):
        run.events.append(f"step {t}: UAV {i} lost")
        if run.nodes[i] is not None:
            run.nodes[i].close()
            run.nodes[i] = None
        run.alive[i] = False
