"""What a run produced, and the one recorder every engine's step loop writes into.

The per-step metrics are the ones :data:`bridge.run.metrics.METRICS` declares: the recorder keeps
one column each, the result gives each as an attribute (``result.largest``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from bridge.models.energy import remaining_pct
from bridge.run import metrics as declared


class FleetFrame(NamedTuple):
    """An operation's fleet after one step, as the viewer draws it (recorded with the positions).

    Attributes:
        phase: ``(U,)`` int, each UAV's relief phase (:class:`bridge.models.relief.Phase`; -1 lost).
        battery_pct: ``(U,)`` float, what each UAV's battery has left (%, by its own count: the
            in-process pack, or its autopilot's BATTERY_STATUS); nan where not known (lost, or no
            ``uav.endurance_min``: an unlimited pack).
    """

    phase: np.ndarray
    battery_pct: np.ndarray


def fleet_battery_pct(consumed_mah: np.ndarray, capacity_mah: float, lost: np.ndarray) -> np.ndarray:
    """``(U,)`` battery left (%) of packs of ``capacity_mah`` that spent ``consumed_mah``; nan for the
    ``lost`` and for an unlimited pack (capacity inf: no ``uav.endurance_min``). Both engines' count."""
    consumed = np.asarray(consumed_mah, dtype=np.float64)
    if not np.isfinite(capacity_mah):
        return np.full(consumed.shape, np.nan)
    return np.where(np.asarray(lost, dtype=bool), np.nan, remaining_pct(consumed, capacity_mah))


