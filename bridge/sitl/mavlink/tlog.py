"""MAVProxy-style telemetry logs: each raw MAVLink frame preceded by its 8-byte big-endian timestamp.

The timestamp is microseconds since the Unix epoch (what MAVProxy writes and what pymavlink's
``mavlogdump.py`` reads). Both directions of a link go into one file, in the order they happened.
"""

from __future__ import annotations

import struct
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

_HEADER = struct.Struct(">Q")


class TlogWriter:
    """A ``.tlog`` file for one link (a new file: an old one of that name is replaced).

    Args:
        path: file to create (parent folders are made).
        epoch_us: microseconds added to every timestamp (the run's wall-clock start, so that a
            lockstep run's simulated seconds show as plausible dates).
    """

    def __init__(self, path: str | Path, epoch_us: int = 0) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb", buffering=1 << 16)  # one flight per file, never appended
        self._epoch_us = int(epoch_us)
        self.frames = 0

    def write(self, frame: bytes, time_s: float) -> None:
        """Log one complete frame at ``time_s`` seconds after the epoch."""
        if self._fh.closed:
            return
        self._fh.write(_HEADER.pack(self._epoch_us + int(round(time_s * 1e6))))
        self._fh.write(frame)
        self.frames += 1

    def write_all(self, frames: list[bytes], time_s: float) -> None:
        """Log several complete frames, all at ``time_s`` (one record each, as :meth:`write` would)."""
        if self._fh.closed or not frames:
            return
        head = _HEADER.pack(self._epoch_us + int(round(time_s * 1e6)))
        self._fh.write(head + head.join(frames))
        self.frames += len(frames)

    def flush(self) -> None:
        """Push buffered frames to the file (called on shutdown and on faults)."""
        if not self._fh.closed:
            self._fh.flush()

    def close(self) -> None:
        """Flush and close; later writes are ignored."""
        if not self._fh.closed:
            self._fh.close()


def read_tlog(path: str | Path) -> list[tuple[int, bytes]]:
    """``(timestamp_us, frame)`` pairs of a tlog written by :class:`TlogWriter` (for tests)."""
    data = Path(path).read_bytes()
    out = []
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    i = 0
    while i + 8 <= len(data):
        (ts,) = _HEADER.unpack_from(data, i)
        i += 8
        start = i
        while i < len(data):
            m = mav.parse_char(data[i:i + 1])
            i += 1
            if m is not None:
                out.append((ts, bytes(data[start:i])))
                break
    return out
