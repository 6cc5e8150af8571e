"""Files that are either absent, the old version, or complete: never half-written.

Every file of a run folder (outputs and checkpoints) is written to a hidden temporary name in the
same folder, flushed and fsynced, then renamed over the final name (``os.replace`` is atomic on
one file system). A process killed mid-write (SIGKILL, a full disk, a file-size limit) leaves the
old file untouched and at most a ``.*.tmp-*`` file, which :func:`remove_temporaries` clears.

What is read back is checked: a file truncated or altered afterwards (a copy cut short, a bad
disk, an edit) is a :class:`RunFileError` naming the file, never a traceback. summary.json holds
the sha256 of metrics.csv and trajectories.npz, and its own (bridge.run.outputs); a checkpoint holds
its own and its frames' (bridge.run.checkpoint).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import secrets
import tempfile
from pathlib import Path
from typing import IO, Iterator

from bridge.run.errors import one_line

TMP_MARK = ".tmp-"
MAX_JSON_BYTES = 256 << 20  # a summary.json / run.json larger than this is not one survnet wrote


class RunFileError(ValueError):
    """A file of a run folder is unreadable, truncated or altered; the message starts with its path."""


def sha256_hex(data: bytes) -> str:
    """``sha256:<hex>`` of ``data``: how run folders name their files' digests."""
    return "sha256:" + hashlib.sha256(data).hexdigest()


def file_sha256(path: Path) -> str:
    """``sha256:<hex>`` of a file's bytes (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return "sha256:" + h.hexdigest()


def check_digest(path: Path, digest: str | None) -> None:
    """Raise RunFileError unless ``path``'s bytes have ``digest`` (None: nothing recorded, no check)."""
    if digest is None:
        return
    try:
        actual = file_sha256(path)
    except OSError as exc:
        raise RunFileError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if actual != digest:
        raise RunFileError(f"{path}: corrupt: its sha256 is not the one summary.json recorded "
                           "(truncated or altered since the run wrote it)")


def read_json(path: Path) -> object:
    """A JSON file survnet wrote, parsed; RunFileError if it cannot be (FileNotFoundError passes)."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_JSON_BYTES + 1)
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise RunFileError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if len(raw) > MAX_JSON_BYTES:
        raise RunFileError(f"{path}: larger than {MAX_JSON_BYTES >> 20} MiB: not a file survnet wrote")

    def refuse(name):
        raise ValueError(f"{name} is not JSON")

    try:
        return json.loads(raw.decode("utf-8"), parse_constant=refuse)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise RunFileError(f"{path}: corrupt: not the JSON survnet writes ({one_line(exc, 200)})") from None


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


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """:func:`atomic_file` for a writer that needs a file name (an image encoder, ffmpeg): yields a
    hidden temporary sibling of ``path``, not created yet; once the block ends without an exception
    the file written there is fsynced and replaces ``path``. On any exception (KeyboardInterrupt
    too) it is removed and ``path`` keeps its old contents (or stays absent)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}{TMP_MARK}{secrets.token_hex(4)}")
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fchmod(fd, FILE_MODE)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)  # (gone already once replaced)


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
