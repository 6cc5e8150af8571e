"""Every per-step metric, declared once: name, unit, how it is computed, its csv column, its summary.

In the manner of Mesa's ``DataCollector(model_reporters={"name": fn})``: :data:`METRICS` is the one
list. The recorder (:class:`bridge.run.result.RunRecorder`) keeps one column per entry, a
:class:`~bridge.run.result.RunResult` gives each as an attribute (``result.coverage``), metrics.csv
has one column per entry in this order (after ``step``, before the speed genes), summary.json's
``diagnostics`` start with each entry's statistics, and the viewer draws the entries marked ``view``.

Adding a metric (docs/DEVELOPING.md): append one :class:`Metric` here and write its test. Its
``compute`` reads a :class:`StepInputs`, what the loop knows after a step: the truth's graph
measures (:class:`groundsim.metrics.StepMetrics`, computed once per step for all of them), the
ground agents' and UAVs' true positions and which UAVs relay.

The paper's statistics (summary.json ``statistics``, the claims) combine two metrics (components
and largest) and are the paper's own definitions: :func:`groundsim.metrics.paper_statistics`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from groundsim.metrics import StepMetrics


@dataclass(frozen=True)
class StepInputs:
    """What a metric is computed from after step ``t`` (truth, not what any UAV knows).

    Attributes:
        graph: the step's connectivity and coverage (``groundsim.metrics.step_metrics`` of the
            ground agents and the relaying UAVs).
        ground_xy_m: ``(N, 2)`` ground agents' positions (metres).
        uav_xy_m: ``(U, 2)`` every UAV's position the metrics use (metres).
        relays: ``(U,)`` bool, UAVs that exist and relay.
        fleet_phases: ``(U,)`` each UAV's relief phase (:class:`bridge.models.relief.Phase`; -1
            lost) when the run flies an operation, else None.
    """

    graph: StepMetrics
    ground_xy_m: np.ndarray
    uav_xy_m: np.ndarray
    relays: np.ndarray
    fleet_phases: np.ndarray | None = None


@dataclass(frozen=True)
class Metric:
    """One per-step metric.

    Attributes:
        name: its attribute on :class:`~bridge.run.result.RunResult` and its metrics.csv column.
        unit: what one count is (for docs and axis labels).
        doc: one line on what it measures.
        compute: ``StepInputs -> int``, the step's value.
        summary: ``(key, statistic)`` pairs for summary.json's ``diagnostics``; a statistic maps the
            ``(T,)`` column (T > 0) to a float; with no step run each is 0.0.
        view: drawn by ``survnet view`` and ``--live`` (sent in the page's ``metrics``).
        operation: present only in a run that flies an operation
            (:func:`bridge.models.operations.flies_operation`), so other runs' metrics.csv keep
            their columns byte for byte.
    """

    name: str
    unit: str
    doc: str
    compute: Callable[[StepInputs], int]
    summary: tuple[tuple[str, Callable[[np.ndarray], float]], ...] = ()
    view: bool = False
    operation: bool = False


def _mean(col: np.ndarray) -> float:
    return float(np.mean(col))


#: The metrics, in metrics.csv's column order. Values are integers (counts), recorded as int64.
METRICS: tuple[Metric, ...] = (
    Metric("components", "components", "connected components of the ground agents (UAVs relay)",
           lambda s: s.graph.components, view=True),
    Metric("largest", "ground agents", "size of the largest component", lambda s: s.graph.largest, view=True),
    Metric("second", "ground agents", "size of the second largest component", lambda s: s.graph.second),
    Metric("third", "ground agents", "size of the third largest component", lambda s: s.graph.third),
    Metric("coverage", "ground agents", "ground agents within R of at least one relaying UAV",
           lambda s: s.graph.coverage, summary=(("mean_coverage", _mean),), view=True),
    # the operation's fleet (issue 22): on station = planned and relaying; transit = home or out
    # (climb and descent included); on the ground = turning around or ready; the lost in none
    Metric("on_station", "UAVs", "UAVs on station (planned, relaying)",
           lambda s: _count(s.fleet_phases, 0, 1), summary=(("mean_on_station", _mean),), operation=True),
    Metric("in_transit", "UAVs", "UAVs flying home or out to a station", lambda s: _count(s.fleet_phases, 2, 5),
           operation=True),
    Metric("on_ground", "UAVs", "UAVs on the ground at the base (turnaround or ready)",
           lambda s: _count(s.fleet_phases, 3, 4), operation=True),
)


def _count(phases: np.ndarray, *which: int) -> int:
    # relief.Phase values (the run layer does not import the relief model): 0 ON_STATION,
    # 1 HANDING_OVER, 2 TRANSIT_HOME, 3 TURNAROUND, 4 READY, 5 TRANSIT_OUT
    a, b = which  # two phases each: == is several times faster than np.isin on a few UAVs
    return int(np.count_nonzero((phases == a) | (phases == b)))



# Read METRICS at each call, never copied at import: a test may declare one more (tests/run/test_metrics.py).
def names(operation: bool = False) -> tuple[str, ...]:
    """Metric names in column order (those of a run that flies an operation too, if ``operation``)."""
    return tuple(m.name for m in METRICS if operation or not m.operation)


def viewed() -> tuple[str, ...]:
    """The metrics the viewer draws, in column order."""
    return tuple(m.name for m in METRICS if m.view)


def step_row(inputs: StepInputs) -> dict[str, int]:
    """Every metric's value for one step, by name, in column order (the operation's only with phases)."""
    op = inputs.fleet_phases is not None
    return {m.name: int(m.compute(inputs)) for m in METRICS if op or not m.operation}


def summary_statistics(columns: dict[str, np.ndarray], steps_done: int) -> dict[str, float]:
    """The metrics' own statistics for summary.json's ``diagnostics``, in declaration order."""
    return {key: (stat(columns[m.name][:steps_done]) if steps_done else 0.0)
            for m in METRICS if m.name in columns for key, stat in m.summary}
