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
from functools import lru_cache

import numpy as np

from groundsim.checks import check_fields
from groundsim.layout_eval import ground_clusters
from planner import _layout_kernels as kernels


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


_WEIGHTS: dict[tuple[int, float], tuple[SearchParams, np.ndarray]] = {}


def score_weights(p: SearchParams, radio_m: float) -> np.ndarray:
    """The weights of S as the compiled scorer reads them (planner/_layout_kernels.py's ``W_*``).

    Cached per (params object, R): every swarm-ga UAV asks for them every step, with the same
    params object; keyed by identity (an lru_cache hashed and compared the 17-field params each
    time). Shared, so nobody may write it (the kernels only read it; it is left writable because
    numba compiles a read-only array as another type, i.e. a second copy of every kernel).
    """
    hit = _WEIGHTS.get((id(p), radio_m))
    if hit is not None and hit[0] is p:  # the entry holds p, so its id names no other object
        return hit[1]
    if len(_WEIGHTS) >= 64:
        _WEIGHTS.clear()
    w = np.array([p.w_components, p.w_coverage, p.w_lost, p.w_explore, p.w_split, p.w_stretch,
                  float(radio_m) - p.split_margin_m])
    _WEIGHTS[(id(p), radio_m)] = (p, w)
    return w


def _flat(snaps: list[Snapshot]) -> tuple:
    """The snapshots one after the other (the kernels' flat stack: xy, labels, lost, noff, sizes, koff);
    no snapshot scores S's explore and split terms alone."""
    if len(snaps) == 1:
        s = snaps[0]
        return (s.xy, s.labels, s.lost, _offsets(len(s.xy)), s.sizes, _offsets(len(s.sizes)))
    noff = np.zeros(len(snaps) + 1, dtype=np.int64)
    koff = np.zeros(len(snaps) + 1, dtype=np.int64)
    noff[1:] = np.cumsum([len(s.xy) for s in snaps])
    koff[1:] = np.cumsum([len(s.sizes) for s in snaps])
    cat = lambda arrays, dtype, shape: np.concatenate(arrays).astype(dtype) if arrays else np.zeros(shape, dtype)  # noqa: E731
    return (cat([s.xy for s in snaps], np.float64, (0, 2)), cat([s.labels for s in snaps], np.int64, 0),
            cat([s.lost for s in snaps], np.float64, 0), noff, cat([s.sizes for s in snaps], np.int64, 0), koff)


@lru_cache(maxsize=4096)
def _offsets(n: int) -> np.ndarray:
    """``[0, n]``: one snapshot's row offsets (cached: asked for every greedy move; only read, as
    :func:`score_weights`' array)."""
    return np.array([0, n], dtype=np.int64)


_NO_CELLS = (False, np.zeros((0, 2)), np.zeros(0), 0.0, 1.0)


def _explore_args(explore, p: SearchParams) -> tuple:
    """``(on, centres, staleness, r2, per_circle)`` of a :class:`planner.explore.SeenGrid` (or None)."""
    if explore is None or p.w_explore <= 0.0:
        return _NO_CELLS
    return True, explore.centres, explore.staleness, float(explore.r2), float(explore.per_circle)


def split_args(p: SearchParams, n_uavs: int, split_rows, n_snaps: int) -> tuple[int, np.ndarray]:
    """``(mode, rows)``: which radio-link penalty S carries (off, UAV-UAV, or bridged by the first
    snapshot's ground clusters)."""
    if not (p.w_split > 0.0 or p.w_stretch > 0.0) or n_uavs <= 1:
        return kernels.SPLIT_OFF, np.zeros(0, dtype=np.int64)
    rows = np.arange(n_uavs, dtype=np.int64) if split_rows is None else np.ascontiguousarray(split_rows, dtype=np.int64)
    return (kernels.SPLIT_BRIDGED if p.split_bridged and n_snaps else kernels.SPLIT_RADIO), rows


def score_layouts(snaps: list[Snapshot], layouts: np.ndarray, radio_m: float, p: SearchParams,
                  explore=None, split_rows=None) -> np.ndarray:
    """``(P,)`` scores S of ``(P, U, 2)`` layouts (module doc).

    ``explore``: a :class:`planner.explore.SeenGrid` whose value counts with ``w_explore`` (None: not
    counted). ``split_rows``: the UAVs whose radio components ``w_split`` counts (default all).
    """
    lay = np.ascontiguousarray(layouts, dtype=np.float64)
    mode, rows = split_args(p, lay.shape[1], split_rows, len(snaps))
    every = np.arange(lay.shape[1], dtype=np.int64)  # layouts that may differ in every UAV: all free
    base = lay[0] if len(lay) else np.zeros((lay.shape[1], 2))
    return kernels.score_core(*_flat(snaps), lay, float(radio_m), score_weights(p, radio_m),
                              *_explore_args(explore, p), mode, rows, base, every)


