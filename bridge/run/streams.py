"""The run's random streams, all spawned from the scenario's single seed.

``np.random.SeedSequence(seed)`` gives the children; their roles are fixed, so adding a UAV or a
link model never changes another component's draws.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RunStreams:
    """Independent random streams of one run, all spawned from the scenario's single seed."""

    ground_init: np.random.Generator
    ground_motion: np.random.Generator
    world_noise: np.random.Generator
    planners: tuple[np.random.Generator, ...]


def spawn_streams(seed: int, n_uavs: int) -> RunStreams:
    """Spawn the run's streams from ``np.random.SeedSequence(seed)``.

    The first four children are fixed roles, and the planners' streams hang off the fourth, so
    adding a UAV never changes the ground swarm's draws.
    """
    root = np.random.SeedSequence(seed)
    ground_init, ground_motion, world_noise, planners_root = root.spawn(4)
    return RunStreams(
        ground_init=np.random.default_rng(ground_init),
        ground_motion=np.random.default_rng(ground_motion),
        world_noise=np.random.default_rng(world_noise),
        planners=tuple(np.random.default_rng(s) for s in planners_root.spawn(n_uavs)),
    )


#: spawn_key of the sitl path's streams: the fifth child of the run's SeedSequence. spawn_streams
#: (above) uses the first four, so these never change the existing draws.
SITL_STREAMS_KEY = 4


@dataclass(frozen=True)
class WorldStreams:
    """Random streams of the world-side link models (ground telemetry, radio)."""

    ground_telemetry: np.random.Generator
    radio: np.random.Generator


def world_streams(seed: int) -> WorldStreams:
    """Streams for the ground telemetry and radio models, children of ``SeedSequence(seed)``'s 5th child."""
    root = np.random.SeedSequence(seed, spawn_key=(SITL_STREAMS_KEY,))
    g, r = root.spawn(2)
    return WorldStreams(np.random.default_rng(g), np.random.default_rng(r))
