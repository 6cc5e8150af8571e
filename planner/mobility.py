"""UAV mobility of the paper: five boids forces, weighted by the chromosome, at the gene's speed.

Chromosome layout (the paper's order): ``(s, W_GA, W_GC, W_AA, W_AC, W_AS)``

* ``s``     speed, m/s, in [0, 5] (0 = hover);
* ``W_GA``  air-ground alignment weight, [0, 0.5];
* ``W_GC``  air-ground cohesion weight, [0, 0.5];
* ``W_AA``  air-air alignment weight, [0, 0.5];
* ``W_AC``  air-air cohesion weight, [0, 0.5];
* ``W_AS``  air-air separation weight, [0.5, 2].

Forces on a UAV at P with velocity V (paper, "Modelling the UAVs"):

* air-air cohesion ``C_A = centroid(UAV neighbours within R) - P``,
* air-air alignment ``A_A = mean(UAV neighbour velocities) - V``,
* air-air separation ``S_A = sum over UAV neighbours closer than SD_A of (P - P_j)``,
* Eq. GACohesion ``C_AG = centroid(ground agents within R) - P``,
* Eq. GAAlignment ``A_AG = mean(ground agent velocities within R) - V``.

Eq. AirVelocity ``V(t) = V(t-1) + W_AC C_A + W_AA A_A + W_AS S_A + W_GC C_AG + W_GA A_AG``; the
speed gene then sets the magnitude, ``V <- s V / |V|`` (the paper calls s "the speed"; it does not
say how it enters, see docs/MODEL.md). Eq. AirPosition ``P(t) = P(t-1) + V(t) dt``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

GENE_NAMES = ("speed", "w_ground_alignment", "w_ground_cohesion", "w_air_alignment", "w_air_cohesion", "w_air_separation")
SPEED, W_GA, W_GC, W_AA, W_AC, W_AS = range(6)
#: The paper's gene ranges, ``(G, 2)`` rows of (low, high).
PAPER_BOUNDS = np.array([[0.0, 5.0], [0.0, 0.5], [0.0, 0.5], [0.0, 0.5], [0.0, 0.5], [0.5, 2.0]])


@njit(cache=True)
def _ground_pass(px, py, g_xy, g_vel, r2):
    """Sums over the ground agents within R of (px, py): positions, velocities, and their number."""
    gcx = 0.0
    gcy = 0.0
    gax = 0.0
    gay = 0.0
    ng = 0
    for j in range(g_xy.shape[0]):
        dx = g_xy[j, 0] - px
        dy = g_xy[j, 1] - py
        if dx * dx + dy * dy <= r2:
            gcx += g_xy[j, 0]
            gcy += g_xy[j, 1]
            gax += g_vel[j, 0]
            gay += g_vel[j, 1]
            ng += 1
    return gcx, gcy, gax, gay, ng


@njit(cache=True)
def _air_pass(px, py, n_xy, n_vel, r2, s2):
    """Sums over the UAV neighbours within R of (px, py), and the separation from those within SD_A."""
    acx = 0.0
    acy = 0.0
    aax = 0.0
    aay = 0.0
    sx = 0.0
    sy = 0.0
    na = 0
    for j in range(n_xy.shape[0]):
        dx = n_xy[j, 0] - px
        dy = n_xy[j, 1] - py
        d2 = dx * dx + dy * dy
        if d2 <= r2:
            acx += n_xy[j, 0]
            acy += n_xy[j, 1]
            aax += n_vel[j, 0]
            aay += n_vel[j, 1]
            na += 1
            if d2 < s2:
                sx -= dx
                sy -= dy
    return acx, acy, aax, aay, na, sx, sy


@njit(cache=True)
def _steer(px, py, vx, vy, genes, ground, air):
    """Eq. AirVelocity from the two passes' sums."""
    gcx, gcy, gax, gay, ng = ground
    acx, acy, aax, aay, na, sx, sy = air
    wx = vx
    wy = vy
    if ng > 0:
        wx += genes[2] * (gcx / ng - px) + genes[1] * (gax / ng - vx)
        wy += genes[2] * (gcy / ng - py) + genes[1] * (gay / ng - vy)
    if na > 0:
        wx += genes[4] * (acx / na - px) + genes[3] * (aax / na - vx)
        wy += genes[4] * (acy / na - py) + genes[3] * (aay / na - vy)
    wx += genes[5] * sx
    wy += genes[5] * sy
    norm = np.sqrt(wx * wx + wy * wy)
    if norm <= 1e-12:
        return 0.0, 0.0
    return genes[0] * wx / norm, genes[0] * wy / norm


