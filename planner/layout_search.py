"""Whole-layout search scored by the exact survivability metric, shared by `swarm-ga` and `oracle`.

Pure functions over arrays with an explicit rng (no I/O, no world). The ground picture a search is
scored on is a list of :class:`Snapshot` (ground positions predicted at a few times ahead, with
their ground-only clusters), so the score of a layout is the exact metric of
:mod:`groundsim.layout_eval`, averaged over the horizon:

    S(layout) = mean_h [ largest_h - w_components * components_h + w_coverage * coverage_h
                         + w_lost * lost_covered_h ] + w_explore * explore(layout) - w_move * travel_m

Layout genomes are flattened ``(P, 2G)`` arrays (x0, y0, x1, y1, ...) of the G free UAVs; UAVs not in
the genome hold fixed positions. Breeding reuses the GA operators of :mod:`planner.ga` plus a
"jump" mutation that moves one UAV onto a ground cluster (the search's only domain knowledge).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from groundsim.checks import check_fields
from groundsim.layout_eval import evaluate_layouts, ground_clusters, uav_links, uav_links_bridged
from planner.ga import next_generation


def _check_horizons(h) -> str | None:
    if len(h) == 0 or not all(isinstance(x, (int, float)) and math.isfinite(x) and x >= 0.0 for x in h):
        return f"expected one or more finite horizons >= 0 s, got {list(h)}"
    return None


@dataclass(frozen=True)
class SearchParams:
    """Settings of the layout search and of the per-step greedy move (metres, seconds, agents).

    Attributes:
        population: layouts per generation; generations: generations per search.
        horizons_s: ground predicted this far ahead (constant velocity, bounce-back), one snapshot each.
        w_components: agents' worth of one component fewer; w_coverage: of one agent covered.
        w_lost: of one predicted lost agent covered (tracks not heard lately; decentralized only).
        w_explore: of covering one fully stale exploration cell (decentralized only).
        w_move: agents per metre of total travel to the layout (keeps UAVs from wandering).
        mutation_sigma: Gaussian mutation sd, fraction of the field side; mutation_prob: per gene.
        jump_prob: per UAV, probability of moving it onto a random ground cluster.
        progress_weight: per-step greedy, agents per metre of progress towards the target.
        w_split: agents' worth of one radio component fewer among the UAVs (UAV-UAV links within
            ``R - split_margin_m``): keeps a group in radio contact, so it keeps one shared picture
            (decentralized only; 0 = off). w_stretch: agents per metre by which those UAVs' links
            (minimum spanning tree) exceed that range: the pull back into contact.
        split_bridged: two UAVs that touch one ground cluster of fresh (not lost) agents in the
            first snapshot count as linked for ``w_split``/``w_stretch`` (the picture proves the
            ground bridges them).
    """

    population: int = field(default=40, metadata={"min": 4})
    generations: int = field(default=15, metadata={"min": 1})
    horizons_s: tuple[float, ...] = field(default=(0.0, 20.0), metadata={"min": 0.0, "check": _check_horizons})
    w_components: float = field(default=0.2, metadata={"min": 0.0})
    w_coverage: float = field(default=0.05, metadata={"min": 0.0})
    w_lost: float = field(default=0.3, metadata={"min": 0.0})
    w_explore: float = field(default=0.0, metadata={"min": 0.0})
    w_move: float = field(default=0.002, metadata={"min": 0.0})
    mutation_sigma: float = field(default=0.05, metadata={"min": 0.0})
    mutation_prob: float = field(default=0.3, metadata={"min": 0.0, "max": 1.0})
    jump_prob: float = field(default=0.15, metadata={"min": 0.0, "max": 1.0})
    progress_weight: float = field(default=0.05, metadata={"min": 0.0})
    w_split: float = field(default=0.0, metadata={"min": 0.0})
    split_margin_m: float = field(default=0.0, metadata={"min": 0.0})
    w_stretch: float = field(default=0.0, metadata={"min": 0.0})
    split_bridged: bool = False

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class Snapshot:
    """Ground picture at one time: ``xy (N, 2)`` m, clusters ``labels (N,)``/``sizes (K,)``, ``lost (N,)`` weights."""

    xy: np.ndarray
    labels: np.ndarray
    sizes: np.ndarray
    lost: np.ndarray


def predict_bounce(xy_m: np.ndarray, vel_m_s: np.ndarray, dt_s: float | np.ndarray, field_m: float) -> np.ndarray:
    """Constant-velocity prediction ``xy + v dt`` folded back into ``[0, field_m]^2`` (bounce-back)."""
    dt = np.asarray(dt_s, dtype=np.float64)
    p = np.asarray(xy_m, dtype=np.float64) + np.asarray(vel_m_s, dtype=np.float64) * (dt[..., None] if dt.ndim else dt)
    p = np.mod(p, 2.0 * field_m)
    return np.where(p > field_m, 2.0 * field_m - p, p)


def make_snapshot(xy_m: np.ndarray, link_m: float, lost=None) -> Snapshot:
    """Cluster one predicted ground picture (``lost``: ``(N,)`` weights, default zeros)."""
    xy = np.ascontiguousarray(xy_m, dtype=np.float64).reshape(-1, 2)
    labels, sizes = ground_clusters(xy, float(link_m))
    w = np.zeros(len(xy)) if lost is None else np.ascontiguousarray(lost, dtype=np.float64)
    return Snapshot(xy, labels, sizes, w)


def score_layouts(snaps: list[Snapshot], layouts: np.ndarray, radio_m: float, p: SearchParams,
                  explore=None, split_rows=None) -> np.ndarray:
    """``(P,)`` scores S of ``(P, U, 2)`` layouts (module doc); ``explore(layouts) -> (P,)`` optional.

    ``split_rows``: the UAVs whose radio components ``w_split`` counts (default all).
    """
    lay = np.ascontiguousarray(layouts, dtype=np.float64)
    total = np.zeros(lay.shape[0])
    for s in snaps:
        comps, largest, cov, lost = evaluate_layouts(s.xy, s.labels, s.sizes, s.lost, lay, float(radio_m))
        total += largest - p.w_components * comps + p.w_coverage * cov + p.w_lost * lost
    total /= max(len(snaps), 1)
    if explore is not None and p.w_explore > 0.0:
        total += p.w_explore * explore(lay)
    if (p.w_split > 0.0 or p.w_stretch > 0.0) and lay.shape[1] > 1:
        rows = np.arange(lay.shape[1], dtype=np.int64) if split_rows is None else np.asarray(split_rows, dtype=np.int64)
        link = float(radio_m) - p.split_margin_m
        if p.split_bridged and snaps:
            s0 = snaps[0]
            comps, excess = uav_links_bridged(s0.xy, s0.labels, len(s0.sizes), s0.lost <= 0.0, lay, float(radio_m),
                                              link, rows)
        else:
            comps, excess = uav_links(lay, link, rows)
        total -= p.w_split * (comps - 1) + p.w_stretch * excess
    return total


def _assemble(genomes: np.ndarray, base: np.ndarray, free: np.ndarray) -> np.ndarray:
    """``(P, U, 2)`` layouts: ``base (U, 2)`` with the free UAVs' rows taken from ``genomes (P, 2G)``."""
    lay = np.repeat(base[None, :, :], genomes.shape[0], axis=0)
    lay[:, free, :] = genomes.reshape(genomes.shape[0], len(free), 2)
    return lay


