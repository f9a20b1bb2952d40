"""Scan input validation and per-scan update statistics, shared by every map."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numba import njit

from offroad.mapping.origins import kernel_origins


@dataclass
class UpdateStats:
    """What one ``insert_scan`` did.

    Attributes:
        points_in: Rows passed in.
        nonfinite_dropped: Rows with a NaN/inf coordinate, dropped before anything else.
        too_close: Finite rows within ``min_range`` of the origin (dropped).
        label_dropped: Rows dropped because their label is in the drop table.
        rays: Beams cast (finite, not too close).
        hits: Returns inside max range that may mark their end cell.
        no_returns: Rows with ``hit=False`` (clear only).
        beyond_range: ``hit=True`` returns past max range (truncated, clear only).
        endpoint_outside: Hits whose end cell lies outside the map window.
        occupied_updates: Cells given an occupied update.
        free_updates: Cells given a free update.
    """

    points_in: int = 0
    nonfinite_dropped: int = 0
    too_close: int = 0
    label_dropped: int = 0
    rays: int = 0
    hits: int = 0
    no_returns: int = 0
    beyond_range: int = 0
    endpoint_outside: int = 0
    occupied_updates: int = 0
    free_updates: int = 0

    def as_dict(self) -> dict[str, int]:
        """Plain dict of all counters."""
        return {f.name: int(getattr(self, f.name)) for f in fields(self)}


@dataclass(frozen=True)
class Scan:
    """A validated scan: finite rows only.

    Attributes:
        points_world: ``[M, 3]`` float64, metres, world frame (C-contiguous).
        origin_world: ``[3]`` float64 sensor origin at the scan's reference time (the
            sweep's end), metres, world frame.
        labels: ``[M]`` int64 label ids, or None.
        hit: ``[M]`` bool, False for no-return rows.
        points_in: Rows passed in (before dropping).
        nonfinite_dropped: Rows dropped for NaN/inf coordinates.
        beam_origins: ``[K, 3]`` float64 where each beam starts, metres, world frame
            (C-contiguous): ``K = M``, the sensor's position at each beam's time, for a
            sweep taken while moving; ``K = 1``, ``origin_world`` for every beam. Kernels
            take :attr:`kernel_origins`.
        origin_spread: Largest distance from ``origin_world`` to a beam origin, metres
            (0 with one origin).
    """

    points_world: np.ndarray
    origin_world: np.ndarray
    labels: np.ndarray | None
    hit: np.ndarray
    points_in: int
    nonfinite_dropped: int
    beam_origins: np.ndarray
    origin_spread: float = 0.0

    @property
    def per_beam_origins(self) -> bool:
        """Whether the beams start from their own origins (a sweep taken while moving;
        then ``beam_origins`` has a row per beam)."""
        return self.origin_spread > 0.0

    @property
    def kernel_origins(self):
        """The beam origins as the compiled kernels take them: the ``[M, 3]`` array with
        per-beam origins, else the ``(x, y, z)`` tuple (:mod:`offroad.mapping.origins`)."""
        return kernel_origins(self.beam_origins, self.per_beam_origins)

    def select(self, keep: np.ndarray) -> Scan:
        """Subset of rows (counters unchanged)."""
        origins, spread = _keep_origins(
            self.beam_origins, self.origin_spread, self.origin_world, keep
        )
        return Scan(
            np.ascontiguousarray(self.points_world[keep]),
            self.origin_world,
            None if self.labels is None else self.labels[keep],
            self.hit[keep],
            self.points_in,
            self.nonfinite_dropped,
            origins,
            spread,
        )


@njit(cache=True, nogil=True, inline="always")
def finite_row(points, i):
    """Whether row ``i`` of an ``[N, 3]`` array is finite (``v - v`` is 0 for a finite
    ``v``, NaN for NaN and inf: one branch-free test per row)."""
    x = points[i, 0]
    y = points[i, 1]
    z = points[i, 2]
    return (x - x) + (y - y) + (z - z) == 0.0


@njit(cache=True, nogil=True)
def _check_rows(points, labels):
    """One pass: the number of rows with a non-finite coordinate, and the label range
    (``(0, -1)`` when there are no labels)."""
    bad = 0
    for i in range(points.shape[0]):
        if not finite_row(points, i):
            bad += 1
    lo = 0
    hi = -1
    if labels.shape[0]:
        lo = labels[0]
        hi = labels[0]
        for i in range(1, labels.shape[0]):
            v = labels[i]
            lo = min(lo, v)
            hi = max(hi, v)
    return bad, lo, hi


_NO_LABELS = np.zeros(0, np.int64)


def _is_real(a: np.ndarray) -> bool:
    return a.dtype.kind in "fiu"


def validate_scan(
    points_world: np.ndarray,
    origin_world: np.ndarray,
    labels: np.ndarray | None = None,
    hit: np.ndarray | None = None,
    num_labels: int | None = None,
    beam_origins_world: np.ndarray | None = None,
) -> Scan:
    """Check shapes and dtypes and drop non-finite rows.

    Args:
        points_world: ``[N, 3]`` real array, metres, world frame.
        origin_world: ``[3]`` finite sensor origin, metres, world frame (at the scan's
            reference time, the sweep's end).
        labels: Optional ``[N]`` integer label ids in ``[0, num_labels)``.
        hit: Optional ``[N]`` bool; False marks no-return rows.
        num_labels: Size of the label tables, for range checking ``labels``.
        beam_origins_world: Optional ``[N, 3]`` finite start of each beam, metres, world
            frame: the sensor's position at the beam's time, for a sweep taken while
            moving (None: every beam starts at ``origin_world``). Rows equal to
            ``origin_world`` throughout give the same scan as None.

    Raises:
        ValueError: naming the argument whose shape, dtype or values are wrong.
    """
    pts = np.asarray(points_world)
    if not _is_real(pts):
        raise ValueError(f"points_world must be a real numeric array, got dtype {pts.dtype}")
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points_world must have shape [N, 3], got {pts.shape}")
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    org = np.asarray(origin_world)
    if not _is_real(org):
        raise ValueError(f"origin_world must be a real numeric array, got dtype {org.dtype}")
    if org.shape != (3,):
        raise ValueError(f"origin_world must have shape [3], got {org.shape}")
    org = np.asarray(org, dtype=np.float64)
    if not all(math.isfinite(v) for v in org.tolist()):
        raise ValueError(f"origin_world must be finite, got {org.tolist()}")
    n = pts.shape[0]
    lab = None
    if labels is not None:
        lab_in = np.asarray(labels)
        if lab_in.dtype.kind not in "iu":
            raise ValueError(f"labels must be an integer array, got dtype {lab_in.dtype}")
        if lab_in.shape != (n,):
            raise ValueError(
                f"labels must have shape [{n}] to match points_world, got {lab_in.shape}"
            )
        lab = lab_in.astype(np.int64)
    n_bad, lo, hi = _check_rows(pts, _NO_LABELS if lab is None else lab)
    if lab is not None and n and (lo < 0 or (num_labels is not None and hi >= num_labels)):
        raise ValueError(f"labels must lie in [0, {num_labels}), got range [{lo}, {hi}]")
    if hit is None:
        hit_a = np.ones(n, dtype=bool)
    else:
        hit_in = np.asarray(hit)
        if hit_in.dtype != bool:
            raise ValueError(f"hit must be a bool array, got dtype {hit_in.dtype}")
        if hit_in.shape != (n,):
            raise ValueError(f"hit must have shape [{n}] to match points_world, got {hit_in.shape}")
        hit_a = hit_in
    origins, spread = _beam_origins(beam_origins_world, org, n)
    if n_bad:
        finite = np.isfinite(pts).all(axis=1)
        pts = pts[finite]
        hit_a = hit_a[finite]
        if lab is not None:
            lab = lab[finite]
        origins, spread = _keep_origins(origins, spread, org, finite)
    return Scan(
        np.ascontiguousarray(pts),
        org,
        lab,
        np.ascontiguousarray(hit_a),
        n,
        int(n_bad),
        origins,
        spread,
    )


def _keep_origins(
    origins: np.ndarray, spread: float, origin_world: np.ndarray, keep: np.ndarray
) -> tuple[np.ndarray, float]:
    """The beam origins (and spread) of the rows ``keep`` selects: per-beam rows are
    subset; none left, or one origin for the scan, is ``origin_world``'s one row."""
    if not spread:
        return origins, spread
    origins = np.ascontiguousarray(origins[keep])
    if not origins.shape[0]:
        return origin_world[None], 0.0
    return origins, spread


def _beam_origins(
    beam_origins_world: np.ndarray | None, origin_world: np.ndarray, n: int
) -> tuple[np.ndarray, float]:
    """``(beam origins [K, 3] float64, spread in metres)`` for :class:`Scan`: one row
    (``origin_world``) unless some beam starts elsewhere."""
    if beam_origins_world is None:
        return origin_world[None], 0.0
    o = np.asarray(beam_origins_world)
    if not _is_real(o):
        raise ValueError(f"beam_origins_world must be a real numeric array, got dtype {o.dtype}")
    if o.shape != (n, 3):
        raise ValueError(
            f"beam_origins_world must have shape [{n}, 3] to match points_world, got {o.shape}"
        )
    o = np.ascontiguousarray(o, dtype=np.float64)
    if not np.isfinite(o).all():
        raise ValueError("beam_origins_world must be finite")
    spread = float(np.sqrt(((o - origin_world) ** 2).sum(axis=1)).max()) if n else 0.0
    return (o, spread) if spread > 0.0 else (origin_world[None], 0.0)


def validate_range(max_range: float, min_range: float = 0.0) -> tuple[float, float]:
    """Check range limits (metres); raises ValueError naming the bad one."""
    max_r = float(max_range)
    min_r = float(min_range)
    if not np.isfinite(max_r) or max_r <= 0.0:
        raise ValueError(f"max_range must be finite and > 0, got {max_range!r}")
    if not np.isfinite(min_r) or min_r < 0.0 or min_r >= max_r:
        raise ValueError(f"min_range must be finite, >= 0 and < max_range, got {min_range!r}")
    return max_r, min_r