@njit(cache=True)
def _velocity_one(px, py, vx, vy, genes, g_xy, g_vel, n_xy, n_vel, range_m, safe_m):
    """Eq. AirVelocity for one agent at (px, py), using only neighbours within range of it."""
    r2 = range_m * range_m
    return _steer(px, py, vx, vy, genes, _ground_pass(px, py, g_xy, g_vel, r2),
                  _air_pass(px, py, n_xy, n_vel, r2, safe_m * safe_m))


@njit(cache=True)
def _nbr_total(px, py, n_xy, n_cov, r2):
    """Sum of the broadcast coverages of the UAV neighbours within R of (px, py)."""
    total = 0
    for j in range(n_xy.shape[0]):
        dx = n_xy[j, 0] - px
        dy = n_xy[j, 1] - py
        if dx * dx + dy * dy <= r2:
            total += n_cov[j]
    return total


@njit(cache=True)
def _covered(px, py, g_xy, n_xy, n_cov, range_m, distinct):
    """N_G at (px, py): ground agents within R plus the coverage of UAV neighbours within R.

    With ``distinct`` the own term counts only agents that no one-hop neighbour already covers, so
    an agent seen by two UAVs counts once (the paper's formula counts it twice).
    """
    r2 = range_m * range_m
    nbr_total = _nbr_total(px, py, n_xy, n_cov, r2)
    own = 0
    for i in range(g_xy.shape[0]):
        dx = g_xy[i, 0] - px
        dy = g_xy[i, 1] - py
        if dx * dx + dy * dy <= r2:
            if distinct:
                shared = False
                for j in range(n_xy.shape[0]):
                    ex = n_xy[j, 0] - px
                    ey = n_xy[j, 1] - py
                    if ex * ex + ey * ey <= r2:
                        fx = g_xy[i, 0] - n_xy[j, 0]
                        fy = g_xy[i, 1] - n_xy[j, 1]
                        if fx * fx + fy * fy <= r2:
                            shared = True
                            break
                if shared:
                    continue
            own += 1
    return own + nbr_total


@njit(cache=True)
def shadow_step(pos, vel, genes, g_xy, g_vel, n_xy, n_vel, n_cov, range_m, safe_m, dt_s, distinct):
    """Score and move every shadow agent one step (the GA's inner loop).

    Args:
        pos, vel: ``(P, 2)`` shadow positions (m) and velocities (m/s); updated in place.
        genes: ``(P, 6)`` chromosomes.
        g_xy, g_vel: ``(k, 2)`` ground agents the UAV hears.
        n_xy, n_vel, n_cov: ``(m, 2)``, ``(m, 2)``, ``(m,)`` received neighbour broadcasts.
        range_m: R; safe_m: SD_A; dt_s: seconds per step.
        distinct: count an agent covered by several UAVs once.

    Returns:
        ``(P,)`` N_G of each shadow at its position *before* the move (the step's fitness term).
    """
    n_shadows = pos.shape[0]
    ng = np.empty(n_shadows)
    r2 = range_m * range_m
    s2 = safe_m * safe_m
    for p in range(n_shadows):
        px = pos[p, 0]
        py = pos[p, 1]
        # one pass over the agents serves the paper's count and the velocity (the same within-R test)
        ground = _ground_pass(px, py, g_xy, g_vel, r2)
        ng[p] = _covered(px, py, g_xy, n_xy, n_cov, range_m, distinct) if distinct else ground[4] + _nbr_total(
            px, py, n_xy, n_cov, r2)
        nvx, nvy = _steer(px, py, vel[p, 0], vel[p, 1], genes[p], ground, _air_pass(px, py, n_xy, n_vel, r2, s2))
        vel[p, 0] = nvx
        vel[p, 1] = nvy
        pos[p, 0] = px + nvx * dt_s
        pos[p, 1] = py + nvy * dt_s
    return ng


