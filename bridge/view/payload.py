"""A run folder -> the viewer's data: decimated frames, component ranks, per-step metrics.

:func:`prepare` and :func:`to_payload` are pure (arrays in, arrays / JSON-able dict out), so the
page's data is tested without a browser. :func:`load_run` is the only I/O: it reads
``trajectories.npz`` and ``metrics.csv`` exactly as :mod:`bridge.run.outputs` writes them.

Sizes: a 22000-step x 100-agent run is 22000 frames x 104 positions; the page gets at most
``max_frames`` of them (every k-th frame plus the last), as base64 float32, so the HTML stays a
few MB and the browser decodes it in well under a second. The metrics stay at full resolution.

An operation's run (issue 22) also has, per frame, each UAV's relief phase and battery, and the
base (trajectories.npz ``uav_phase``, ``uav_battery_pct``, ``base_xy_m``); the page draws them and
counts only the UAVs on station as relays, as the metrics do. Folders without them (older runs,
runs without an operation) are drawn as before.
"""

from __future__ import annotations

import base64
import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from bridge.run import metrics as declared
from bridge.run.atomic import RunFileError, check_digest
from bridge.run.outputs import read_summary
from groundsim.metrics import component_labels

#: Default cap on frames sent to the page (see module doc for the size it gives).
MAX_FRAMES = 4000
#: relief phases (bridge.models.relief.Phase) of a UAV on station, the ones that relay: the
#: on_station metric's (bridge/run/metrics.py); -1 is lost
ON_STATION_PHASES = (0, 1)
#: battery as the page gets it: whole percent, this value where not known (lost, unlimited pack)
BATTERY_UNKNOWN = 255


class ViewError(ValueError):
    """A run folder cannot be viewed (missing or unreadable files); the message says which."""


@dataclass(frozen=True)
class ViewData:
    """Everything the page (and the video export) draws.

    Attributes:
        steps: ``(F,)`` step number of each kept frame (as in trajectories.npz ``step``).
        ground_xy: ``(F, N, 2)`` float32 metres, x north, y east.
        uav_xy: ``(F, U, 2)`` float32 metres.
        rank: ``(F, N)`` uint8: each ground agent's component, ranked by size (0 = largest;
            ties by lowest member; capped at 255).
        metrics: per-step columns of metrics.csv (``step``, ``components``, ``largest``, ...,
            ``speed_gene_uav<i>`` in m/s), each ``(T,)``.
        field_size_m, radio_range_m, ground_link_range_m: geometry, metres.
        frame_stride: every ``frame_stride``-th recorded frame was kept (1 = all).
        recorded_frames: frames in trajectories.npz before decimation.
        phase: ``(F, U)`` int8 each UAV's relief phase (-1 lost), an operation's run only (else None).
        battery_pct: ``(F, U)`` float32 battery left (%, nan: not known), with ``phase``.
        base_xy_m: the base ``(x, y)`` metres, with ``phase``.
    """

    steps: np.ndarray
    ground_xy: np.ndarray
    uav_xy: np.ndarray
    rank: np.ndarray
    metrics: dict
    field_size_m: float
    radio_range_m: float
    ground_link_range_m: float
    frame_stride: int
    recorded_frames: int
    phase: np.ndarray | None = None
    battery_pct: np.ndarray | None = None
    base_xy_m: tuple[float, float] | None = None


def relaying(phase: np.ndarray | None, n_uavs: int) -> np.ndarray:
    """``(U,)`` bool: the UAVs that relay in a frame of relief phases ``phase`` (those on station);
    every UAV when there is no operation (``phase`` None)."""
    if phase is None:
        return np.ones(n_uavs, dtype=bool)
    return np.isin(np.asarray(phase), ON_STATION_PHASES)


def battery_u8(pct: np.ndarray) -> np.ndarray:
    """Battery % as the page gets it: uint8 whole percent (0-100), :data:`BATTERY_UNKNOWN` for nan."""
    a = np.asarray(pct, dtype=np.float64)
    return np.where(np.isfinite(a), np.clip(np.round(np.nan_to_num(a)), 0, 100), BATTERY_UNKNOWN).astype(np.uint8)


def frame_ranks(ground_xy_m: np.ndarray, uav_xy_m: np.ndarray, ground_link_m: float, radio_m: float) -> np.ndarray:
    """``(N,)`` uint8 component rank of each ground agent (0 = largest), UAVs as relays.

    Same network as :func:`groundsim.metrics.step_metrics` (its union-find), so the number of
    distinct ranks is that step's ``components``.
    """
    g = np.ascontiguousarray(ground_xy_m, dtype=np.float64).reshape(-1, 2)
    u = np.ascontiguousarray(uav_xy_m, dtype=np.float64).reshape(-1, 2)
    n = g.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.uint8)
    roots = component_labels(g, u, float(ground_link_m), float(radio_m))[:n]
    uniq, inverse, counts = np.unique(roots, return_inverse=True, return_counts=True)
    order = np.argsort(-counts, kind="stable")  # uniq is sorted: ties go to the lowest root
    rank_of = np.empty(len(uniq), dtype=np.int64)
    rank_of[order] = np.arange(len(uniq))
    return np.minimum(rank_of[inverse], 255).astype(np.uint8)


