"""Parameter records of the scan-insertion kernels, and the statistics they return.

numba takes a ``collections.namedtuple`` as one argument, typed field by field, so each
kernel gets a few records instead of twenty positional scalars. Build them with the
functions below: they fix every field's dtype, so that each kernel is compiled once.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

#: The inverse sensor model in log-odds, every field float32 (the map's dtype): the
#: increment of an occupied and of a free update, the clamping bounds, and the occupied
#: threshold.
LogOddsParams = namedtuple("LogOddsParams", ["l_hit", "l_miss", "l_min", "l_max", "l_occ"])

#: Grid geometry for the kernels: ``lower`` ``[ndim]`` float64, the minimum corner
#: (world frame, metres); ``resolution`` float64, the cell edge (metres); ``shape`` and
#: ``strides`` ``[ndim]`` int64, cells per axis and flat (C-order) strides in cells.
GridArrays = namedtuple("GridArrays", ["lower", "resolution", "shape", "strides"])

#: Range limits of a beam, float64 metres: returns at ``min_range`` or closer are dropped,
#: beams longer than ``max_range`` are truncated there and mark nothing occupied.
BeamLimits = namedtuple("BeamLimits", ["min_range", "max_range"])

#: How the beams of one scan clear the 2D map (float64 metres, world frame):
#: ``min_range``, ``max_range`` as in :data:`BeamLimits`; ``band``, True for the free-band
#: rule and False for the ceiling rule; ``ground_z``, the ground height under the sensor
#: (band rule); ``free_height``, the half-width of the free band around the ground (band
#: rule); ``ceiling_z``, the height below which beams clear (ceiling rule);
#: ``origin_spread``, the largest distance from the scan's origin to a beam's own origin
#: (0 with one origin for the scan).
Clearing2D = namedtuple(
    "Clearing2D",
    ["min_range", "max_range", "band", "ground_z", "free_height", "ceiling_z", "origin_spread"],
)

#: The storage of a 3D log-odds map, flat (C order): ``logodds`` ``[cells]`` float32;
#: ``stamp`` ``[cells]`` uint8, the id of the scan that last updated each cell (0: never
#: observed).
LogOddsArrays = namedtuple("LogOddsArrays", ["logodds", "stamp"])

#: The beams of one scan for the 3D insertion: ``points`` ``[N, 3]`` float64 endpoints
#: (world frame, metres, all finite); ``hit`` ``[N]`` bool, False for no-return rows;
#: ``origins``, the beam origins (world frame, metres): a ``(x, y, z)`` tuple for the
#: scan, or ``[N, 3]``, one per beam (:mod:`offroad.mapping.origins`); ``labels`` ``[N]``
#: int64 label ids (read only where label counts are kept); ``order`` ``[N]`` int64, the
#: order in which the beams clear (any permutation gives the same map;
#: :func:`offroad.mapping.beams.azimuth_order` is the fast one).
Beams3D = namedtuple("Beams3D", ["points", "hit", "origins", "labels", "order"])

#: The storage and per-scan scratch of the 2D map, flat (C order): ``logodds``, ``stamp``
#: as in :data:`LogOddsArrays`; ``changed`` ``[cells + 1]`` int64, the cells whose state
#: (-1 unknown, 0 free, 1 occupied) the latest scan flipped, their number last; ``mark``
#: ``[2 * cells]`` uint8 discretisation marks (``[0]``: no discretisation); ``occ_stamp``
#: ``[cells]`` uint8, the scan id on cells holding obstacle returns of that scan;
#: ``occ_zmax`` ``[cells]`` float64, the highest such return per cell (metres, world z);
#: ``blk_stamp`` uint8, the scan id on blocks holding obstacle returns of that scan (see
#: :mod:`offroad.mapping.blocks`).
Occupancy2DArrays = namedtuple(
    "Occupancy2DArrays",
    ["logodds", "stamp", "changed", "mark", "occ_stamp", "occ_zmax", "blk_stamp"],
)

# Indices into the ``[N_STATS]`` int64 statistics vector the insertion kernels return.
STAT_VALID = 0  # finite rays that were cast
STAT_HITS = 1  # returns inside max range with hit=True
STAT_NO_RETURN = 2  # rows with hit=False
STAT_BEYOND = 3  # hit=True returns beyond max range (truncated, clear only)
STAT_TOO_CLOSE = 4  # range <= min_range (dropped)
STAT_OCC_CELLS = 5  # cells updated as occupied
STAT_FREE_CELLS = 6  # cells updated as free
STAT_ENDPOINT_OUTSIDE = 7  # hits whose endpoint lies outside the grid
N_STATS = 8


def log_odds_params(
    l_hit: float, l_miss: float, l_min: float, l_max: float, l_occ: float
) -> LogOddsParams:
    """:data:`LogOddsParams` from log-odds values, cast to float32."""
    return LogOddsParams(*(np.float32(v) for v in (l_hit, l_miss, l_min, l_max, l_occ)))


def grid_arrays(lower, resolution: float, shape, strides) -> GridArrays:
    """:data:`GridArrays` from a grid's minimum corner (metres, world frame), cell edge
    (metres), shape and flat strides (cells)."""
    return GridArrays(
        np.asarray(lower, dtype=np.float64),
        float(resolution),
        np.asarray(shape, dtype=np.int64),
        np.asarray(strides, dtype=np.int64),
    )


def beam_limits(min_range: float, max_range: float) -> BeamLimits:
    """:data:`BeamLimits` in metres, as float64."""
    return BeamLimits(float(min_range), float(max_range))


def clearing_2d(
    min_range: float,
    max_range: float,
    band: bool,
    ground_z: float,
    free_height: float,
    ceiling_z: float,
    origin_spread: float = 0.0,
) -> Clearing2D:
    """:data:`Clearing2D` with fixed dtypes (bool ``band``, float64 metres otherwise)."""
    return Clearing2D(
        float(min_range),
        float(max_range),
        bool(band),
        float(ground_z),
        float(free_height),
        float(ceiling_z),
        float(origin_spread),
    )
