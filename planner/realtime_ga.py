"""The paper's decentralized real-time GA (Leu & Tang, "A Decentralized Real-Time Genetic Algorithm").

Each UAV owns one :class:`RealTimeGA`. Its population of chromosomes ``(s, W_GA, W_GC, W_AA, W_AC,
W_AS)`` are *shadow agents*: at the start of every GA window of ``t'`` steps all shadows are placed at
the UAV's own position and velocity, then each flies virtually with its own chromosome through the
world the UAV observes (ground agents it hears, neighbour broadcasts it received). Each step adds
N_G at the shadow's position to its fitness; at the window's end the predicted N_G(t + t') is added
(Eq. Fitness ``F = sum_{k} N_G(k) + N_G(t + t')``), one generation is bred (tournament selection with
elitism, one-point crossover, Gaussian mutation), and the best chromosome becomes the active one
that moves the real UAV. The initial population and the initial active chromosome are random.

``fitness="paper"`` is Eq. N_G as written, ``N(t) + sum_i |N_i(t)|`` (an agent covered by two UAVs
counts twice); ``fitness="distinct"`` counts each agent once (see planner.mobility._covered).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from groundsim.checks import check_fields
from planner import ga, mobility
from planner.types import Decision, LocalView, Observation, UavBroadcast, coverage_broadcast

FITNESS_KINDS = ("paper", "distinct")


@dataclass(frozen=True)
class GAParams:
    """Real-time GA settings. Values the paper leaves open are documented in docs/MODEL.md.

    Attributes:
        population: chromosomes per UAV (the paper: 50).
        window_steps: t', steps per GA window (one generation per window).
        tournament_size: contenders per tournament.
        elite: best individuals copied unchanged into the next generation.
        crossover_prob: probability a pair is crossed (one point).
        mutation_prob: per-gene mutation probability.
        mutation_sigma: Gaussian sigma as a fraction of each gene's range.
        fitness: ``"paper"`` (N + sum |N_i|, as written) or ``"distinct"`` (each agent once).
        predict: add the predicted N_G(t + t') term of Eq. Fitness.
        uav_safe_distance_m: SD_A, air-air separation acts below this distance.
        bounds: ``(6, 2)`` gene ranges; the paper's by default.
    """

    population: int = field(default=50, metadata={"min": 2, "max": 100_000})
    window_steps: int = field(default=10, metadata={"min": 1, "max": 1_000_000})
    tournament_size: int = field(default=3, metadata={"min": 1, "max": 100_000})
    elite: int = field(default=1, metadata={"min": 1})
    crossover_prob: float = field(default=0.9, metadata={"min": 0.0, "max": 1.0})
    mutation_prob: float = field(default=0.1667, metadata={"min": 0.0, "max": 1.0})
    mutation_sigma: float = field(default=0.1, metadata={"min": 0.0, "max": 10.0})
    fitness: str = field(default="paper", metadata={"choices": FITNESS_KINDS})
    predict: bool = True
    uav_safe_distance_m: float = field(default=30.0, metadata={"min": 0.0})
    bounds: tuple[tuple[float, float], ...] = field(
        default=tuple(map(tuple, mobility.PAPER_BOUNDS.tolist())), metadata={"shape": (6, 2)}
    )

    def __post_init__(self) -> None:
        check_fields(self)
        if self.elite >= self.population:
            raise ValueError("elite must be smaller than population")
        b = np.asarray(self.bounds, dtype=float)
        if b.shape != (6, 2) or np.any(b[:, 0] > b[:, 1]):
            raise ValueError("bounds must be 6 rows of [low, high] with low <= high")

    @property
    def bounds_array(self) -> np.ndarray:
        """``(6, 2)`` float64 gene bounds."""
        return np.asarray(self.bounds, dtype=np.float64)


class RealTimeGA:
    """One UAV's real-time GA planner; holds the population and shadows between steps.

    Args:
        params: GA settings.
        rng: this UAV's own random stream (from the run's SeedSequence).
    """

    def __init__(self, params: GAParams, rng: np.random.Generator) -> None:
        self.params = params
        self._rng = rng
        self._bounds = params.bounds_array
        self.population = ga.random_population(self._bounds, params.population, rng)
        self.active = int(rng.integers(params.population))
        self._fitness = np.zeros(params.population)
        self._window_step = 0
        self._shadow_pos = np.zeros((params.population, 2))
        self._shadow_vel = np.zeros((params.population, 2))
        self.generations = 0

    @property
    def active_genes(self) -> np.ndarray:
        """``(6,)`` the chromosome that moves the real UAV."""
        return self.population[self.active].copy()

    def broadcast(self, view: LocalView) -> UavBroadcast:
        """Own position, velocity and coverage, for the neighbours' fitness."""
        return coverage_broadcast(view)

    def decide(self, obs: Observation) -> Decision:
        """Advance the shadows one step, breed at a window's end, and command the active chromosome."""
        view = obs.local
        p = self.params
        # a view's and an observation's arrays are already C-contiguous float64 (int64 coverage)
        g_xy, g_vel = view.ground_xy_m, view.ground_velocity_xy_m_s
        n_xy, n_vel, n_cov = obs.neighbours_xy_m, obs.neighbours_velocity_xy_m_s, obs.neighbours_coverage
        distinct = p.fitness == "distinct"
        if self._window_step == 0:
            self._shadow_pos[:] = view.position_xy_m
            self._shadow_vel[:] = view.velocity_xy_m_s
            self._fitness[:] = 0.0
        self._window_step += 1
        if self._window_step < p.window_steps:  # no breeding this step: one compiled call
            velocity, genes = mobility.shadow_step_and_command(
                self._shadow_pos, self._shadow_vel, self.population, self.active, view.position_xy_m,
                view.velocity_xy_m_s, g_xy, g_vel, n_xy, n_vel, n_cov, view.radio_range_m,
                p.uav_safe_distance_m, view.dt_s, distinct, self._fitness,
            )
            return Decision(velocity_xy_m_s=velocity, genes=genes)
        self._fitness += mobility.shadow_step(
            self._shadow_pos, self._shadow_vel, self.population, g_xy, g_vel, n_xy, n_vel, n_cov,
            view.radio_range_m, p.uav_safe_distance_m, view.dt_s, distinct,
        )
        if p.predict:
            self._fitness += mobility.predicted_coverage(
                self._shadow_pos, self._shadow_vel, g_xy, g_vel, n_xy, n_vel, n_cov,
                view.radio_range_m, p.window_steps * view.dt_s, view.field_size_m, distinct,
            )
        self._breed()
        self._window_step = 0
        genes = self.population[self.active]
        velocity = mobility.uav_velocity(
            view.position_xy_m, view.velocity_xy_m_s, genes, g_xy, g_vel, n_xy, n_vel,
            view.radio_range_m, p.uav_safe_distance_m,
        )
        return Decision(velocity_xy_m_s=velocity, genes=genes.copy())

    def _breed(self) -> None:
        p = self.params
        self.population = ga.next_generation(
            self.population, self._fitness, self._bounds, self._rng,
            tournament_size=p.tournament_size, elite=p.elite,
            crossover_prob=p.crossover_prob, mutation_prob=p.mutation_prob,
            mutation_sigma=p.mutation_sigma,
        )
        # next_generation puts the best of the evaluated population first: it becomes active.
        self.active = 0
        self.generations += 1
