"""``survnet view RUN --export run.mp4|run.gif``: the viewer's picture as a video (matplotlib, blitted).

Same data as the page (:func:`bridge.view.payload.prepare`) and the same picture: ground agents
coloured by component rank, UAVs with their radio circles, UAV-UAV links and trails, and the
components / largest-component chart with a cursor; an operation's base, each UAV's battery, the
UAVs going home (amber ring), on the ground (hollow) and lost (grey), relays only on station.
MP4 goes through ffmpeg (Debian's ``ffmpeg`` package) when it is on PATH; without it the video is
written as a GIF (Pillow, a matplotlib dependency) next to the requested name.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # before pyplot: files only, no display (as bridge/run/figures.py)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402
from PIL import Image  # noqa: E402

from bridge.view.files import SIGNATURE, check_target, replacing  # noqa: E402
from bridge.view.payload import ViewData, ViewError, load_run, prepare, relaying

#: The page's palette (viewer.js): component rank 0 (largest), 1, ...; then OTHER.
PALETTE = ["#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#17becf", "#bcbd22", "#e377c2", "#7f7f7f", "#393b79"]
OTHER = "#b0b0b0"
UAV_COLOUR = "#d6006f"
BASE_COLOUR, HOME_COLOUR, LOST_COLOUR = "#00806a", "#ffa000", "#505050"  # viewer.js's, for an operation
TRAIL_STEPS = 1000


def _colours(rank: np.ndarray) -> list[str]:
    return [PALETTE[r] if r < len(PALETTE) else OTHER for r in rank]


def _uav_style(phase: np.ndarray) -> tuple[list[str], list[str], list[float]]:
    """Face colours, edge colours and edge widths of the UAV markers for one frame's relief phases
    (bridge/models/relief.py Phase): going home (1, 2) ringed amber, on the ground (3, 4) hollow,
    lost (-1) grey; on station and flying out as ever."""
    face, edge, width = [], [], []
    for p in phase.tolist():
        home, ground = p in (1, 2), p in (3, 4)
        face.append(LOST_COLOUR if p == -1 else "white" if ground else UAV_COLOUR)
        edge.append(HOME_COLOUR if home else UAV_COLOUR if ground else "white")
        width.append(3.0 if home or ground else 1.0)
    return face, edge, width


def render(vd: ViewData, path: Path, frames: int = 300, fps: int = 20, writer: str = "gif") -> int:
    """Write ``frames`` frames (evenly over the run) of ``vd`` to ``path`` with ``writer`` ("ffmpeg"|"gif").

    Blitting: axes, ticks and the chart's 22000-point lines are drawn once; each frame restores
    that background and redraws only the moving artists (~10x faster than a full redraw).

    Returns the number of frames written.
    """
    n_frames = len(vd.steps)
    if n_frames == 0:
        raise ViewError("the run has no recorded frames")
    pick = np.unique(np.linspace(0, n_frames - 1, min(frames, n_frames)).round().astype(int))
    size, radius = vd.field_size_m, vd.radio_range_m
    u = vd.uav_xy.shape[1]
    # 700 x 840 px (even, as yuv420p needs); GIFs at 80 dpi, as every frame is held in memory
    fig, (ax, ch) = plt.subplots(2, 1, figsize=(7.0, 8.4), dpi=100 if writer == "ffmpeg" else 80,
                                 gridspec_kw={"height_ratios": [4, 1.1]})
    ax.set(xlim=(0, size), ylim=(0, size), aspect="equal", xlabel="east (m)", ylabel="north (m)")
    kw = {"animated": True}
    circles = [ax.add_patch(Circle((0, 0), radius, fc=UAV_COLOUR, ec=UAV_COLOUR, alpha=0.08, **kw)) for _ in range(u)]
    trails = [ax.plot([], [], color=UAV_COLOUR, alpha=0.35, lw=1, **kw)[0] for _ in range(u)]
    links = ax.add_collection(LineCollection([], colors=UAV_COLOUR, linewidths=2, alpha=0.8, **kw))
    ground = ax.scatter(vd.ground_xy[0, :, 1], vd.ground_xy[0, :, 0], s=9, zorder=3, **kw)
    uavs = ax.scatter(vd.uav_xy[0, :, 1], vd.uav_xy[0, :, 0], s=70, c=UAV_COLOUR, edgecolors="white", zorder=4, **kw)
    ax.set_title(" ")  # reserves the title's room in tight_layout; the animated text below fills it
    title = ax.text(0.5, 1.01, "", transform=ax.transAxes, ha="center", va="bottom", **kw)
    base = []  # drawn each frame after the radio circles, which would tint it, before the UAVs
    if vd.base_xy_m is not None:
        bx, by = vd.base_xy_m
        base = [ax.scatter([by], [bx], marker="s", s=160, c=BASE_COLOUR, edgecolors="white", **kw),
                ax.annotate("base", (by, bx), xytext=(0, -18), textcoords="offset points", ha="center", fontsize=8,
                            color=BASE_COLOUR, fontweight="bold", **kw)]
    battery = [ax.text(0, 0, "", fontsize=7, zorder=5, **kw) for _ in range(u)] if vd.phase is not None else []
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
    cursor = ch2.axvline(vd.steps[0], color="#ff2000", lw=1.5, **kw)
    fig.tight_layout()
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)

    def draw(k: int) -> np.ndarray:
        g, w, step = vd.ground_xy[k], vd.uav_xy[k], int(vd.steps[k])
        ground.set_offsets(np.column_stack([g[:, 1], g[:, 0]]))
        ground.set_color(_colours(vd.rank[k]))
        uavs.set_offsets(np.column_stack([w[:, 1], w[:, 0]]))
        k0 = int(np.searchsorted(vd.steps, step - TRAIL_STEPS))
        relay = relaying(None if vd.phase is None else vd.phase[k], u)
        for a in range(u):
            circles[a].center = (w[a, 1], w[a, 0])
            circles[a].set_visible(bool(relay[a]))
            trails[a].set_data(vd.uav_xy[k0:k + 1, a, 1], vd.uav_xy[k0:k + 1, a, 0])
        if vd.phase is not None:
            face, edge, width = _uav_style(vd.phase[k])
            uavs.set_facecolors(face)
            uavs.set_edgecolors(edge)
            uavs.set_linewidths(width)
            for a, text in enumerate(battery):
                pct = vd.battery_pct[k, a]
                text.set_position((w[a, 1] + 12, w[a, 0] - 28))
                text.set_text(f"{pct:.0f}%" if np.isfinite(pct) and vd.phase[k, a] not in (3, 4) else "")
        d = np.hypot(*(w[:, None, :] - w[None, :, :]).transpose(2, 0, 1))
        ia, ib = np.nonzero(np.triu((d <= radius) & relay[:, None] & relay[None, :], 1))
        links.set_segments([[(w[a, 1], w[a, 0]), (w[b, 1], w[b, 0])] for a, b in zip(ia, ib)])
        cursor.set_xdata([step, step])
        i = int(np.searchsorted(steps, step))
        comp = int(m["components"][i]) if i < len(steps) else "?"
        title.set_text(f"step {step}: {comp} components, R = {radius:g} m")
        canvas.restore_region(background)
        for artist in (*circles, *trails, links, ground, *base, uavs, *battery, title):
            ax.draw_artist(artist)
        ch2.draw_artist(cursor)
        return np.asarray(canvas.buffer_rgba())[:, :, :3]

    try:
        if writer == "ffmpeg":
            _write_mp4(path, (draw(int(k)) for k in pick), fps, canvas.get_width_height())
        else:
            _write_gif(path, (draw(int(k)) for k in pick), fps)
    finally:
        plt.close(fig)
    return len(pick)


def _write_gif(path: Path, frames, fps: int) -> None:
    # palette images (1 byte/pixel) as they come, so a 300-frame GIF holds ~100 MB, not ~500
    imgs = [Image.fromarray(f).convert("P", palette=Image.Palette.ADAPTIVE, colors=256) for f in frames]
    # the comment marks the file as survnet's: a later export may replace it (bridge/view/files.py)
    imgs[0].save(path, format="GIF", save_all=True, append_images=imgs[1:], duration=round(1000 / fps), loop=0,
                 comment=SIGNATURE)


def _write_mp4(path: Path, frames, fps: int, size: tuple[int, int]) -> None:
    w, h = size
    cmd = ["ffmpeg", "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}",
           "-r", str(fps), "-i", "-", "-pix_fmt", "yuv420p", "-vcodec", "libx264",
           "-metadata", f"comment={SIGNATURE.decode()}", "-f", "mp4", str(path)]  # (a temporary name: -f)
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        for f in frames:
            proc.stdin.write(np.ascontiguousarray(f).tobytes())
        proc.stdin.close()
        err = proc.stderr.read().decode(errors="replace")
        if proc.wait() != 0:
            raise ViewError(f"ffmpeg failed: {err.strip()[-300:]}")
    finally:
        if proc.poll() is None:
            proc.kill()


def export_video(run_dir, out, frames: int = 300, fps: int = 20) -> tuple[Path, str]:
    """Export ``run_dir`` to ``out`` (.mp4 or .gif); returns (written path, a note or "").

    An .mp4 without ffmpeg on PATH is written as .gif beside it, and the note says so.

    Raises:
        ViewError: bad run folder, an extension other than .mp4 / .gif, or a path that holds
            something survnet did not write (bridge/view/files.py).
    """
    out = Path(out)
    ext = out.suffix.lower()
    if ext not in (".mp4", ".gif"):
        raise ViewError(f"{out}: --export writes .mp4 or .gif")
    note = ""
    writer = "gif"
    if ext == ".mp4":
        if shutil.which("ffmpeg"):
            writer = "ffmpeg"
        else:
            out = out.with_suffix(".gif")
            note = f"ffmpeg not found (apt-get install ffmpeg): writing {out} instead"
    traj, metrics = load_run(run_dir)
    check_target(out)  # before the minutes of drawing: nothing is written over a file survnet did not write
    vd = prepare(traj, metrics, max_frames=max(2, frames))
    with replacing(out) as tmp:
        render(vd, tmp, frames, fps, writer)
    return out, note
