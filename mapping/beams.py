"""Per-beam bookkeeping shared by the insertion kernels: length, truncation, statistics."""

from __future__ import annotations

import numpy as np
from numba import njit

from offroad.mapping.records import (
    STAT_BEYOND,
    STAT_HITS,
    STAT_NO_RETURN,
    STAT_TOO_CLOSE,
    STAT_VALID,
)

# What a beam is, from its range and hit flag (see classify_beam).
BEAM_TOO_CLOSE = 0  # range <= min_range: dropped
BEAM_TRUNCATED = 1  # range > max_range: cut at max range, clears only
BEAM_NO_RETURN = 2  # hit=False within max range: clears only
BEAM_HIT = 3  # a return within the range limits: may mark its end cell


@njit(cache=True, nogil=True, inline="always")
def beam_length(points, i, o):
    """Length of the beam from ``o`` (``(x, y, z)``, metres) to row ``i`` of ``points``
    (metres)."""
    dx = points[i, 0] - o[0]
    dy = points[i, 1] - o[1]
    dz = points[i, 2] - o[2]
    return np.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True, nogil=True, inline="always")
def truncated_end(points, i, o, r, max_range):
    """End ``(x, y, z)`` (metres, frame of ``points``) of the beam from ``o`` to row
    ``i``, of length ``r``, cut at ``max_range``."""
    s = max_range / r
    return (
        o[0] + (points[i, 0] - o[0]) * s,
        o[1] + (points[i, 1] - o[1]) * s,
        o[2] + (points[i, 2] - o[2]) * s,
    )


@njit(cache=True, nogil=True, inline="always")
def classify_beam(stats, r, hit, limits):
    """What a beam of length ``r`` (metres) and hit flag ``hit`` is, counted in
    ``stats`` (``STAT_TOO_CLOSE``, ``STAT_VALID`` and one of ``STAT_BEYOND``,
    ``STAT_NO_RETURN``, ``STAT_HITS``).

    Args:
        stats: ``[N_STATS]`` int64 statistics (modified in place).
        r: Beam length, metres.
        hit: False for a no-return row.
        limits: A record with ``min_range`` and ``max_range`` (metres).

    Returns:
        One of the ``BEAM_*`` constants.
    """
    if r <= limits.min_range:
        stats[STAT_TOO_CLOSE] += 1
        return BEAM_TOO_CLOSE
    stats[STAT_VALID] += 1
    if r > limits.max_range:
        if hit:
            stats[STAT_BEYOND] += 1
        else:
            stats[STAT_NO_RETURN] += 1
        return BEAM_TRUNCATED
    if not hit:
        stats[STAT_NO_RETURN] += 1
        return BEAM_NO_RETURN
    stats[STAT_HITS] += 1
    return BEAM_HIT
