"""Compiled inner loops of the ground model (numba). Pure functions on arrays, no state.

Why numba: the neighbour search must hold 10,000 agents at 20 steps/s on one core; a cell grid in
compiled code does it in a few milliseconds, while numpy broadcasting is O(N^2) in memory.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _build_grid(pos, cell_m, n_cells):
    """Counting sort of agents by cell. Returns (order, cell_start) with cell_start of size n_cells^2+1."""
    n = pos.shape[0]
    cell_of = np.empty(n, dtype=np.int64)
    counts = np.zeros(n_cells * n_cells + 1, dtype=np.int64)
    for i in range(n):
        cx = int(pos[i, 0] / cell_m)
        cy = int(pos[i, 1] / cell_m)
        cx = min(max(cx, 0), n_cells - 1)
        cy = min(max(cy, 0), n_cells - 1)
        c = cx * n_cells + cy
        cell_of[i] = c
        counts[c + 1] += 1
    for c in range(n_cells * n_cells):
        counts[c + 1] += counts[c]
    order = np.empty(n, dtype=np.int64)
    fill = counts[:-1].copy()
    for i in range(n):
        c = cell_of[i]
        order[fill[c]] = i
        fill[c] += 1
    return order, counts


@njit(cache=True)
def grid_boids_forces(pos, vel, vision_m, safe_m, cos_half_angle, full_circle, cell_m, field_m):
    """Cohesion, alignment and separation for every agent using a uniform cell grid.

    Each agent's neighbours are summed cell by cell (x-major, then y) and, within a cell, in index
    order, so the sums are the same floating-point operations in the same order whatever the
    memory layout. For speed the agents are first copied into that cell order: a cell's members,
    and the three cells of one grid column, are then one contiguous run of memory instead of nine
    scattered cells, and the agents are visited cell by cell (at 10,000 agents the scattered reads
    cost about a third of the pass).

    Args:
        pos, vel: (N, 2) float64 positions (m) and velocities (m/s).
        vision_m: neighbourhood radius for cohesion/alignment (0 disables them).
        safe_m: separation radius SD_G.
        cos_half_angle: cosine of half the vision angle; ignored when full_circle.
        full_circle: True for a 360 degree field of view.
        cell_m: grid cell size, >= max(vision_m, safe_m).
        field_m: field side, metres.

    Returns:
        (C, A, S), each (N, 2).
    """
    n = pos.shape[0]
    cohesion = np.zeros((n, 2))
    alignment = np.zeros((n, 2))
    separation = np.zeros((n, 2))
    if n == 0:
        return cohesion, alignment, separation
    # Cells may be larger than the radius (still correct); capping them bounds the grid's memory.
    cell_m = max(cell_m, field_m / 1024.0)
    n_cells = max(1, int(np.ceil(field_m / cell_m)))
    order, start = _build_grid(pos, cell_m, n_cells)
    sp = np.empty((n, 2))  # positions and velocities in cell order (stable: index order within a cell)
    sv = np.empty((n, 2))
    for k in range(n):
        j = order[k]
        sp[k, 0], sp[k, 1] = pos[j, 0], pos[j, 1]
        sv[k, 0], sv[k, 1] = vel[j, 0], vel[j, 1]
    vision2 = vision_m * vision_m
    safe2 = safe_m * safe_m
    for ki in range(n):
        i = order[ki]
        px = sp[ki, 0]
        py = sp[ki, 1]
        vx = sv[ki, 0]
        vy = sv[ki, 1]
        speed = np.sqrt(vx * vx + vy * vy)
        cx = min(max(int(px / cell_m), 0), n_cells - 1)
        cy = min(max(int(py / cell_m), 0), n_cells - 1)
        sum_px = 0.0
        sum_py = 0.0
        sum_vx = 0.0
        sum_vy = 0.0
        count = 0
        sep_x = 0.0
        sep_y = 0.0
        y_lo, y_hi = max(cy - 1, 0), min(cy + 2, n_cells)
        for gx in range(max(cx - 1, 0), min(cx + 2, n_cells)):
            # cells (gx, y_lo) .. (gx, y_hi - 1) are consecutive in cell order: one run
            for k in range(start[gx * n_cells + y_lo], start[gx * n_cells + y_hi]):
                if k == ki:
                    continue
                qx = sp[k, 0]
                qy = sp[k, 1]
                dx = qx - px
                dy = qy - py
                d2 = dx * dx + dy * dy
                if d2 < safe2:
                    sep_x -= dx
                    sep_y -= dy
                if d2 < vision2:
                    visible = True
                    if not full_circle and speed > 1e-12:
                        visible = (dx * vx + dy * vy) >= cos_half_angle * np.sqrt(d2) * speed
                    if visible:
                        sum_px += qx
                        sum_py += qy
                        sum_vx += sv[k, 0]
                        sum_vy += sv[k, 1]
                        count += 1
        if count > 0:
            cohesion[i, 0] = sum_px / count - px
            cohesion[i, 1] = sum_py / count - py
            alignment[i, 0] = sum_vx / count - vx
            alignment[i, 1] = sum_vy / count - vy
        separation[i, 0] = sep_x
        separation[i, 1] = sep_y
    return cohesion, alignment, separation


@njit(cache=True)
def boids_move(pos, vel, cohesion, alignment, separation, w_c, w_a, w_s, max_speed, dt_s, field_m):
    """Eq. GroundVelocity, the speed limit and Eq. Position with bounce-back, fused per agent.

    The same floating-point operations, in the same order, as ``boids.boids_velocity`` followed by
    ``boids.integrate`` in numpy (tests/groundsim/test_groundsim.py checks they agree bit for bit); one pass
    instead of a dozen temporary arrays, the ground model's main cost at 100 agents.

    Returns:
        ``(new_pos, new_vel)``, each ``(N, 2)``.
    """
    n = pos.shape[0]
    p_out = np.empty((n, 2))
    v_out = np.empty((n, 2))
    for i in range(n):
        vx = vel[i, 0] + w_c * cohesion[i, 0] + w_a * alignment[i, 0] + w_s * separation[i, 0]
        vy = vel[i, 1] + w_c * cohesion[i, 1] + w_a * alignment[i, 1] + w_s * separation[i, 1]
        speed = np.hypot(vx, vy)
        if speed > max_speed:
            k = max_speed / speed
            vx *= k
            vy *= k
        _bounce(i, pos[i, 0] + vx * dt_s, vx, 0, field_m, p_out, v_out)
        _bounce(i, pos[i, 1] + vy * dt_s, vy, 1, field_m, p_out, v_out)
    return p_out, v_out


@njit(cache=True, inline="always")
def _bounce(i, p, v, axis, field_m, p_out, v_out):
    low = p < 0.0
    high = p > field_m
    if low:
        p = -p
    if high:
        p = 2.0 * field_m - p
    if low or high:
        v = -v
    p_out[i, axis] = min(max(p, 0.0), field_m)
    v_out[i, axis] = v


@njit(cache=True)
def hearing_kernel(ground_xy, centres_xy, range_m):
    """``(U, N)`` bool, ``dx*dx + dy*dy <= r*r`` (groundsim.telemetry.hearing, the same arithmetic)."""
    u, n = centres_xy.shape[0], ground_xy.shape[0]
    r2 = range_m * range_m
    out = np.empty((u, n), dtype=np.bool_)
    for i in range(u):
        cx, cy = centres_xy[i, 0], centres_xy[i, 1]
        for j in range(n):
            dx = ground_xy[j, 0] - cx
            dy = ground_xy[j, 1] - cy
            out[i, j] = dx * dx + dy * dy <= r2
    return out