def prepare(traj: Mapping[str, np.ndarray], metrics: Mapping[str, np.ndarray], max_frames: int = MAX_FRAMES) -> ViewData:
    """trajectories.npz arrays + metrics.csv columns -> :class:`ViewData` (pure).

    Args:
        traj: ``ground_xy``, ``uav_xy``, ``step``, ``radio_range_m``, ``ground_link_range_m``,
            ``field_size_m`` (as :func:`bridge.run.outputs.write_outputs` saves them).
        metrics: metrics.csv columns by header name.
        max_frames: keep at most this many frames (>= 2): every k-th one and always the last.
    """
    ground = np.asarray(traj["ground_xy"], dtype=np.float32)
    uav = np.asarray(traj["uav_xy"], dtype=np.float32)
    steps = np.asarray(traj["step"], dtype=np.int64)
    n_rec = len(steps)
    stride = max(1, math.ceil(n_rec / max(2, int(max_frames))))
    keep = np.arange(0, n_rec, stride)
    if n_rec and keep[-1] != n_rec - 1:
        keep = np.append(keep, n_rec - 1)
    radio = float(traj["radio_range_m"])
    link = float(traj["ground_link_range_m"])
    phase = np.asarray(traj["uav_phase"], dtype=np.int8)[keep] if "uav_phase" in traj else None
    n_uavs = uav.shape[1] if uav.ndim == 3 else 0
    ranks = np.stack([frame_ranks(ground[k], uav[k][relaying(None if phase is None else phase[j], n_uavs)], link, radio)
                      for j, k in enumerate(keep)]) if n_rec else \
        np.zeros((0, ground.shape[1] if ground.ndim == 3 else 0), dtype=np.uint8)
    return ViewData(
        steps=steps[keep], ground_xy=ground[keep], uav_xy=uav[keep], rank=ranks,
        metrics={k: np.asarray(v) for k, v in metrics.items()},
        field_size_m=float(traj["field_size_m"]), radio_range_m=radio, ground_link_range_m=link,
        frame_stride=stride, recorded_frames=n_rec, phase=phase,
        battery_pct=None if phase is None else np.asarray(traj["uav_battery_pct"], dtype=np.float32)[keep],
        base_xy_m=None if phase is None else tuple(float(v) for v in traj["base_xy_m"]),
    )


def _b64(a: np.ndarray, dtype) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def to_payload(vd: ViewData, title: str = "") -> dict:
    """:class:`ViewData` -> the JSON-able dict the page reads (``mode: "replay"``).

    Frames are little-endian base64: ``ground``/``uav`` float32 ``(F, N|U, 2)`` flattened, ``rank``
    uint8 ``(F, N)``; an operation's run adds ``phase`` int8 ``(F, U)`` (-1 lost), ``battery`` uint8
    ``(F, U)`` (:func:`battery_u8`) and ``base_m`` ``[x, y]``. Metrics are plain lists (integers;
    speed genes rounded to 0.01 m/s).
    """
    f, n = vd.rank.shape
    u = vd.uav_xy.shape[1] if vd.uav_xy.ndim == 3 else 0
    m = vd.metrics
    genes = [[round(float(x), 2) for x in m[k]] for k in sorted(m) if k.startswith("speed_gene_uav")]
    return {
        "mode": "replay", "title": title,
        "field_size_m": vd.field_size_m, "radio_range_m": vd.radio_range_m,
        "ground_link_range_m": vd.ground_link_range_m,
        "n_ground": int(n), "n_uavs": int(u), "n_frames": int(f),
        "frame_stride": vd.frame_stride, "recorded_frames": vd.recorded_frames,
        "steps": [int(s) for s in vd.steps],
        "ground": _b64(vd.ground_xy, "<f4"), "uav": _b64(vd.uav_xy, "<f4"), "rank": _b64(vd.rank, "u1"),
        "metrics": {
            "step": [int(x) for x in m.get("step", [])],
            **{k: [int(x) for x in m[k]] for k in declared.viewed() if k in m},
            "speed_gene": genes,
        },
        **({} if vd.phase is None else {
            "phase": _b64(vd.phase, "i1"), "battery": _b64(battery_u8(vd.battery_pct), "u1"),
            "base_m": [vd.base_xy_m[0], vd.base_xy_m[1]]}),
    }


