"""Per-beam bookkeeping shared by the insertion kernels: length, truncation, statistics,
and the order in which a scan's beams are traversed."""

from __future__ import annotations

import numpy as np
from numba import njit

from offroad.mapping.origins import beam_origin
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

#: Azimuth bins of :func:`azimuth_order` (0.35 degrees each).
AZIMUTH_BINS = 1024


@njit(cache=True, nogil=True, inline="always")
def beam_length2(points, i, o):
    """Squared length of the beam from ``o`` (``(x, y, z)``, metres) to row ``i`` of
    ``points`` (square metres)."""
    dx = points[i, 0] - o[0]
    dy = points[i, 1] - o[1]
    dz = points[i, 2] - o[2]
    return dx * dx + dy * dy + dz * dz


@njit(cache=True, nogil=True, inline="always")
def beam_length(points, i, o):
    """Length of the beam from ``o`` (``(x, y, z)``, metres) to row ``i`` of ``points``
    (metres)."""
    return np.sqrt(beam_length2(points, i, o))


#: Relative slack of :func:`in_range`'s squared-length test: a beam whose squared length
#: lies this close to a squared limit is decided by the square root instead.
RANGE2_SLACK = 1e-9


@njit(cache=True, nogil=True, inline="always")
def in_range(points, i, o, limits):
    """Whether the beam from ``o`` to row ``i`` of ``points`` (metres) is longer than
    ``limits.min_range`` and at most ``limits.max_range``: the test on
    :func:`beam_length`, bit for bit, with a square root only for a beam within a
    relative :data:`RANGE2_SLACK` of a limit (or shorter than 1e-150 m)."""
    r2 = beam_length2(points, i, o)
    lo2 = max(limits.min_range * limits.min_range * (1.0 + RANGE2_SLACK), 1e-300)
    if r2 > lo2 and r2 < limits.max_range * limits.max_range * (1.0 - RANGE2_SLACK):
        return True
    r = np.sqrt(r2)
    return r > limits.min_range and r <= limits.max_range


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


@njit(cache=True, nogil=True, inline="always")
def pseudo_azimuth(dx, dy):
    """A stand-in for the azimuth ``atan2(dy, dx)`` of the direction ``(dx, dy)``,
    increasing with it and in ``[0, 4)`` (the "diamond angle": no trigonometry); 0 for a
    vertical beam."""
    if dx == 0.0 and dy == 0.0:
        return 0.0
    if dy >= 0.0:
        if dx >= 0.0:
            return dy / (dx + dy)
        return 1.0 - dx / (dy - dx)
    if dx < 0.0:
        return 2.0 - dy / (-dx - dy)
    return 3.0 + dx / (dx - dy)


@njit(cache=True, nogil=True)
def azimuth_order(points, origins, n_bins):
    """The beams' rows sorted by azimuth bin (a counting sort, stable within a bin).

    A spinning LiDAR delivers its scan ring by ring, so consecutive beams of one ring
    sweep the whole map before the next ring comes back to the same columns. Traversed
    by azimuth, the beams that cross the same map columns follow one another while those
    columns are still in the cache. Where the order does not change the result (the
    once-per-scan update rule), this is the same map, faster.

    Args:
        points: ``[N, 3]`` float64 beam ends, metres.
        origins: Beam origins, metres, in the frame of ``points``: a ``(x, y, z)``
            tuple, or ``[N, 3]`` (:mod:`offroad.mapping.origins`).
        n_bins: Azimuth bins over the full turn (>= 1).

    Returns:
        ``[N]`` int64 row order.
    """
    n = points.shape[0]
    bins = np.empty(n, np.int64)
    start = np.zeros(n_bins + 1, np.int64)
    scale = n_bins / 4.0
    for i in range(n):
        o = beam_origin(origins, i)
        a = pseudo_azimuth(points[i, 0] - o[0], points[i, 1] - o[1]) * scale
        # NaN where a difference overflows (ends near the float64 limit): bin 0, never a
        # wild index
        b = min(n_bins - 1, int(a)) if a > 0.0 else 0
        bins[i] = b
        start[b + 1] += 1
    for b in range(n_bins):
        start[b + 1] += start[b]
    order = np.empty(n, np.int64)
    for i in range(n):
        b = bins[i]
        order[start[b]] = i
        start[b] += 1
    return order
