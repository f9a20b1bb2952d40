"""Where the beams of a scan start, as the compiled kernels take it.

A scan's beams start at the sensor's one origin, or, for a sweep taken while moving, each
at the sensor's position when it was fired. Kernels take ``origins`` as either

* a ``(x, y, z)`` float tuple, metres: one origin for the scan; or
* an ``[N, 3]`` float64 array, metres: one row per beam.

The helpers here are specialised on that type when a kernel compiles
(``numba.extending.overload``), so a kernel called with one origin compiles to the code
it had before per-beam origins existed: no array read and no branch per beam. With an
array the kernel is compiled again, reading each beam's row.
"""

from __future__ import annotations

import numpy as np
from numba import types
from numba.extending import overload


def kernel_origins(beam_origins: np.ndarray, per_beam: bool):
    """What a kernel takes (see the module docstring) for a scan's ``[K, 3]`` beam
    origins (:attr:`offroad.mapping.scan.Scan.beam_origins`): the first row as a tuple
    unless ``per_beam``."""
    if per_beam:
        return np.ascontiguousarray(beam_origins, dtype=np.float64)
    o = beam_origins[0]
    return (float(o[0]), float(o[1]), float(o[2]))


def checked_origins(origin_world, n: int, name: str = "origin_world"):
    """Kernel origins of ``n`` points from a caller's ``origin_world``: ``[3]`` (or
    ``[1, 3]``) for all of them, or ``[n, 3]``, one each.

    Raises:
        ValueError: naming ``name``, for another shape or a non-finite value.
    """
    origins = np.asarray(origin_world, dtype=np.float64)
    if origins.shape not in ((3,), (1, 3), (n, 3)):
        raise ValueError(f"{name} must have shape [3] or [{n}, 3], got {origins.shape}")
    if not np.isfinite(origins).all():
        raise ValueError(f"{name} must be finite")
    return kernel_origins(origins.reshape(-1, 3), origins.ndim == 2 and len(origins) > 1)


def beam_origin(origins, i):
    """Start ``(x, y, z)`` (metres) of beam ``i``."""
    if isinstance(origins, tuple):
        return origins
    return origins[i, 0], origins[i, 1], origins[i, 2]


def has_beam_origins(origins) -> bool:
    """Whether each beam has its own origin (a constant once compiled)."""
    return not isinstance(origins, tuple)


def origin_buffer(origins, n):
    """Scratch for the origins of up to ``n`` beams a kernel keeps (``[0, 3]`` with
    one origin for the scan)."""
    return np.empty((n if has_beam_origins(origins) else 0, 3))


def keep_origin(buffer, k, origins, i):
    """Note beam ``i``'s origin as row ``k`` of ``buffer`` (nothing with one origin)."""
    if has_beam_origins(origins):
        buffer[k, 0] = origins[i, 0]
        buffer[k, 1] = origins[i, 1]
        buffer[k, 2] = origins[i, 2]


def kept_origins(buffer, m, origins):
    """The origins of the ``m`` beams kept: rows of ``buffer``, or ``origins`` itself
    with one origin for the scan."""
    if has_beam_origins(origins):
        return np.ascontiguousarray(buffer[:m])
    return origins


# The overloads are compiled calls, not ``inline="always"``: numba's IR inliner, given one
# that returns its tuple argument as it is, lost writes to the caller's arrays (a crash in
# the 2D ceiling kernel). LLVM inlines these small calls anyway.


def _one(origins) -> bool:
    return isinstance(origins, types.BaseTuple)


@overload(beam_origin)
def _beam_origin(origins, i):
    if _one(origins):
        return lambda origins, i: origins
    return lambda origins, i: (origins[i, 0], origins[i, 1], origins[i, 2])


@overload(has_beam_origins)
def _has_beam_origins(origins):
    value = not _one(origins)
    return lambda origins: value


@overload(origin_buffer)
def _origin_buffer(origins, n):
    if _one(origins):
        return lambda origins, n: np.empty((0, 3))
    return lambda origins, n: np.empty((n, 3))


@overload(keep_origin)
def _keep_origin(buffer, k, origins, i):
    if _one(origins):
        return lambda buffer, k, origins, i: None

    def impl(buffer, k, origins, i):
        buffer[k, 0] = origins[i, 0]
        buffer[k, 1] = origins[i, 1]
        buffer[k, 2] = origins[i, 2]

    return impl


@overload(kept_origins)
def _kept_origins(buffer, m, origins):
    if _one(origins):
        return lambda buffer, m, origins: origins
    return lambda buffer, m, origins: np.ascontiguousarray(buffer[:m])