def read_metrics_csv(path: Path) -> dict[str, np.ndarray]:
    """metrics.csv -> columns by header name (ints, except the speed genes in m/s).

    Raises:
        ViewError: not a metrics.csv as survnet writes it (naming the file and the line).
    """
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ViewError(f"{path}: cannot read: {type(exc).__name__}: {exc}") from None
    if not rows:
        raise ViewError(f"{path}: empty (no header)")
    header, body = rows[0], rows[1:]
    if "step" not in header or "components" not in header or len(set(header)) != len(header):
        raise ViewError(f"{path}: not a survnet metrics.csv (header {header[:3]}...)")
    out = {name: np.empty(len(body), dtype=np.float64 if name.startswith("speed_gene") else np.int64)
           for name in header}
    for line, row in enumerate(body, start=2):
        if len(row) != len(header):
            raise ViewError(f"{path}: line {line}: {len(row)} fields, the header has {len(header)} (truncated?)")
        for name, x in zip(header, row):
            try:
                out[name][line - 2] = float(x) if name.startswith("speed_gene") else int(x)
            except (ValueError, OverflowError):
                raise ViewError(f"{path}: line {line}: {name} = {x[:20]!r} is not a number") from None
    if len(out["step"]) and not np.array_equal(out["step"], np.arange(1, len(body) + 1)):
        raise ViewError(f"{path}: the steps are not 1, 2, 3, ... (altered?)")
    return out


#: trajectories.npz's arrays: name -> number of dimensions (0: a number)
_TRAJ_ARRAYS = {"ground_xy": 3, "uav_xy": 3, "step": 1, "radio_range_m": 0, "ground_link_range_m": 0,
                "field_size_m": 0}


def read_trajectories(path: Path) -> dict[str, np.ndarray]:
    """trajectories.npz -> its arrays, checked for the shapes :func:`bridge.run.outputs.write_outputs` writes.

    Raises:
        ViewError: unreadable (not a zip, truncated, a bad member) or not survnet's arrays.
    """
    try:
        with np.load(path, allow_pickle=False) as z:
            traj = {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001 - zipfile, zlib, numpy's format reader: a corrupt file raises any of them
        raise ViewError(f"{path}: cannot read: {type(exc).__name__}: {str(exc)[:200]}") from None
    missing = [k for k in _TRAJ_ARRAYS if k not in traj]
    if missing:
        raise ViewError(f"{path}: missing arrays {', '.join(missing)}")
    bad = [k for k, nd in _TRAJ_ARRAYS.items() if traj[k].ndim != nd or traj[k].dtype.kind not in "fiu"]
    g, u, st = traj["ground_xy"], traj["uav_xy"], traj["step"]
    if bad or g.shape[2:] != (2,) or u.shape[2:] != (2,) or not (len(g) == len(u) == len(st)):
        raise ViewError(f"{path}: not survnet's trajectories ({', '.join(bad) or 'shapes'} do not fit: "
                        f"ground_xy {g.shape}, uav_xy {u.shape}, step {st.shape})")
    if not all(np.isfinite(traj[k]) and traj[k] > 0 for k in ("radio_range_m", "ground_link_range_m", "field_size_m")):
        raise ViewError(f"{path}: not survnet's trajectories (ranges must be positive numbers)")
    _check_fleet(path, traj)
    return traj


def _check_fleet(path: Path, traj: dict) -> None:
    """An operation's arrays, when there: all three, one row per frame and one column per UAV."""
    names = ("uav_phase", "uav_battery_pct", "base_xy_m")
    have = [k in traj for k in names]
    if not any(have):
        return
    shape = traj["uav_xy"].shape[:2]
    if not all(have) or traj["uav_phase"].shape != shape or traj["uav_battery_pct"].shape != shape \
            or traj["uav_phase"].dtype.kind not in "iu" or traj["uav_battery_pct"].dtype.kind != "f" \
            or traj["base_xy_m"].shape != (2,) or not np.all(np.isfinite(traj["base_xy_m"])):
        raise ViewError(f"{path}: not survnet's trajectories (the operation's arrays {', '.join(names)} do not fit "
                        f"uav_xy {traj['uav_xy'].shape})")


def load_run(run_dir: str | Path) -> tuple[dict, dict]:
    """Read a run folder: (trajectories.npz arrays, metrics.csv columns).

    When the folder has a summary.json (a run that ended, complete or partial), it is checked
    against its own digest and both files against the digests it records, so a file truncated or
    altered since is refused even where its format still parses.

    Raises:
        ViewError: the folder, trajectories.npz or metrics.csv is missing, unreadable or corrupt
            (the message starts with the file's path).
    """
    d = Path(run_dir)
    if not d.is_dir():
        raise ViewError(f"{d}: no such run folder")
    npz, csv_path = d / "trajectories.npz", d / "metrics.csv"
    if not npz.is_file():
        raise ViewError(f"{d}: no trajectories.npz (is this a survnet run folder?)")
    if not csv_path.is_file():
        raise ViewError(f"{d}: no metrics.csv")
    try:
        summary = read_summary(d / "summary.json")  # None: a run killed before it ended
        digests = summary.get("files", {}) if summary else {}
        for path in (npz, csv_path):
            check_digest(path, digests.get(path.name))
    except RunFileError as exc:
        raise ViewError(str(exc)) from None
    return read_trajectories(npz), read_metrics_csv(csv_path)