def search_layout(snaps: list[Snapshot], base_xy: np.ndarray, free: np.ndarray, seeds_xy: list[np.ndarray],
                  radio_m: float, field_m: float, p: SearchParams, rng: np.random.Generator,
                  explore=None, split_rows=None) -> tuple[np.ndarray, float]:
    """GA over the free UAVs' positions; returns the best ``(U, 2)`` layout and its score.

    Args:
        snaps: ground picture over the horizon (:func:`make_snapshot`).
        base_xy: ``(U, 2)`` current positions (fixed UAVs stay there; the free ones start there).
        free: indices of the UAVs in the genome.
        seeds_xy: extra ``(U, 2)`` layouts to start from (e.g. the previous plan).
        rng: the only source of randomness; same inputs and stream give the same layout.
        split_rows: UAVs the ``w_split`` penalty counts (default all).
    """
    base = np.asarray(base_xy, dtype=np.float64)
    free = np.asarray(free, dtype=np.int64)
    g = 2 * len(free)
    if g == 0:
        return base.copy(), float(score_layouts(snaps, base[None], radio_m, p, explore, split_rows)[0])
    bounds = np.tile([[0.0, field_m]], (g, 1))
    starts = [base[free].reshape(-1)] + [np.asarray(s, dtype=np.float64)[free].reshape(-1) for s in seeds_xy]
    targets = np.vstack([s.xy for s in snaps[:1]]) if snaps and len(snaps[0].xy) else np.full((1, 2), field_m / 2)
    n_rand = max(p.population - len(starts), 0)
    pop = np.vstack(starts + [base[free].reshape(-1) + rng.normal(0, p.mutation_sigma * field_m, (n_rand, g))])
    pop = np.clip(pop[: p.population], 0.0, field_m)
    move_cost = lambda gen: p.w_move * np.hypot(*(gen.reshape(len(gen), -1, 2) - base[free][None]).transpose(2, 0, 1)).sum(axis=1)  # noqa: E731
    fit = score_layouts(snaps, _assemble(pop, base, free), radio_m, p, explore, split_rows) - move_cost(pop)
    for _ in range(p.generations):
        pop = next_generation(pop, fit, bounds, rng, tournament_size=3, elite=2, crossover_prob=0.7,
                              mutation_prob=p.mutation_prob, mutation_sigma=p.mutation_sigma)
        jump = rng.random((len(pop), len(free))) < p.jump_prob
        jump[:2] = False  # elites stay
        picks = targets[rng.integers(0, len(targets), size=jump.shape)] + rng.normal(0, 60.0, jump.shape + (2,))
        view = pop.reshape(len(pop), len(free), 2)
        view[jump] = np.clip(picks[jump], 0.0, field_m)
        fit = score_layouts(snaps, _assemble(pop, base, free), radio_m, p, explore, split_rows) - move_cost(pop)
    best = int(np.argmax(fit))
    return _assemble(pop[best : best + 1], base, free)[0], float(fit[best])


