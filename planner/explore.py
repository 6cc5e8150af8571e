"""Where nobody has looked lately: a coarse grid of last-seen times, shared implicitly via UAV states.

A cell counts as seen at time t when a known UAV state (its own, or one relayed over the radio)
put a UAV within R of the cell's centre at t. The exploration value of a layout is

    E(layout) = sum over cells within R of any UAV of min(1, age_cell / tau_s)  /  cells per circle,

i.e. the number of fully stale radio circles the layout would look into (used by
``planner.layout_search.score_layouts``, which is given the grid itself, with weight ``w_explore``,
in agents per stale circle).
"""

from __future__ import annotations

import numpy as np

from planner._layout_kernels import explore_value


class SeenGrid:
    """Last-seen time per cell of a ``cell_m`` grid over the field (seconds; -inf = never)."""

    def __init__(self, field_m: float, cell_m: float, radio_m: float, tau_s: float) -> None:
        n = max(1, int(np.ceil(field_m / cell_m)))
        c = (np.arange(n) + 0.5) * field_m / n
        gx, gy = np.meshgrid(c, c, indexing="ij")
        self.centres = np.column_stack((gx.ravel(), gy.ravel()))
        self.last_s = np.full(len(self.centres), -np.inf)
        self.r2 = radio_m * radio_m
        self.tau_s = tau_s
        self.per_circle = max(np.pi * radio_m**2 / (field_m / n) ** 2, 1.0)
        self.staleness = np.ones(len(self.centres))

    def see(self, xy_m: np.ndarray, t_s: np.ndarray) -> None:
        """Mark the cells within R of each ``xy_m (k, 2)`` as seen at its time ``t_s (k,)``."""
        for p, t in zip(np.reshape(xy_m, (-1, 2)), np.ravel(t_s)):
            near = ((self.centres - p) ** 2).sum(axis=1) <= self.r2
            self.last_s[near] = np.maximum(self.last_s[near], t)

    def update(self, now_s: float) -> None:
        """Recompute each cell's staleness ``min(1, age / tau)`` at ``now_s``."""
        self.staleness = np.minimum(1.0, (now_s - self.last_s) / self.tau_s)

    def value(self, layouts: np.ndarray) -> np.ndarray:
        """``(P,)`` exploration value E of ``(P, U, 2)`` layouts (module doc; compiled, as the search reads it)."""
        return explore_value(np.ascontiguousarray(layouts, dtype=np.float64), self.centres, self.staleness,
                             float(self.r2), float(self.per_circle))
