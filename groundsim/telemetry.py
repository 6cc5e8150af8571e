"""What a UAV can hear of the ground swarm: the agents within its radio range.

This is the world-side range filter shared by both engines. The in-process engine calls it directly;
the SITL engine sends the same selection as MAVLink messages.
"""

from __future__ import annotations

import numpy as np

from groundsim._kernels import hearing_kernel


def agents_in_range(ground_xy_m: np.ndarray, centre_xy_m: np.ndarray, range_m: float) -> np.ndarray:
    """Indices of ground agents within ``range_m`` (inclusive) of ``centre_xy_m``.

    Args:
        ground_xy_m: ``(N, 2)`` positions, metres.
        centre_xy_m: ``(2,)`` the listener's position, metres.
        range_m: radio range, metres.

    Returns:
        ``(k,)`` int64 indices in increasing order.
    """
    return hearing(ground_xy_m, np.asarray(centre_xy_m, dtype=np.float64).reshape(1, 2), range_m)[0].nonzero()[0]


def hearing(ground_xy_m: np.ndarray, centres_xy_m: np.ndarray, range_m: float) -> np.ndarray:
    """``(U, N)`` bool: agent ``n`` within ``range_m`` (inclusive) of listener ``u`` (all listeners at once).

    Args:
        ground_xy_m: ``(N, 2)`` positions, metres.
        centres_xy_m: ``(U, 2)`` the listeners' positions, metres.
        range_m: radio range, metres.
    """
    # compiled: the broadcasting version was six array calls on a few hundred values per step
    return hearing_kernel(np.ascontiguousarray(ground_xy_m, dtype=np.float64),
                          np.ascontiguousarray(centres_xy_m, dtype=np.float64).reshape(-1, 2), float(range_m))