@dataclass
class RunResult:
    """What a run produced. Arrays cover the steps actually run (fewer if interrupted).

    ``metrics`` holds one ``(T,)`` int64 column per declared metric, also read as an attribute:
    ``result.components`` is ``result.metrics["components"]``.
    """

    steps_done: int
    partial: bool
    wall_time_s: float
    metrics: dict  # name -> (T,) int64, in bridge.run.metrics.METRICS order
    uav_speed_gene: np.ndarray  # (T, U) active speed gene (m/s); 0 for non-GA planners
    record_steps: np.ndarray  # (T_rec,) step numbers of the recorded frames
    ground_xy: np.ndarray  # (T_rec, N, 2) float32
    uav_xy: np.ndarray  # (T_rec, U, 2) float32
    # an operation's fleet per recorded frame (None in a run without one): FleetFrame's fields
    uav_phase: np.ndarray | None = None  # (T_rec, U) int8, relief phase (-1 lost)
    uav_battery_pct: np.ndarray | None = None  # (T_rec, U) float32, % left (nan: not known)
    extra: dict = field(default_factory=dict)
    checkpoint: dict = field(default_factory=dict)  # checkpoints written / resumed from (summary.json)
    summary_block: dict | None = None  # the engine's part of summary.json (Engine.summary_block)

    def __getattr__(self, name: str) -> np.ndarray:
        # only for names not found otherwise: the declared metrics (via __dict__: pickle and copy
        # probe attributes before the fields exist)
        metrics = self.__dict__.get("metrics")
        if metrics is not None and name in metrics:
            return metrics[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")


class RunRecorder:
    """Collects one run's per-step metrics and strided trajectory frames; every engine uses it.

    Args:
        steps: steps planned; n_ground, n_uavs: array widths; stride: record every ``stride`` steps.
    """

    def __init__(self, steps: int, n_ground: int, n_uavs: int, stride: int, operation: bool = False) -> None:
        self.stride = stride
        n_rec = steps // stride
        self._ground = np.zeros((n_rec, n_ground, 2), dtype=np.float32)
        self._uav = np.zeros((n_rec, n_uavs, 2), dtype=np.float32)
        # an operation's fleet per frame (FleetFrame), beside the positions; none in other runs
        self.operation = bool(operation)
        self._phase = np.zeros((n_rec if operation else 0, n_uavs), dtype=np.int8)
        self._battery = np.full((n_rec if operation else 0, n_uavs), np.nan, dtype=np.float32)
        # an operation's fleet columns only in a run that flies one (bridge/run/metrics.py)
        self._cols = {k: np.zeros(steps, dtype=np.int64) for k in declared.names(operation)}
        self.speed_gene = np.zeros((steps, n_uavs))
        self.done = 0
        self.elapsed_before_s = 0.0  # wall time of the steps kept from an earlier process (resume)
        self._start = time.perf_counter()

    @property
    def n_frames(self) -> int:
        """Trajectory frames recorded so far."""
        return self.done // self.stride

    def frames(self, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
        """Frames ``start:stop``: ground ``(k, N, 2)`` and UAV ``(k, U, 2)`` positions, float32 metres."""
        return self._ground[start:stop], self._uav[start:stop]

    def fleet_frames(self, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
        """Frames ``start:stop`` of an operation's fleet: phases ``(k, U)`` int8 and battery ``(k, U)``
        float32 % (``(0, U)`` in a run without an operation)."""
        return self._phase[start:stop], self._battery[start:stop]

    def state(self, frames: bool = True) -> dict:
        """The rows recorded so far as plain arrays (a checkpoint), the frames too unless ``frames``
        is False (checkpoints keep those in an append-only file: they are most of the bytes)."""
        done = self.done
        out = {"stride": self.stride, "done": done, "steps": len(self.speed_gene),
               "n_ground": self._ground.shape[1], "n_uavs": self._uav.shape[1],
               "elapsed_s": self.elapsed_before_s + time.perf_counter() - self._start,
               "cols": {k: v[:done].copy() for k, v in self._cols.items()}, "speed_gene": self.speed_gene[:done].copy()}
        if frames:
            out["ground"], out["uav"] = (a.copy() for a in self.frames(0, self.n_frames))
            out["phase"], out["battery"] = (a.copy() for a in self.fleet_frames(0, self.n_frames))
        return out

    @staticmethod
    def state_is_operation(state: dict) -> bool:
        """True when :meth:`state` ``state`` is of a run that flies an operation (it has the fleet's columns)."""
        return any(k not in declared.names() for k in state["cols"])

    @classmethod
    def from_state(cls, state: dict, ground: np.ndarray | None = None, uav: np.ndarray | None = None,
                   fleet: tuple[np.ndarray, np.ndarray] | None = None) -> "RunRecorder":
        """A recorder holding ``state``'s rows (frames from ``state`` or given: positions, and an
        operation's ``fleet`` as ``(phase, battery)`` frames), ready to go on recording."""
        rec = cls(state["steps"], state["n_ground"], state["n_uavs"], state["stride"],
                  operation=cls.state_is_operation(state))
        done = state["done"]
        rec.done = done
        ground = state["ground"] if ground is None else ground
        uav = state["uav"] if uav is None else uav
        rec._ground[:len(ground)], rec._uav[:len(uav)] = ground, uav
        if rec.operation:
            phase, battery = (state["phase"], state["battery"]) if fleet is None else fleet
            rec._phase[:len(phase)], rec._battery[:len(battery)] = phase, battery
        for k, v in state["cols"].items():
            rec._cols[k][:done] = v
        rec.speed_gene[:done] = state["speed_gene"]
        rec.elapsed_before_s = state["elapsed_s"]
        return rec

    def rows(self, done: int | None = None) -> dict[str, np.ndarray]:
        """The per-step rows of the first ``done`` steps (default: all recorded): metrics and genes."""
        done = self.done if done is None else done
        return {**{k: v[:done] for k, v in self._cols.items()}, "speed_gene": self.speed_gene[:done]}

    def record(self, t: int, row: dict[str, int], ground_xy_m: np.ndarray, uav_xy_m: np.ndarray,
               fleet: FleetFrame | None = None) -> None:
        """Store step ``t``'s metrics (``bridge.run.metrics.step_row``) and, on stride steps, the
        positions (metres) and, in an operation, the ``fleet`` (phases, battery %)."""
        for k, col in self._cols.items():
            col[t] = row[k]
        if (t + 1) % self.stride == 0:
            k = (t + 1) // self.stride - 1
            self._ground[k] = ground_xy_m
            self._uav[k] = uav_xy_m
            if self.operation and fleet is not None:
                self._phase[k] = fleet.phase
                self._battery[k] = fleet.battery_pct
        self.done = t + 1

    def result(self, partial: bool, extra: dict | None = None) -> "RunResult":
        """The :class:`RunResult` of the steps recorded so far."""
        done = self.done
        n_kept = done // self.stride
        cols = {k: v[:done] for k, v in self._cols.items()}
        return RunResult(
            steps_done=done,
            partial=partial or done < len(self.speed_gene),
            wall_time_s=self.elapsed_before_s + time.perf_counter() - self._start,
            uav_speed_gene=self.speed_gene[:done],
            record_steps=np.arange(1, n_kept + 1) * self.stride,
            ground_xy=self._ground[:n_kept],
            uav_xy=self._uav[:n_kept],
            uav_phase=self._phase[:n_kept] if self.operation else None,
            uav_battery_pct=self._battery[:n_kept] if self.operation else None,
            extra=extra or {},
            metrics=cols,
        )
