"""Files that are either absent, the old version, or complete: never half-written.

Every file of a run folder (outputs and checkpoints) is written to a hidden temporary name in the
same folder, flushed and fsynced, then renamed over the final name (``os.replace`` is atomic on
one file system). A process killed mid-write (SIGKILL, a full disk, a file-size limit) leaves the
old file untouched and at most a ``.*.tmp-*`` file, which :func:`remove_temporaries` clears.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import IO, Iterator

TMP_MARK = ".tmp-"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: mkstemp makes 0600 files; outputs get the mode a plain open() would give them (0666 & ~umask)
FILE_MODE = 0o666 & ~_umask()


@contextlib.contextmanager
def atomic_file(path: Path, mode: str = "wb", **open_kw) -> Iterator[IO]:
    """Open a temporary sibling of ``path`` for writing; on success it replaces ``path``.

    On any exception (including KeyboardInterrupt) the temporary file is removed and ``path`` keeps
    its old contents (or stays absent).
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}{TMP_MARK}", dir=path.parent)
    try:
        os.fchmod(fd, FILE_MODE)
        with os.fdopen(fd, mode, **open_kw) as fh:
            yield fh
            fh.flush()
            # fsync before the rename: after a power loss the new name must not point at no data
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_file`)."""
    with atomic_file(path, "wb") as fh:
        fh.write(data)


def remove_temporaries(folder: Path) -> int:
    """Remove what killed writers left in ``folder`` (``.NAME.tmp-*`` files); returns how many."""
    n = 0
    for p in Path(folder).glob(f".*{TMP_MARK}*"):
        if p.is_file():
            with contextlib.suppress(OSError):
                p.unlink()
                n += 1
    return n
