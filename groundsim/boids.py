"""Ground agents of the paper: classic boids and random walkers on a square field.

State is struct-of-arrays: positions and velocities are ``(N, 2)`` float64 arrays in field
coordinates (x north, y east, metres from the south-west corner). One step is two-phase: every
force is computed from a frozen snapshot of the state, then all agents integrate together, so the
result does not depend on agent order.

Paper equations (Leu & Tang, "Modelling the Ground Agents"):

* Eq. GroundVelocity: ``V(t) = V(t-1) + W_C C(t) + W_A A(t) + W_S S(t)``
  -> :func:`boids_velocity`
* Eq. Position: ``P(t) = P(t-1) + V(t)`` (one step is ``dt_s`` seconds; the paper's ``dt`` is 1)
  -> :func:`integrate`

The force definitions follow Conrad Parker's boids pseudocode, whose weights (0.01, 0.125, 1) the
paper's Table "scenarios" uses: cohesion ``C = centroid(neighbours) - P``, alignment
``A = mean(neighbour velocities) - V``, separation ``S = sum over neighbours closer than the safe
distance of (P - P_j)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from groundsim import _kernels
from groundsim.checks import check_fields

GROUND_MODELS = ("boids", "random_walk")
NEIGHBOURHOODS = ("vision", "global")


@dataclass(frozen=True)
class GroundParams:
    """Parameters of the ground swarm. Distances in metres, speeds in m/s, angles in degrees.

    Attributes:
        n_agents: number of ground agents N.
        field_size_m: side of the square field (the paper: 1000).
        model: ``"boids"`` (classic boids) or ``"random_walk"`` (separation only, random turns).
        neighbourhood: ``"vision"``: cohesion and alignment act over agents within
            ``vision_distance_m`` and ``vision_angle_deg`` (the paper's text, v_d = 30);
            ``"global"``: over all other agents (Parker's pseudocode, where the weights come from).
        vision_distance_m: v_d, the neighbourhood radius for the vision reading.
        vision_angle_deg: v_alpha, the full field of view centred on the heading (360 = all round).
        cohesion_weight, alignment_weight, separation_weight: W_C, W_A, W_S.
        safe_distance_m: SD_G; separation acts on neighbours closer than this.
        max_speed_m_s: speed limit applied after the velocity update (the paper leaves it open).
        random_walk_turn_deg: random walkers turn by U(-turn, +turn) degrees each step.
        dt_s: seconds per step.

    ``metadata`` holds the config schema (ranges, choices); ``config: False`` marks fields that a
    scenario sets from its top level rather than the ``ground:`` section.
    """

    n_agents: int = field(default=100, metadata={"min": 1, "max": 1_000_000})
    field_size_m: float = field(default=1000.0, metadata={"config": False})
    model: str = field(default="boids", metadata={"choices": GROUND_MODELS})
    neighbourhood: str = field(default="vision", metadata={"choices": NEIGHBOURHOODS})
    vision_distance_m: float = field(default=30.0, metadata={"min": 0.0})
    vision_angle_deg: float = field(default=360.0, metadata={"min": 0.0, "max": 360.0})
    cohesion_weight: float = field(default=0.01, metadata={"min": 0.0})
    alignment_weight: float = field(default=0.125, metadata={"min": 0.0})
    separation_weight: float = field(default=1.0, metadata={"min": 0.0})
    safe_distance_m: float = field(default=10.0, metadata={"min": 0.0})
    max_speed_m_s: float = field(default=1.0, metadata={"min": 0.0})
    random_walk_turn_deg: float = field(default=30.0, metadata={"min": 0.0, "max": 180.0})
    dt_s: float = field(default=1.0, metadata={"config": False})

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class GroundState:
    """Ground swarm state: ``position_m`` and ``velocity_m_s``, both ``(N, 2)`` float64."""

    position_m: np.ndarray
    velocity_m_s: np.ndarray


def initial_state(params: GroundParams, rng: np.random.Generator) -> GroundState:
    """Uniform random positions on the field and random headings at the speed limit.

    Args:
        params: ground parameters.
        rng: the only source of randomness.

    Returns:
        A :class:`GroundState` with ``(N, 2)`` arrays.
    """
    n = params.n_agents
    position = rng.uniform(0.0, params.field_size_m, size=(n, 2))
    heading = rng.uniform(0.0, 2.0 * np.pi, size=n)
    velocity = params.max_speed_m_s * np.column_stack((np.cos(heading), np.sin(heading)))
    return GroundState(position, velocity)


def boids_forces(
    position_m: np.ndarray, velocity_m_s: np.ndarray, params: GroundParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cohesion C, alignment A and separation S for every agent, from one snapshot.

    Uses a cell grid (compiled), so the cost is O(N * neighbours), not O(N^2).

    Args:
        position_m: ``(N, 2)`` positions, metres.
        velocity_m_s: ``(N, 2)`` velocities, m/s.
        params: ground parameters (neighbourhood reading, v_d, v_alpha, SD_G).

    Returns:
        ``(C, A, S)``, each ``(N, 2)``. An agent with no neighbour gets zero C and A.
    """
    pos = np.ascontiguousarray(position_m, dtype=np.float64)
    vel = np.ascontiguousarray(velocity_m_s, dtype=np.float64)
    cos_half_angle = float(np.cos(np.deg2rad(min(params.vision_angle_deg, 360.0)) / 2.0))
    full_circle = params.vision_angle_deg >= 360.0
    if params.neighbourhood == "vision":
        radius = max(params.vision_distance_m, params.safe_distance_m)
        return _kernels.grid_boids_forces(
            pos, vel, params.vision_distance_m, params.safe_distance_m,
            cos_half_angle, full_circle, radius, params.field_size_m,
        )
    cohesion, alignment = _global_cohesion_alignment(pos, vel)
    _, _, separation = _kernels.grid_boids_forces(
        pos, vel, 0.0, params.safe_distance_m, 1.0, True, params.safe_distance_m, params.field_size_m,
    )
    return cohesion, alignment, separation


def _global_cohesion_alignment(pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Parker's rules 1 and 3 over all *other* boids, in O(N) with running sums."""
    n = pos.shape[0]
    if n < 2:
        return np.zeros_like(pos), np.zeros_like(vel)
    centroid_others = (pos.sum(axis=0) - pos) / (n - 1)
    mean_vel_others = (vel.sum(axis=0) - vel) / (n - 1)
    return centroid_others - pos, mean_vel_others - vel


def boids_velocity(
    velocity_m_s: np.ndarray,
    cohesion: np.ndarray,
    alignment: np.ndarray,
    separation: np.ndarray,
    params: GroundParams,
) -> np.ndarray:
    """Eq. GroundVelocity, then the speed limit: ``V + W_C C + W_A A + W_S S`` clipped to max speed."""
    v = (
        velocity_m_s
        + params.cohesion_weight * cohesion
        + params.alignment_weight * alignment
        + params.separation_weight * separation
    )
    return _limit_speed(v, params.max_speed_m_s)


def random_walk_velocity(
    velocity_m_s: np.ndarray,
    separation: np.ndarray,
    params: GroundParams,
    rng: np.random.Generator,
) -> np.ndarray:
    """Random walk: turn the heading by U(-turn, turn), add ``W_S S``, move at the speed limit.

    Cohesion and alignment are absent (the paper: "a random walk equates with a swarm in which the
    cohesion and alignment forces do not exist"); separation is kept.
    """
    n = velocity_m_s.shape[0]
    turn = np.deg2rad(params.random_walk_turn_deg) * rng.uniform(-1.0, 1.0, size=n)
    heading = np.arctan2(velocity_m_s[:, 1], velocity_m_s[:, 0]) + turn
    direction = np.column_stack((np.cos(heading), np.sin(heading)))
    v = direction * params.max_speed_m_s + params.separation_weight * separation
    speed = np.hypot(v[:, 0], v[:, 1])
    # Walkers keep a constant speed; a zero vector (separation cancelling the step) keeps heading.
    safe = speed > 1e-12
    v[safe] *= (params.max_speed_m_s / speed[safe])[:, None]
    v[~safe] = direction[~safe] * params.max_speed_m_s
    return v


def _limit_speed(v: np.ndarray, max_speed: float) -> np.ndarray:
    speed = np.hypot(v[:, 0], v[:, 1])
    over = speed > max_speed
    if np.any(over):
        v = v.copy()
        v[over] *= (max_speed / speed[over])[:, None]
    return v


def integrate(
    position_m: np.ndarray, velocity_m_s: np.ndarray, dt_s: float, field_size_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. Position with the bounce-back boundary: ``P + V dt``, reflected off the field edges.

    An agent that would leave the field is mirrored back inside and the velocity component normal
    to that edge flips sign (the paper's "bounce-back boundary condition").
    """
    p = position_m + velocity_m_s * dt_s
    v = velocity_m_s.copy()
    low = p < 0.0
    high = p > field_size_m
    p = np.where(low, -p, p)
    p = np.where(high, 2.0 * field_size_m - p, p)
    v = np.where(low | high, -v, v)
    # A step longer than the field (never with the defaults) could still land outside: clamp.
    np.clip(p, 0.0, field_size_m, out=p)
    return p, v


def step(state: GroundState, params: GroundParams, rng: np.random.Generator) -> GroundState:
    """Advance the ground swarm by one step (two-phase: forces from a snapshot, then integrate).

    Args:
        state: current state; not modified.
        params: ground parameters.
        rng: randomness for the random walk (unused, and not drawn from, for boids).

    Returns:
        The next :class:`GroundState`.
    """
    cohesion, alignment, separation = boids_forces(state.position_m, state.velocity_m_s, params)
    if params.model == "boids":
        # boids_velocity then integrate, fused (bit-identical; _kernels.boids_move)
        p, v = _kernels.boids_move(
            np.ascontiguousarray(state.position_m, dtype=np.float64),
            np.ascontiguousarray(state.velocity_m_s, dtype=np.float64), cohesion, alignment, separation,
            params.cohesion_weight, params.alignment_weight, params.separation_weight, params.max_speed_m_s,
            params.dt_s, params.field_size_m,
        )
        return GroundState(p, v)
    v = random_walk_velocity(state.velocity_m_s, separation, params, rng)
    p, v = integrate(state.position_m, v, params.dt_s, params.field_size_m)
    return replace(state, position_m=p, velocity_m_s=v)


def boids_forces_bruteforce(
    position_m: np.ndarray, velocity_m_s: np.ndarray, params: GroundParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """O(N^2) reference for :func:`boids_forces`, used by tests; same semantics, plain numpy."""
    pos = np.asarray(position_m, dtype=np.float64)
    vel = np.asarray(velocity_m_s, dtype=np.float64)
    n = pos.shape[0]
    diff = pos[None, :, :] - pos[:, None, :]  # diff[i, j] = P_j - P_i
    dist2 = np.einsum("ijk,ijk->ij", diff, diff)
    not_self = ~np.eye(n, dtype=bool)
    close = (dist2 < params.safe_distance_m**2) & not_self
    separation = -(diff * close[:, :, None]).sum(axis=1)
    if params.neighbourhood == "global":
        cohesion, alignment = _global_cohesion_alignment(pos, vel)
        return cohesion, alignment, separation
    visible = (dist2 < params.vision_distance_m**2) & not_self
    if params.vision_angle_deg < 360.0:
        cos_half = np.cos(np.deg2rad(params.vision_angle_deg) / 2.0)
        speed = np.hypot(vel[:, 0], vel[:, 1])
        dot = np.einsum("ijk,ik->ij", diff, vel)
        norm = np.sqrt(dist2) * speed[:, None]
        # An agent at rest sees all round; otherwise the bearing must be within the half-angle.
        in_cone = (speed[:, None] <= 1e-12) | (dot >= cos_half * norm)
        visible &= in_cone
    count = visible.sum(axis=1)
    has = count > 0
    cohesion = np.zeros_like(pos)
    alignment = np.zeros_like(vel)
    sum_pos = visible.astype(float) @ pos
    sum_vel = visible.astype(float) @ vel
    cohesion[has] = sum_pos[has] / count[has, None] - pos[has]
    alignment[has] = sum_vel[has] / count[has, None] - vel[has]
    return cohesion, alignment, separation