def step_candidates(max_speed_m_s: float, n_headings: int = 16) -> np.ndarray:
    """``(1 + 2H, 2)`` per-step velocity candidates, m/s: hover, then H headings at full and half speed."""
    a = 2.0 * np.pi * np.arange(n_headings) / n_headings
    unit = np.column_stack((np.cos(a), np.sin(a)))
    return np.vstack([np.zeros((1, 2)), max_speed_m_s * unit, 0.5 * max_speed_m_s * unit])


def greedy_velocity(snap: Snapshot, layout_xy: np.ndarray, me: int, target_xy: np.ndarray, cands_m_s: np.ndarray,
                    dt_s: float, radio_m: float, field_m: float, p: SearchParams, split_rows=None) -> np.ndarray:
    """One UAV's per-step move: the candidate maximizing the exact score next step plus progress to target.

    ``layout_xy (U, 2)`` holds every UAV's expected position next step (``me``'s row is replaced by
    each candidate); the direct move towards the target (capped at the top speed) is a candidate too.

    Returns:
        ``(2,)`` velocity, m/s.
    """
    own = np.asarray(layout_xy[me], dtype=np.float64)
    to_target = np.asarray(target_xy, dtype=np.float64) - own
    dist = float(np.hypot(*to_target))
    vmax = float(np.hypot(*cands_m_s[1]))
    direct = to_target / dt_s if dist <= vmax * dt_s else to_target / dist * vmax
    cands = np.vstack([cands_m_s, direct[None]])
    nxt = np.clip(own[None] + cands * dt_s, 0.0, field_m)
    lay = np.repeat(np.asarray(layout_xy, dtype=np.float64)[None], len(cands), axis=0)
    lay[:, me, :] = nxt
    score = score_layouts([snap], lay, radio_m, p, split_rows=split_rows)
    progress = dist - np.hypot(*(np.asarray(target_xy)[None] - nxt).T)
    value = score + p.progress_weight * progress
    best = int(np.argmax(value + 1e-9 * (np.arange(len(cands)) == len(cands) - 1)))
    return (nxt[best] - own) / dt_s
