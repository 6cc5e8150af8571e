"""ADSB_VEHICLE frames built and cut in compiled loops (bridge/sitl/mavlink/framing.py and codec.py own the format).

Why compiled: the ground station sends one ADSB_VEHICLE frame per heard agent per UAV per step
(about 350 a step in the paper run), and per frame Python work (slicing, concatenating, two CRC
calls) was most of the sitl engine's ground-report cost. The bytes are the ones pymavlink writes and
accepts: CRC-16/MCRF4XX (X.25) over the frame after the magic, then the message's crc_extra;
tests/sitl/mavlink/test_fast_codec.py checks both kernels against pymavlink.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_MAGIC_V2 = 0xFD
_HEADER = 10  # magic, len, incompat, compat, seq, sysid, compid, msgid (3 bytes)


@njit(cache=True, inline="always")
def _crc_add(crc, b):
    tmp = (b ^ (crc & 0xFF)) & 0xFF
    tmp = (tmp ^ (tmp << 4)) & 0xFF
    return ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF


@njit(cache=True)
def frame_block(payloads, n, size, sysid, compid, seq0, msgid, crc_extra):
    """``n`` unsigned MAVLink 2 frames of the ``size``-byte payloads (``payloads``, uint8, back to back)
    with sequence numbers from ``seq0`` (mod 256), back to back in one uint8 array."""
    flen = _HEADER + size + 2
    out = np.empty(n * flen, dtype=np.uint8)
    for k in range(n):
        o = k * flen
        out[o] = _MAGIC_V2
        out[o + 1] = size
        out[o + 2] = 0
        out[o + 3] = 0
        out[o + 4] = (seq0 + k) & 0xFF
        out[o + 5] = sysid
        out[o + 6] = compid
        out[o + 7] = msgid & 0xFF
        out[o + 8] = (msgid >> 8) & 0xFF
        out[o + 9] = msgid >> 16
        p = k * size
        for j in range(size):
            out[o + _HEADER + j] = payloads[p + j]
        crc = 0xFFFF
        for j in range(1, _HEADER + size):
            crc = _crc_add(crc, out[o + j])
        crc = _crc_add(crc, crc_extra)
        out[o + _HEADER + size] = crc & 0xFF
        out[o + _HEADER + size + 1] = crc >> 8
    return out


@njit(cache=True)
def scan_frames(buf, i, msgid, size, crc_extra, payloads, starts):
    """Cut consecutive good unsigned MAVLink 2 ``msgid`` frames of one sender from ``buf[i:]``.

    A frame is taken while it is whole, unsigned with no unknown flags, of message ``msgid``, at
    most ``size`` payload bytes, from the first frame's sysid, and its CRC (with ``crc_extra``) is
    right; the first other one stops the scan (the caller's general parser handles it, with its
    resync rules). Each payload is written zero-padded to ``size`` bytes into row k of
    ``payloads``, its frame's start offset into ``starts[k]``.

    Returns:
        (end offset, frames taken, their sysid or -1 when none).
    """
    n = buf.shape[0]
    count = 0
    src = -1
    while i + _HEADER + 2 <= n:
        if buf[i] != _MAGIC_V2 or buf[i + 2] != 0:
            break
        ln = buf[i + 1]
        end = i + _HEADER + ln + 2
        if end > n or ln > size:
            break
        if (buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)) != msgid:
            break
        if src >= 0 and buf[i + 5] != src:
            break
        crc = 0xFFFF
        for j in range(i + 1, i + _HEADER + ln):
            crc = _crc_add(crc, buf[j])
        crc = _crc_add(crc, crc_extra)
        if (buf[end - 2] | (buf[end - 1] << 8)) != crc:
            break
        src = buf[i + 5]
        for j in range(ln):
            payloads[count, j] = buf[i + _HEADER + j]
        for j in range(ln, size):
            payloads[count, j] = 0
        starts[count] = i
        count += 1
        i = end
    return i, count, src
