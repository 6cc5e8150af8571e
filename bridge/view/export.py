"""``survnet view RUN --export run.mp4|run.gif``: the viewer's picture as a video (matplotlib animation).

Same data as the page (:func:`bridge.view.payload.prepare`) and the same picture: ground agents
coloured by component rank, UAVs with their radio circles, UAV-UAV links and trails, and the
components / largest-component chart with a cursor. MP4 goes through ffmpeg (Debian's ``ffmpeg``
package) when it is on PATH; without it the video is written as a GIF (Pillow, a matplotlib
dependency) next to the requested name.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from bridge.view.payload import ViewData, ViewError, load_run, prepare

#: The page's palette (viewer.js): component rank 0 (largest), 1, ...; then OTHER.
PALETTE = ["#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#17becf", "#bcbd22", "#e377c2", "#7f7f7f", "#393b79"]
OTHER = "#b0b0b0"
UAV_COLOUR = "#d6006f"
TRAIL_STEPS = 1000


def _colours(rank: np.ndarray) -> list[str]:
    return [PALETTE[r] if r < len(PALETTE) else OTHER for r in rank]


def render(vd: ViewData, path: Path, frames: int = 300, fps: int = 20, writer: str = "gif") -> int:
    """Write ``frames`` frames (evenly over the run) of ``vd`` to ``path`` with ``writer`` ("ffmpeg"|"gif").

    Returns the number of frames written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle

    n_frames = len(vd.steps)
    if n_frames == 0:
        raise ViewError("the run has no recorded frames")
    pick = np.unique(np.linspace(0, n_frames - 1, min(frames, n_frames)).round().astype(int))
    size, radius = vd.field_size_m, vd.radio_range_m
    u = vd.uav_xy.shape[1]
    fig, (ax, ch) = plt.subplots(2, 1, figsize=(7.0, 8.4), gridspec_kw={"height_ratios": [4, 1.1]})
    ax.set(xlim=(0, size), ylim=(0, size), aspect="equal", xlabel="east (m)", ylabel="north (m)")
    circles = [ax.add_patch(Circle((0, 0), radius, fc=UAV_COLOUR, ec=UAV_COLOUR, alpha=0.08)) for _ in range(u)]
    trails = [ax.plot([], [], color=UAV_COLOUR, alpha=0.35, lw=1)[0] for _ in range(u)]
    links = ax.add_collection(LineCollection([], colors=UAV_COLOUR, linewidths=2, alpha=0.8))
    ground = ax.scatter(vd.ground_xy[0, :, 1], vd.ground_xy[0, :, 0], s=9, zorder=3)
    uavs = ax.scatter(vd.uav_xy[0, :, 1], vd.uav_xy[0, :, 0], s=70, c=UAV_COLOUR, edgecolors="white", zorder=4)
    title = ax.set_title("")
    m = vd.metrics
    steps = m["step"]
    ch.plot(steps, m["components"], color="#333", lw=0.7)
    ch.set_ylabel("components", fontsize=8)
    ch2 = ch.twinx()
    ch2.plot(steps, m["largest"], color="#1f77b4", lw=0.7)
    ch2.set_ylim(0, vd.ground_xy.shape[1])
    ch2.set_ylabel("largest", fontsize=8, color="#1f77b4")
    ch.set_xlim(steps[0] if len(steps) else 0, steps[-1] if len(steps) else 1)
    ch.set_xlabel("step", fontsize=8)
    cursor = ch.axvline(vd.steps[0], color="#ff2000", lw=1.5)
    fig.tight_layout()

    def draw(k: int):
        g, w, step = vd.ground_xy[k], vd.uav_xy[k], int(vd.steps[k])
        ground.set_offsets(np.column_stack([g[:, 1], g[:, 0]]))
        ground.set_color(_colours(vd.rank[k]))
        uavs.set_offsets(np.column_stack([w[:, 1], w[:, 0]]))
        k0 = int(np.searchsorted(vd.steps, step - TRAIL_STEPS))
        for a in range(u):
            circles[a].center = (w[a, 1], w[a, 0])
            trails[a].set_data(vd.uav_xy[k0:k + 1, a, 1], vd.uav_xy[k0:k + 1, a, 0])
        d = np.hypot(*(w[:, None, :] - w[None, :, :]).transpose(2, 0, 1))
        ia, ib = np.nonzero(np.triu(d <= radius, 1))
        links.set_segments([[(w[a, 1], w[a, 0]), (w[b, 1], w[b, 0])] for a, b in zip(ia, ib)])
        cursor.set_xdata([step, step])
        i = int(np.searchsorted(steps, step))
        comp = int(m["components"][i]) if i < len(steps) else "?"
        title.set_text(f"step {step}: {comp} components, R = {radius:g} m")
        return []

    anim = animation.FuncAnimation(fig, draw, frames=[int(k) for k in pick], blit=False)
    w = animation.FFMpegWriter(fps=fps) if writer == "ffmpeg" else animation.PillowWriter(fps=fps)
    anim.save(str(path), writer=w, dpi=100)
    plt.close(fig)
    return len(pick)


def export_video(run_dir, out, frames: int = 300, fps: int = 20) -> tuple[Path, str]:
    """Export ``run_dir`` to ``out`` (.mp4 or .gif); returns (written path, a note or "").

    An .mp4 without ffmpeg on PATH is written as .gif beside it, and the note says so.

    Raises:
        ViewError: bad run folder, or an extension other than .mp4 / .gif.
    """
    out = Path(out)
    ext = out.suffix.lower()
    if ext not in (".mp4", ".gif"):
        raise ViewError(f"{out}: --export writes .mp4 or .gif")
    traj, metrics = load_run(run_dir)
    vd = prepare(traj, metrics, max_frames=max(2, frames))
    note = ""
    writer = "gif"
    if ext == ".mp4":
        if shutil.which("ffmpeg"):
            writer = "ffmpeg"
        else:
            out = out.with_suffix(".gif")
            note = f"ffmpeg not found (apt-get install ffmpeg): writing {out} instead"
    render(vd, out, frames, fps, writer)
    return out, note
