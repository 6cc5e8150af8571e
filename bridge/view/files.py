"""Where ``survnet view`` writes a page or a video: never over a file survnet did not write.

A page (``--out``) or a video (``--export``) replaces an existing file only if survnet wrote that
file: a regular file with :data:`SIGNATURE` in its first 64 KiB or its last 256 KiB (the page's
``<title>``; a GIF's comment extension, after its header; an MP4's comment tag, in the ``moov`` box
ffmpeg writes at the end). Anything else at that path (``notes.txt``, someone's own ``clip.gif``,
a folder, a symlink) is refused before anything is drawn, as ``survnet run --force`` refuses a
folder survnet did not write (bridge/run/owned_files.py). What is written goes to a hidden
temporary beside it first and is then renamed over it (bridge/run/atomic.py): an export stopped
midway leaves the old file, or none.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from bridge.run.atomic import atomic_path
from bridge.view.payload import ViewError

SIGNATURE = b"survnet view"
_HEAD_B, _TAIL_B = 64 << 10, 256 << 10


def written_by_survnet(path: Path) -> bool:
    """``path`` is a regular file that carries :data:`SIGNATURE` where survnet puts it (module doc)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(_HEAD_B)
            size = os.fstat(fh.fileno()).st_size
            tail = b""
            if size > _HEAD_B:
                fh.seek(max(size - _TAIL_B, _HEAD_B))
                tail = fh.read()
    except OSError:
        return False
    return SIGNATURE in head or SIGNATURE in tail


def check_target(path: str | Path) -> Path:
    """``path`` as a place this command may write (module doc); ViewError, naming it, if not."""
    path = Path(path)
    if path.is_symlink() or (path.exists() and not path.is_file()):
        what = "a folder" if path.is_dir() and not path.is_symlink() else "not a regular file"
        raise ViewError(f"{path}: is {what}; give the name of a file to write")
    if not path.parent.is_dir():
        raise ViewError(f"{path}: no such folder {path.parent}")
    if path.exists() and not written_by_survnet(path):
        raise ViewError(f"{path}: exists and survnet did not write it; give another name or move it away "
                        "(nothing was written)")
    return path


@contextlib.contextmanager
def replacing(path: Path) -> Iterator[Path]:
    """:func:`bridge.run.atomic.atomic_path` of ``path``: a temporary name to write, renamed over
    ``path`` once written whole; an OSError (a full disk, no permission) is a ViewError naming it."""
    try:
        with atomic_path(path) as tmp:
            yield tmp
    except OSError as exc:
        raise ViewError(f"{path}: cannot write it ({exc.strerror or exc})") from None
