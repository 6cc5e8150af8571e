"""survnet's own planner: a receding-horizon relay that keeps the airborne network connected.

Why not the paper's GA: in quick tests UAVs that never move beat it. Two causes, both measurable
(docs/RESULTS.md): its fitness counts an agent covered by two UAVs twice, which pays UAVs to stack;
and the speed gene makes a UAV always move at speed s, so it drifts off good positions and breaks
links. This planner keeps what works in the paper's idea (each UAV optimizes its own local,
one-hop objective; no central coordinator) and fixes those two causes:

* objective: ground agents it would cover that no one-hop neighbour covers (each agent once),
  plus the coverage its one-hop neighbours broadcast (the value of staying linked);
* constraint: an existing UAV-UAV link is never stretched past R, and a link longer than
  ``R - link_margin_m`` costs ``slack_weight`` per metre, so linked UAVs keep slack for each other
  to move (neighbours are extrapolated from their broadcast velocity);
* candidates: hover plus ``n_headings`` directions at each of ``speeds_m_s``, each scored at
  ``horizon_s`` ahead with the ground agents extrapolated at constant velocity; ties go to the
  slowest candidate, so a UAV with nothing to gain hovers (it is then the static baseline);
* it stays over the field: candidates that would leave it are discarded.

Only the :class:`~planner.types.Observation` is used: heard ground agents and received broadcasts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from groundsim.checks import check_fields
from planner.types import Decision, LocalView, Observation, UavBroadcast, coverage_broadcast


@dataclass(frozen=True)
class RelayParams:
    """Settings of the relay planner (metres, seconds, m/s).

    Attributes:
        speeds_m_s: candidate speeds (besides hover).
        n_headings: candidate directions per speed, evenly spaced.
        horizon_s: how far ahead each candidate is scored.
        link_margin_m: existing UAV-UAV links are kept shorter than R minus this.
        link_weight: weight of the neighbours' broadcast coverage in the objective.
        slack_weight: penalty per metre an existing link is longer than ``R - link_margin_m``
            (agents per metre), so neighbours keep slack for each other to move.
        min_gain: a move must beat hovering by at least this much (agents), so noise in the
            ground agents' predicted positions does not make the UAV wander.
    """

    speeds_m_s: tuple[float, ...] = field(default=(1.0, 2.5, 5.0), metadata={"min": 0.0})
    n_headings: int = field(default=16, metadata={"min": 1, "max": 360})
    horizon_s: float = field(default=5.0, metadata={"min": 0.0})
    link_margin_m: float = field(default=15.0, metadata={"min": 0.0})
    link_weight: float = field(default=1.0, metadata={"min": 0.0})
    slack_weight: float = field(default=0.05, metadata={"min": 0.0})
    min_gain: float = field(default=0.0, metadata={"min": 0.0})

    def __post_init__(self) -> None:
        check_fields(self)


def candidate_velocities(params: RelayParams) -> np.ndarray:
    """``(1 + S*H, 2)`` candidate velocities, m/s: hover first, then each speed at each heading."""
    heading = 2.0 * np.pi * np.arange(params.n_headings) / params.n_headings
    unit = np.column_stack((np.cos(heading), np.sin(heading)))
    rows = [np.zeros((1, 2))] + [s * unit for s in params.speeds_m_s if s > 0]
    return np.vstack(rows)


@njit(cache=True)
def relay_scores(pos, cands, horizon_s, g_xy, g_vel, n_xy, n_vel, n_cov, range_m, margin_m, link_weight,
                 slack_weight, field_m):
    """Score each candidate velocity; infeasible ones (link broken, off the field) get -inf.

    Args:
        pos: ``(2,)`` own position, m. cands: ``(C, 2)`` velocities, m/s.
        g_xy, g_vel: ``(k, 2)`` heard ground agents. n_xy, n_vel, n_cov: neighbour broadcasts.
        range_m: R. margin_m: link margin. link_weight: weight of linked neighbours' coverage.
        field_m: field side (candidates must stay within [0, field_m]^2).

    Returns:
        ``(C,)`` scores.
    """
    r2 = range_m * range_m
    k = g_xy.shape[0]
    m = n_xy.shape[0]
    g_pred = np.empty((k, 2))
    for i in range(k):
        g_pred[i, 0] = g_xy[i, 0] + g_vel[i, 0] * horizon_s
        g_pred[i, 1] = g_xy[i, 1] + g_vel[i, 1] * horizon_s
    n_pred = np.empty((m, 2))
    now_d = np.empty(m)
    for j in range(m):
        n_pred[j, 0] = n_xy[j, 0] + n_vel[j, 0] * horizon_s
        n_pred[j, 1] = n_xy[j, 1] + n_vel[j, 1] * horizon_s
        now_d[j] = np.sqrt((n_xy[j, 0] - pos[0]) ** 2 + (n_xy[j, 1] - pos[1]) ** 2)
    # Neighbours covering an agent: only neighbours we stay linked to can relay for us.
    scores = np.empty(cands.shape[0])
    for c in range(cands.shape[0]):
        qx = pos[0] + cands[c, 0] * horizon_s
        qy = pos[1] + cands[c, 1] * horizon_s
        if qx < 0.0 or qy < 0.0 or qx > field_m or qy > field_m:
            scores[c] = -np.inf
            continue
        feasible = True
        linked_cov = 0.0
        stretch = 0.0
        for j in range(m):
            d = np.sqrt((n_pred[j, 0] - qx) ** 2 + (n_pred[j, 1] - qy) ** 2)
            if now_d[j] <= range_m:
                # An existing link is never broken, and pays for lacking slack.
                if d > max(range_m, now_d[j]) + 1e-9:
                    feasible = False
                    break
                stretch += max(0.0, d - (range_m - margin_m))
            if d <= range_m:
                linked_cov += n_cov[j]
        if not feasible:
            scores[c] = -np.inf
            continue
        own = 0
        for i in range(k):
            dx = g_pred[i, 0] - qx
            dy = g_pred[i, 1] - qy
            if dx * dx + dy * dy <= r2:
                shared = False
                for j in range(m):
                    ex = g_pred[i, 0] - n_pred[j, 0]
                    ey = g_pred[i, 1] - n_pred[j, 1]
                    if ex * ex + ey * ey <= r2:
                        shared = True
                        break
                if not shared:
                    own += 1
        speed = np.sqrt(cands[c, 0] ** 2 + cands[c, 1] ** 2)
        # Ties go to the slowest candidate: never move for nothing.
        scores[c] = own + link_weight * linked_cov - slack_weight * stretch - 1e-6 * speed
    return scores


class RelayPlanner:
    """One UAV's relay planner (deterministic: draws nothing from its rng)."""

    def __init__(self, params: RelayParams) -> None:
        self.params = params
        self._cands = candidate_velocities(params)

    def broadcast(self, view: LocalView) -> UavBroadcast:
        """Own position, velocity and coverage."""
        return coverage_broadcast(view)

    def decide(self, obs: Observation) -> Decision:
        """The best feasible candidate velocity; hover if none is feasible."""
        v = obs.local
        scores = relay_scores(
            np.ascontiguousarray(v.position_xy_m), self._cands, self.params.horizon_s,
            np.ascontiguousarray(v.ground_xy_m), np.ascontiguousarray(v.ground_velocity_xy_m_s),
            np.ascontiguousarray(obs.neighbours_xy_m), np.ascontiguousarray(obs.neighbours_velocity_xy_m_s),
            np.ascontiguousarray(obs.neighbours_coverage, dtype=np.float64),
            v.radio_range_m, self.params.link_margin_m, self.params.link_weight, self.params.slack_weight,
            v.field_size_m,
        )
        best = int(np.argmax(scores))
        if np.isfinite(scores[0]) and scores[best] - scores[0] < self.params.min_gain:
            best = 0  # hover (candidate 0) unless a move clearly pays
        velocity = self._cands[best].copy() if np.isfinite(scores[best]) else np.zeros(2)
        return Decision(velocity_xy_m_s=velocity, genes=np.array([float(np.hypot(*velocity))]))
