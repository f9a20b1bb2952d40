"""2.5D elevation map fused over scans (Fankhauser et al., elevation_mapping).

Per cell: height mean and variance (scalar Kalman filter), min and max of the fused
returns, and a return count. A return at range ``r`` is a height measurement with
standard deviation ``sigma0 + sigma_per_metre * r`` (the laser model of elevation_mapping:
the error grows with range).

Fusion rule, per return, in scan order:

* empty cell: take the measurement;
* Mahalanobis distance ``|z - mean| / sqrt(variance)`` within ``mahalanobis_threshold``:
  Kalman update ``mean <- (v_m mean + v z) / (v + v_m)``, ``v <- v v_m / (v + v_m)``;
* higher than the gate: the cell is reset to the new, higher surface (an obstacle top
  hides the ground under it, so the map keeps the top: rocks become steps);
* lower than the gate: the return is not fused, but ``multi_height_noise`` is added to
  the variance so that a surface that really went away is eventually replaced.

What goes in is the caller's choice. :class:`offroad.mapping.mapper.Mapper` feeds the returns
that describe a *supporting surface*: by default all labels but vegetation (bush,
canopy) and the robot, and never returns above the robot's clearance. Obstacles
(rocks, trunks) therefore do enter the map, and traversability sees them as steps,
while porous, labelled vegetation is not turned into walls.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from offroad.mapping.arrays import read_only_view
from offroad.mapping.beams import beam_length
from offroad.mapping.config import ElevationConfig
from offroad.mapping.grid import GridSpec
from offroad.mapping.layer import LayerOutputs, ScanContext, register_layer
from offroad.mapping.origins import beam_origin, checked_origins
from offroad.mapping.scan import finite_row

#: Returns higher or lower than this (metres, world z) are not fused.
MAX_ABS_HEIGHT = 1.0e5


#: The measurement model of the elevation fusion (float64): height noise ``sigma0`` (m)
#: plus ``sigma_r`` (m per metre of range), the Mahalanobis ``gate``, the variance
#: inflation ``multi_noise`` for a lower return, and the change ``epsilon`` (m).
ElevationModel = namedtuple(
    "ElevationModel", ["sigma0", "sigma_r", "gate", "multi_noise", "epsilon"]
)

#: The per-cell state of the elevation map, flat (``nx * ny``): Kalman ``mean`` (m) and
#: ``var`` (m^2), ``zmin``/``zmax`` of the returns (m), return ``count``, the id of the
#: scan that last touched each cell (``stamp``) and the mean last ``reported`` (m).
ElevationState = namedtuple(
    "ElevationState", ["mean", "var", "zmin", "zmax", "count", "stamp", "reported"]
)


@njit(cache=True, nogil=True)
def _fuse_kernel(points, origins, lower, resolution, nx, ny, model, state, scan_id):
    """Fuse the height of each point into its cell's Kalman estimate, in place.

    A return's height variance grows with range, ``(sigma0 + sigma_r * range)^2``; a
    height more than ``gate`` standard deviations from the estimate replaces it when
    higher (a new top surface) and inflates the variance by ``multi_noise`` when lower.
    Each cell is noted once per scan; it counts as changed when its mean moved more than
    ``epsilon`` (m) from the value last ``reported``.

    Args:
        points: ``[N, 3]`` float64, metres, world frame.
        origins: Beam origins, metres, world frame: a ``(x, y, z)`` tuple for all, or
            ``[N, 3]``, one per point (:mod:`offroad.mapping.origins`).
        lower: ``[2]`` grid corner, metres; ``resolution``: cell size, metres; ``nx``,
            ``ny``: grid shape, cells.
        model: :data:`ElevationModel`.
        state: :data:`ElevationState` (updated in place).
        scan_id: uint32 id of this scan.

    Returns:
        ``(changed cells, points fused, first non-finite row or -1)``; a scan with a
        non-finite row fuses nothing.
    """
    sigma0, sigma_r, gate, multi_noise, epsilon = model
    mean, var, zmin, zmax, count, stamp, reported = state
    n = points.shape[0]
    for i in range(n):  # nothing is fused from a scan with a non-finite row
        if not finite_row(points, i):
            return np.empty(0, np.int64), 0, i
    touched = np.empty(n, np.int64)
    n_touched = 0
    n_fused = 0
    inv = 1.0 / resolution
    for i in range(n):
        gx = np.floor((points[i, 0] - lower[0]) * inv)
        gy = np.floor((points[i, 1] - lower[1]) * inv)
        if not (gx >= 0 and gx < nx and gy >= 0 and gy < ny):
            continue
        k = int(gx) * ny + int(gy)
        z = points[i, 2]
        sd = sigma0 + sigma_r * beam_length(points, i, beam_origin(origins, i))
        vm = sd * sd
        if not (abs(z) <= MAX_ABS_HEIGHT and vm < np.inf):
            continue  # non-physical height: never fused
        if stamp[k] != scan_id:
            stamp[k] = scan_id
            touched[n_touched] = k
            n_touched += 1
        n_fused += 1
        c = count[k]
        if c == 0:
            mean[k] = z
            var[k] = vm
            zmin[k] = z
            zmax[k] = z
        else:
            if z < zmin[k]:
                zmin[k] = z
            if z > zmax[k]:
                zmax[k] = z
            m = mean[k]
            v = var[k]
            if abs(z - m) > gate * np.sqrt(v):
                if z > m:
                    mean[k] = z
                    var[k] = vm
                else:
                    var[k] = v + multi_noise
            else:
                mean[k] = (vm * m + v * z) / (v + vm)
                var[k] = v * vm / (v + vm)
        if c < 4294967295:
            count[k] = c + 1
    n_changed = 0
    for t in range(n_touched):
        k = touched[t]
        # against the mean last reported (NaN: never), so that small moves cannot add up
        if not abs(mean[k] - reported[k]) <= epsilon:
            reported[k] = mean[k]
            touched[n_changed] = k
            n_changed += 1
    return touched[:n_changed].copy(), n_fused, -1


@register_layer("elevation", section="elevation", config=ElevationConfig)
class ElevationMap:
    """World-fixed 2.5D elevation map on a 2D :class:`GridSpec`.

    As a Mapper layer it fuses the scan's supporting-surface returns
    (:attr:`offroad.mapping.layer.ScanReturns.elevation_points`).

    Args:
        grid: 2D grid geometry (world frame).
        sigma0: Range-independent height noise, metres (standard deviation).
        sigma_per_metre: Height noise growth with range, metres per metre.
        mahalanobis_threshold: Gate for fusing a return into a cell, in std deviations.
        multi_height_noise: Variance added when a lower return is gated out, m^2.
        change_epsilon: A cell counts as changed by a scan (and so triggers a
            traversability recompute) when its mean has moved by more than this since
            it last counted as changed (or when it first gains data), metres; moves
            below it cannot add up unseen.
    """

    needs_returns = True
    _OUTPUTS = {n: n for n in ("mean", "variance", "min", "max", "count")}

    def __init__(
        self,
        grid: GridSpec,
        sigma0: float = 0.01,
        sigma_per_metre: float = 0.002,
        mahalanobis_threshold: float = 2.5,
        multi_height_noise: float = 1e-5,
        change_epsilon: float = 0.005,
    ):
        if grid.ndim != 2:
            raise ValueError(f"grid must be 2D, got shape {grid.shape}")
        for name, v in (("sigma0", sigma0), ("mahalanobis_threshold", mahalanobis_threshold)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        for name, v in (
            ("sigma_per_metre", sigma_per_metre),
            ("multi_height_noise", multi_height_noise),
            ("change_epsilon", change_epsilon),
        ):
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        self.grid = grid
        self.sigma0 = float(sigma0)
        self.sigma_per_metre = float(sigma_per_metre)
        self.mahalanobis_threshold = float(mahalanobis_threshold)
        self.multi_height_noise = float(multi_height_noise)
        self.change_epsilon = float(change_epsilon)
        n = grid.size
        self._mean = np.zeros(n, dtype=np.float64)
        self._var = np.zeros(n, dtype=np.float64)
        self._min = np.zeros(n, dtype=np.float64)
        self._max = np.zeros(n, dtype=np.float64)
        self._count = np.zeros(n, dtype=np.uint32)
        self._stamp = np.zeros(n, dtype=np.uint32)
        self._reported = np.full(n, np.nan)  # the mean when the cell was last reported
        self._scan_id = 0

    @classmethod
    def from_config(cls, section: ElevationConfig, cfg, grid2d: GridSpec):
        """The layer of ``MapperConfig.elevation`` (None when disabled)."""
        if not section.enabled:
            return None
        return cls(
            grid2d,
            section.sigma0,
            section.sigma_per_metre,
            section.mahalanobis_threshold,
            section.multi_height_noise,
            section.change_epsilon,
        )

    def integrate(self, ctx: ScanContext) -> np.ndarray:
        """Fuse the scan's supporting-surface returns; returns the changed cells (see
        :meth:`insert`)."""
        points = ctx.returns.elevation_points
        ctx.stats.elevation_points = int(points.shape[0])
        # the Mapper's own arrays: validated where they were made
        return self._fuse(points, ctx.returns.elevation_origins)

    def outputs(self) -> LayerOutputs:
        """``mean``, ``variance``, ``min``, ``max``, ``count`` (see the properties)."""
        return LayerOutputs(self, self._OUTPUTS)

    def insert(self, points_world: np.ndarray, origin_world: np.ndarray) -> np.ndarray:
        """Fuse height measurements.

        Args:
            points_world: ``[N, 3]`` finite returns, metres, world frame (already
                validated and filtered, see :func:`offroad.mapping.scan.validate_scan`).
            origin_world: ``[3]`` sensor origin, metres, world frame; or ``[N, 3]``, the
                start of each point's beam (a sweep taken while moving).

        Returns:
            Flat indices (C order on ``grid``) of the cells that gained data or whose mean
            moved by more than ``change_epsilon`` since they were last returned, int64.
        """
        pts = np.ascontiguousarray(points_world, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points_world must have shape [N, 3], got {pts.shape}")
        return self._fuse(pts, checked_origins(origin_world, pts.shape[0]))

    def _fuse(self, pts: np.ndarray, origins) -> np.ndarray:
        """:meth:`insert` of checked ``[N, 3]`` float64 points and their kernel origins
        (:mod:`offroad.mapping.origins`)."""
        self._scan_id += 1
        nx, ny = self.grid.shape
        model = ElevationModel(
            float(self.sigma0),
            float(self.sigma_per_metre),
            float(self.mahalanobis_threshold),
            float(self.multi_height_noise),
            float(self.change_epsilon),
        )
        state = ElevationState(
            self._mean, self._var, self._min, self._max, self._count, self._stamp, self._reported
        )
        touched, _, bad = _fuse_kernel(
            pts,
            origins,
            self.grid.lower,
            self.grid.resolution,
            nx,
            ny,
            model,
            state,
            np.uint32(self._scan_id),
        )
        if bad >= 0:
            raise ValueError(
                f"points_world must be finite (validate the scan first), got "
                f"{pts[bad].tolist()} at row {bad}"
            )
        return touched

    def _view(self, a: np.ndarray) -> np.ndarray:
        return read_only_view(a, self.grid.shape)

    @property
    def mean(self) -> np.ndarray:
        """Fused height per cell, metres (world z); 0 where :attr:`valid` is False."""
        return self._view(self._mean)

    @property
    def variance(self) -> np.ndarray:
        """Height variance per cell, m^2; 0 where not valid."""
        return self._view(self._var)

    @property
    def min(self) -> np.ndarray:
        """Lowest fused return per cell, metres; 0 where not valid."""
        return self._view(self._min)

    @property
    def max(self) -> np.ndarray:
        """Highest fused return per cell, metres; 0 where not valid."""
        return self._view(self._max)

    @property
    def count(self) -> np.ndarray:
        """Number of fused returns per cell, uint32."""
        return self._view(self._count)

    @property
    def valid(self) -> np.ndarray:
        """Bool mask of cells with at least one return."""
        return (self._count > 0).reshape(self.grid.shape)

    def mean_or_nan(self) -> np.ndarray:
        """Copy of :attr:`mean` with NaN in cells without data (for display)."""
        out = self._mean.reshape(self.grid.shape).copy()
        out[~self.valid] = np.nan
        return out

    def reset(self) -> None:
        """Forget everything."""
        for a in (self._mean, self._var, self._min, self._max, self._count):
            a[:] = 0
        self._reported[:] = np.nan

    @property
    def nbytes(self) -> int:
        """Bytes held by the map arrays."""
        return int(sum(a.nbytes for a in vars(self).values() if isinstance(a, np.ndarray)))