def search_layout(snaps: list[Snapshot], base_xy: np.ndarray, free: np.ndarray, seeds_xy: list[np.ndarray],
                  radio_m: float, field_m: float, p: SearchParams, rng: np.random.Generator,
                  explore=None, split_rows=None) -> tuple[np.ndarray, float]:
    """GA over the free UAVs' positions; returns the best ``(U, 2)`` layout and its score.

    Population ``p.population``: the current positions, the seeds, then the current positions plus
    Gaussian noise; each of ``p.generations`` generations is :func:`planner.ga.next_generation`
    (tournament 3, 2 elites, crossover 0.7) followed by the jump mutation; the score is S minus
    ``w_move`` x the free UAVs' travel. One compiled call (planner/_layout_kernels.py).

    Args:
        snaps: ground picture over the horizon (:func:`make_snapshot`).
        base_xy: ``(U, 2)`` current positions (fixed UAVs stay there; the free ones start there).
        free: indices of the UAVs in the genome.
        seeds_xy: extra ``(U, 2)`` layouts to start from (e.g. the previous plan).
        rng: the only source of randomness; same inputs and stream give the same layout.
        explore: a :class:`planner.explore.SeenGrid` (``w_explore``), or None.
        split_rows: UAVs the ``w_split`` penalty counts (default all).
    """
    base = np.ascontiguousarray(base_xy, dtype=np.float64)
    free = np.ascontiguousarray(free, dtype=np.int64)
    if len(free) == 0:
        return base.copy(), float(score_layouts(snaps, base[None], radio_m, p, explore, split_rows)[0])
    starts = np.vstack([base[free].reshape(-1)] + [np.asarray(s, dtype=np.float64)[free].reshape(-1) for s in seeds_xy])
    targets = np.ascontiguousarray(snaps[0].xy if snaps and len(snaps[0].xy) else np.full((1, 2), field_m / 2))
    mode, rows = split_args(p, len(base), split_rows, len(snaps))
    best, score = kernels.search_core(*_flat(snaps), base, free, starts, targets, float(radio_m),
                                      float(field_m), score_weights(p, radio_m), *_explore_args(explore, p), mode, rows,
                                      p.population, p.generations, p.mutation_sigma, p.mutation_prob, p.jump_prob,
                                      p.w_move, rng)
    return best, float(score)


def step_candidates(max_speed_m_s: float, n_headings: int = 16) -> np.ndarray:
    """``(1 + 2H, 2)`` per-step velocity candidates, m/s: hover, then H headings at full and half speed."""
    a = 2.0 * np.pi * np.arange(n_headings) / n_headings
    unit = np.column_stack((np.cos(a), np.sin(a)))
    return np.vstack([np.zeros((1, 2)), max_speed_m_s * unit, 0.5 * max_speed_m_s * unit])


def greedy_velocity(snap: Snapshot, layout_xy: np.ndarray, me: int, target_xy: np.ndarray, cands_m_s: np.ndarray,
                    dt_s: float, radio_m: float, field_m: float, p: SearchParams, split_rows=None) -> np.ndarray:
    """One UAV's per-step move: the candidate maximizing the exact score next step plus progress to target.

    ``layout_xy (U, 2)`` holds every UAV's expected position next step (``me``'s row is replaced by
    each candidate); the direct move towards the target (capped at the top speed) is a candidate too,
    and wins ties. Score: S on ``snap`` plus ``progress_weight`` x metres of progress. One compiled call.

    Returns:
        ``(2,)`` velocity, m/s.
    """
    lay = np.ascontiguousarray(layout_xy, dtype=np.float64)
    mode, rows = split_args(p, len(lay), split_rows, 1)
    return kernels.greedy_core(*_flat([snap]), lay, int(me), np.ascontiguousarray(target_xy, dtype=np.float64),
                               np.ascontiguousarray(cands_m_s, dtype=np.float64), float(dt_s), float(radio_m),
                               float(field_m), score_weights(p, radio_m), p.progress_weight, mode, rows)
