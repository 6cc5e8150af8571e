"""Argument parsing and dispatch of ``survnet view`` and ``survnet run --live`` (wired in bridge/cli.py)."""

from __future__ import annotations

import argparse
import sys
import webbrowser

from bridge.run.interrupts import sigterm_as_interrupt
from bridge.view.live import LivePublisher
from bridge.view.page import write_page
from bridge.view.payload import MAX_FRAMES, ViewError

EXIT_OK, EXIT_USAGE, EXIT_INTERRUPTED = 0, 2, 130


def add_view_parser(sub, func) -> None:
    """Add the ``view`` subcommand to ``sub`` (argparse subparsers), dispatching to ``func``."""
    v = sub.add_parser("view", help="replay a run folder in the browser (one self-contained HTML file), or export a video")
    v.add_argument("run_dir", help="a run's output folder (trajectories.npz, metrics.csv)")
    v.add_argument("--out", help="where to write the page (default RUN_DIR/view.html)")
    v.add_argument("--max-frames", type=int, default=MAX_FRAMES,
                   help=f"frames sent to the page; longer runs keep every k-th frame (default {MAX_FRAMES})")
    v.add_argument("--no-open", action="store_true", help="write the page, do not open a browser")
    v.add_argument("--export", metavar="FILE.mp4|FILE.gif",
                   help="render the same picture as a video instead (mp4 needs ffmpeg; GIF otherwise)")
    v.add_argument("--export-frames", type=int, default=300, help="video frames, evenly over the run (default 300)")
    v.add_argument("--fps", type=int, default=20, help="video frames per second (default 20)")
    v.set_defaults(func=func)


def view_main(args: argparse.Namespace) -> int:
    """Run ``survnet view``; bad input is ``survnet: error: ...`` and exit status 2."""
    if args.max_frames < 2 or args.export_frames < 1 or args.fps < 1:
        return _error("--max-frames must be >= 2, --export-frames and --fps >= 1")
    try:
        # an export takes minutes: Ctrl-C or a kill stops it, leaving the old file or none (bridge/view/files.py)
        with sigterm_as_interrupt():
            if args.export:
                from bridge.view.export import export_video  # noqa: PLC0415 - matplotlib (0.4 s) only for --export

                path, note = export_video(args.run_dir, args.export, args.export_frames, args.fps)
                if note:
                    print(note, file=sys.stderr)
                print(f"wrote {path}")
                return EXIT_OK
            path = write_page(args.run_dir, args.out, args.max_frames)
    except ViewError as exc:
        return _error(str(exc))
    except KeyboardInterrupt:
        print("survnet: interrupted: nothing written", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f"wrote {path} (self-contained; open it in any browser)")
    if not args.no_open:
        webbrowser.open(path.resolve().as_uri())
    return EXIT_OK


def _error(msg: str) -> int:
    print(f"survnet: error: {msg}", file=sys.stderr)
    return EXIT_USAGE


def add_live_args(run: argparse.ArgumentParser) -> None:
    """``survnet run`` flags of the live view."""
    run.add_argument("--live", action="store_true",
                     help="serve a live view of the run on 127.0.0.1 (printed URL) and open it in the browser")
    run.add_argument("--live-port", type=int, default=0, help="port of the live view (default: a free one)")
    run.add_argument("--no-open", action="store_true", help="with --live: print the URL, do not open a browser")


def start_live(args: argparse.Namespace, scenario):
    """The :class:`~bridge.view.live.LivePublisher` of ``survnet run --live`` (started), or None."""
    if not getattr(args, "live", False):
        return None
    pub = LivePublisher.for_scenario(scenario, port=args.live_port)
    pub.start()
    print(f"live view: {pub.url}", flush=True)
    if not args.no_open:
        webbrowser.open(pub.url)
    return pub
