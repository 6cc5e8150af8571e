"""The viewer page: one HTML file with its data and script inline (no CDN, opens from disk)."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

from bridge.view.files import check_target, replacing
from bridge.view.payload import MAX_FRAMES, load_run, prepare, to_payload

#: File written into the run folder by ``survnet view``.
PAGE_NAME = "view.html"


def _asset(name: str) -> str:
    return resources.files("bridge.view").joinpath(name).read_text(encoding="utf-8")


def render_html(payload: dict) -> str:
    """The page with ``payload`` (see :func:`bridge.view.payload.to_payload`) and the viewer inline.

    ``</`` is escaped in the JSON so that no string in it can close the ``<script>`` element.
    """
    data = json.dumps(payload, separators=(",", ":")).replace("</", "<\\/")
    page = _asset("page.html")
    # the script goes in first: the payload is data and must not be searched for placeholders
    page = page.replace("/*__VIEWER_JS__*/", _asset("viewer.js").replace("</", "<\\/"), 1)
    head, sep, tail = page.partition("/*__PAYLOAD__*/")
    return head + data + tail


def write_page(run_dir: str | Path, out: str | Path | None = None, max_frames: int = MAX_FRAMES) -> Path:
    """Write the replay page of ``run_dir`` (default ``run_dir/view.html``); returns its path.

    Raises:
        ViewError: the run folder is missing or has no readable trajectories.npz / metrics.csv, or
            the page's path holds something survnet did not write (bridge/view/files.py).
    """
    run_dir = Path(run_dir)
    traj, metrics = load_run(run_dir)
    path = check_target(Path(out) if out is not None else run_dir / PAGE_NAME)  # survnet's own page, or none
    vd = prepare(traj, metrics, max_frames)
    html = render_html(to_payload(vd, title=_title(run_dir))).encode("utf-8")
    with replacing(path) as tmp:
        tmp.write_bytes(html)
    return path


def _title(run_dir: Path) -> str:
    """Folder name, and planner / engine / seed from summary.json when it is there (a partial run has one too)."""
    try:
        s = json.loads((run_dir / "summary.json").read_text())
        return f"survnet · {run_dir.name} · {s['planner']} · {s['engine']} · seed {s['seed']}"
    except (OSError, ValueError, KeyError, TypeError):
        return f"survnet · {run_dir.name}"