@njit(cache=True)
def shadow_step_and_command(pos, vel, genes, active, own_xy, own_vel, g_xy, g_vel, n_xy, n_vel, n_cov, range_m,
                            safe_m, dt_s, distinct, fitness):
    """:func:`shadow_step` added into ``fitness``, then the real UAV's velocity from chromosome
    ``active``, in one call.

    One compiled call per UAV step instead of two (the per-call dispatch cost is most of a small
    GA's step). ``own_xy``/``own_vel``: ``(2,)`` the UAV's position (m) and velocity (m/s). The
    command is :func:`uav_velocity` of ``genes[active]`` bit for bit; use it only when the population
    does not change between the shadows' step and the command (not at a window's end).

    Returns:
        ``(command, active_genes)``: the ``(2,)`` velocity (m/s) and a copy of ``genes[active]``;
        ``fitness (P,)`` has had :func:`shadow_step`'s counts added, as ``fitness += ng`` would.
    """
    ng = shadow_step(pos, vel, genes, g_xy, g_vel, n_xy, n_vel, n_cov, range_m, safe_m, dt_s, distinct)
    for p in range(fitness.shape[0]):
        fitness[p] += ng[p]
    cmd = np.empty(2)
    cmd[0], cmd[1] = _velocity_one(own_xy[0], own_xy[1], own_vel[0], own_vel[1], genes[active], g_xy, g_vel,
                                   n_xy, n_vel, range_m, safe_m)
    return cmd, genes[active].copy()


@njit(cache=True)
def predicted_coverage(pos, vel, g_xy, g_vel, n_xy, n_vel, n_cov, range_m, horizon_s, field_m, distinct):
    """N_G(t + t') for every shadow by constant-velocity extrapolation of everyone over ``horizon_s``.

    Ground agents are kept inside the field (clipped); neighbours keep their broadcast coverage.
    """
    k = g_xy.shape[0]
    g_pred = np.empty((k, 2))
    for i in range(k):
        for c in range(2):
            g_pred[i, c] = min(max(g_xy[i, c] + g_vel[i, c] * horizon_s, 0.0), field_m)
    m = n_xy.shape[0]
    n_pred = np.empty((m, 2))
    for j in range(m):
        for c in range(2):
            n_pred[j, c] = n_xy[j, c] + n_vel[j, c] * horizon_s
    out = np.empty(pos.shape[0])
    for p in range(pos.shape[0]):
        out[p] = _covered(pos[p, 0] + vel[p, 0] * horizon_s, pos[p, 1] + vel[p, 1] * horizon_s,
                          g_pred, n_pred, n_cov, range_m, distinct)
    return out


def uav_velocity(
    position_xy_m: np.ndarray,
    velocity_xy_m_s: np.ndarray,
    genes: np.ndarray,
    ground_xy_m: np.ndarray,
    ground_velocity_xy_m_s: np.ndarray,
    neighbours_xy_m: np.ndarray,
    neighbours_velocity_xy_m_s: np.ndarray,
    range_m: float,
    safe_distance_m: float,
) -> np.ndarray:
    """Eq. AirVelocity for one UAV: the ``(2,)`` velocity (m/s) its chromosome commands.

    Only ground agents and UAV neighbours within ``range_m`` of ``position_xy_m`` act on it.
    """
    vx, vy = _velocity_one(
        float(position_xy_m[0]), float(position_xy_m[1]),
        float(velocity_xy_m_s[0]), float(velocity_xy_m_s[1]),
        np.ascontiguousarray(genes, dtype=np.float64),
        _as2(ground_xy_m), _as2(ground_velocity_xy_m_s),
        _as2(neighbours_xy_m), _as2(neighbours_velocity_xy_m_s),
        float(range_m), float(safe_distance_m),
    )
    return np.array([vx, vy])


def _as2(a) -> np.ndarray:
    if type(a) is np.ndarray and a.dtype == np.float64 and a.ndim == 2 and a.shape[1] == 2 and a.flags.c_contiguous:
        return a  # the usual case (a view's frozen arrays): no conversion call on the hot path
    return np.ascontiguousarray(np.reshape(a, (-1, 2)), dtype=np.float64)
