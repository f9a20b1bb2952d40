"""Nav2-style costmaps: cost values, inflation and ROS map_server / OccupancyGrid export.

Costmaps are indexed ``[ix, iy]`` like every grid (see :mod:`offroad.mapping.grid`). Image files
are transposed and flipped so that the grid origin is the bottom-left pixel.
"""

from __future__ import annotations

import math
import os
import stat
from pathlib import Path

import numpy as np
import yaml
from numba import njit
from scipy import ndimage

from offroad.mapping.arrays import read_only_view
from offroad.mapping.atomic import atomic_write_bytes
from offroad.mapping.config import CostmapConfig
from offroad.mapping.config_base import read_yaml, short_repr
from offroad.mapping.grid import GridSpec
from offroad.mapping.layer import LayerOutputs, ScanContext, register_layer

# Nav2 cost values (nav2_costmap_2d/cost_values.hpp).
FREE_SPACE = 0
MAX_NON_OBSTACLE = 252
INSCRIBED_INFLATED_OBSTACLE = 253
LETHAL_OBSTACLE = 254
NO_INFORMATION = 255

# map_server defaults (nav2_map_server).
OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.196
PGM_OCCUPIED = 0
PGM_FREE = 254
PGM_UNKNOWN = 205


# ---------------------------------------------------------------------- grading
def grade_cost(cost: np.ndarray, lethal: np.ndarray, unknown: np.ndarray) -> np.ndarray:
    """Nav2 values from a [0, 1] cost: ``round(252 * cost)`` (0 free .. 252), 254 lethal,
    255 unknown. Returns uint8 of the same shape."""
    c = np.clip(np.nan_to_num(np.asarray(cost, dtype=np.float64), nan=1.0), 0.0, 1.0)
    out = np.rint(c * MAX_NON_OBSTACLE).astype(np.uint8)
    out[np.asarray(unknown, dtype=bool)] = NO_INFORMATION
    out[np.asarray(lethal, dtype=bool)] = LETHAL_OBSTACLE
    return out


def inflation_cost(
    distance: np.ndarray,
    inscribed_radius: float,
    inflation_radius: float,
    cost_scaling_factor: float,
) -> np.ndarray:
    """Nav2 inflation cost of a distance (metres) to the nearest lethal cell.

    254 at distance 0, 253 within ``inscribed_radius``, then
    ``252 * exp(-k * (d - inscribed_radius))`` out to ``inflation_radius``, 0 beyond.
    """
    d = np.asarray(distance, dtype=np.float64)
    out = np.zeros(d.shape, dtype=np.uint8)
    graded = (d > inscribed_radius) & (d <= inflation_radius)
    out[graded] = np.floor(
        MAX_NON_OBSTACLE * np.exp(-cost_scaling_factor * (d[graded] - inscribed_radius))
    ).astype(np.uint8)
    out[d <= inscribed_radius] = INSCRIBED_INFLATED_OBSTACLE
    out[d == 0.0] = LETHAL_OBSTACLE
    return out


def combine(base: np.ndarray, inflation: np.ndarray) -> np.ndarray:
    """Nav2's inflation-layer merge (``inflate_unknown`` false): maximum of the two, but an
    unknown cell only takes inflation values of at least 253 (inscribed)."""
    out = np.maximum(base, inflation)
    unk = base == NO_INFORMATION
    out[unk] = np.where(
        inflation[unk] >= INSCRIBED_INFLATED_OBSTACLE, inflation[unk], NO_INFORMATION
    )
    return out


def inflate(
    base: np.ndarray,
    resolution: float,
    inscribed_radius: float = 0.35,
    inflation_radius: float = 0.55,
    cost_scaling_factor: float = 10.0,
) -> np.ndarray:
    """Inflate the lethal cells (254) of a Nav2 costmap, with a Euclidean distance transform.

    Args:
        base: ``[nx, ny]`` uint8 Nav2 costs.
        resolution: Cell size, metres.
        inscribed_radius, inflation_radius: Metres.
        cost_scaling_factor: ``k`` of the exponential decay, 1/metre.

    Returns:
        ``[nx, ny]`` uint8 inflated costmap.
    """
    lethal = base == LETHAL_OBSTACLE
    if not lethal.any():
        return base.copy()
    dist = ndimage.distance_transform_edt(~lethal, sampling=resolution)
    return combine(
        base, inflation_cost(dist, inscribed_radius, inflation_radius, cost_scaling_factor)
    )


@njit(cache=True, nogil=True)
def _update_kernel(changed, traversability, layers, nx, ny, stencil, mark):
    """Incremental Nav2 costmap update on flat arrays (see :meth:`Costmap2D.update`).

    Args:
        changed: ``[M]`` int64 flat indices of the cells whose traversability changed.
        traversability: ``(cost, lethal, unknown)``, flat ``[nx * ny]`` (float, bool,
            bool).
        layers: ``(base, inflation, costmap)``, flat ``[nx * ny]`` uint8 (written): the
            graded cost of each cell, the inflation it receives, and their maximum.
        nx, ny: Grid shape, cells.
        stencil: ``(off_i, off_j, off_cost)``: the cell offsets within the inflation
            radius (int64) and their inflation cost (uint8), sorted by decreasing cost.
        mark: ``[nx * ny]`` bool scratch, all False on entry and on return.
    """
    cost, lethal, unknown = traversability
    base, inflation, costmap = layers
    off_i, off_j, off_cost = stencil
    n = changed.shape[0]
    flipped = np.empty(n, np.int64)
    n_flipped = 0
    for t in range(n):
        k = changed[t]
        if lethal[k]:
            v = LETHAL_OBSTACLE
        elif unknown[k]:
            v = NO_INFORMATION
        else:
            c = np.float64(cost[k])
            if np.isnan(c):
                c = 1.0
            c = min(max(c, 0.0), 1.0)
            v = np.uint8(np.rint(c * MAX_NON_OBSTACLE))
        if (base[k] == LETHAL_OBSTACLE) != (v == LETHAL_OBSTACLE):
            flipped[n_flipped] = k
            n_flipped += 1
        base[k] = v
    # cells within the inflation radius of a cell whose lethal state flipped
    n_off = off_i.shape[0]
    dirty = np.empty(n_flipped * n_off + n, np.int64)
    n_dirty = 0
    for t in range(n_flipped):
        k = flipped[t]
        i0 = k // ny
        j0 = k - i0 * ny
        for o in range(n_off):
            i = i0 + off_i[o]
            j = j0 + off_j[o]
            if i < 0 or i >= nx or j < 0 or j >= ny:
                continue
            q = i * ny + j
            if not mark[q]:
                mark[q] = True
                dirty[n_dirty] = q
                n_dirty += 1
    for t in range(n_dirty):
        q = dirty[t]
        i0 = q // ny
        j0 = q - i0 * ny
        best = 0
        for o in range(n_off):  # by decreasing cost: the first lethal cell is the nearest
            i = i0 + off_i[o]
            j = j0 + off_j[o]
            if i < 0 or i >= nx or j < 0 or j >= ny:
                continue
            if base[i * ny + j] == LETHAL_OBSTACLE:
                best = off_cost[o]
                break
        inflation[q] = best
    for t in range(n):
        q = changed[t]
        if not mark[q]:
            mark[q] = True
            dirty[n_dirty] = q
            n_dirty += 1
    for t in range(n_dirty):
        q = dirty[t]
        mark[q] = False
        b = base[q]
        f = inflation[q]
        if b == NO_INFORMATION:
            costmap[q] = f if f >= INSCRIBED_INFLATED_OBSTACLE else NO_INFORMATION
        else:
            costmap[q] = b if b >= f else f


@register_layer("costmap", section="costmap", config=CostmapConfig)
class Costmap2D:
    """Nav2 costmap maintained incrementally from traversability.

    Base costs are graded from the traversability cost; lethal cells are inflated with
    Nav2's formula. Only the changed cells and, around the cells whose lethal state
    changed, the cells within the inflation radius are recomputed: each takes the cost of
    its nearest lethal cell, found by scanning the offsets within the radius by
    increasing distance (the same distances as the Euclidean distance transform of
    :func:`inflate`, so the result equals a full re-inflation).

    Args:
        grid: 2D grid geometry.
        inscribed_radius: Metres. Default 0.35 m: the radius of the circle inscribed in
            the 1.0 x 0.7 m footprint (half its width), Nav2's definition; the
            circumscribed radius is 0.61 m.
        inflation_radius: Metres (Nav2 default 0.55).
        cost_scaling_factor: 1/metre (Nav2 default 10).
        deferred: As a Mapper layer reading a deferred traversability layer: the cells
            it changes are flagged and regraded when the costmap is read (:meth:`flush`).
    """

    inputs = ("traversability",)
    _OUTPUTS = {"costmap": "costmap"}

    def __init__(
        self,
        grid: GridSpec,
        inscribed_radius: float = 0.35,
        inflation_radius: float = 0.55,
        cost_scaling_factor: float = 10.0,
        deferred: bool = False,
    ):
        if grid.ndim != 2:
            raise ValueError(f"grid must be 2D, got shape {grid.shape}")
        if not (np.isfinite(inscribed_radius) and inscribed_radius >= 0):
            raise ValueError(f"inscribed_radius must be finite and >= 0, got {inscribed_radius!r}")
        if not (np.isfinite(inflation_radius) and inflation_radius >= inscribed_radius):
            raise ValueError(
                f"inflation_radius must be finite and >= inscribed_radius, got {inflation_radius!r}"
            )
        if not (np.isfinite(cost_scaling_factor) and cost_scaling_factor >= 0):
            raise ValueError(
                f"cost_scaling_factor must be finite and >= 0, got {cost_scaling_factor!r}"
            )
        self.grid = grid
        self.inscribed_radius = float(inscribed_radius)
        self.inflation_radius = float(inflation_radius)
        self.cost_scaling_factor = float(cost_scaling_factor)
        self._base = np.full(grid.shape, NO_INFORMATION, dtype=np.uint8)
        self._inflation = np.zeros(grid.shape, dtype=np.uint8)
        self._costmap = self._base.copy()
        self._margin = int(math.ceil(self.inflation_radius / grid.resolution)) + 1
        # the offsets within the inflation radius, with their inflation cost (distances
        # computed as scipy's distance transform does), by decreasing cost
        m = self._margin
        di, dj = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1), indexing="ij")
        dt = np.stack([di, dj]).astype(np.float64) * grid.resolution
        np.multiply(dt, dt, dt)
        dist = np.sqrt(np.add.reduce(dt, axis=0))
        cost = inflation_cost(
            dist, self.inscribed_radius, self.inflation_radius, self.cost_scaling_factor
        ).ravel()
        keep = np.flatnonzero(cost > 0)
        order = keep[np.argsort(-cost[keep].astype(np.int64), kind="stable")]
        self._off_i = np.ascontiguousarray(di.ravel()[order], dtype=np.int64)
        self._off_j = np.ascontiguousarray(dj.ravel()[order], dtype=np.int64)
        self._off_cost = np.ascontiguousarray(cost[order], dtype=np.uint8)
        self._mark = np.zeros(grid.size, dtype=np.bool_)
        self.deferred = bool(deferred)
        # deferred: cells to regrade when read, and whether there is any
        self._stale = np.zeros(grid.size if self.deferred else 0, dtype=np.bool_)
        self._dirty = False

    @classmethod
    def from_config(cls, section: CostmapConfig, cfg, grid2d: GridSpec):
        """The layer of ``MapperConfig.costmap`` (None when disabled), deferred with the
        traversability."""
        if not section.enabled:
            return None
        return cls(
            grid2d,
            section.inscribed_radius,
            section.inflation_radius,
            section.cost_scaling_factor,
            deferred=cfg.traversability.deferred,
        )

    # ------------------------------------------------------------------ layer
    def integrate(self, ctx: ScanContext) -> None:
        """Regrade the cells whose traversability changed (deferred: flag them)."""
        changed = ctx.changed("traversability")
        if changed is None:
            return None
        if self.deferred:
            if changed.size:
                self._stale[changed] = True  # regraded when the costmap is read
                self._dirty = True
            return None
        tr = ctx.outputs("traversability")
        self.update(changed, tr["cost"], tr["lethal"], tr["unknown"])
        return None

    def flush(self, ctx: ScanContext, window=None, box=None) -> None:
        """Regrade every flagged cell (deferred layer; windows are not used)."""
        if not self._dirty:
            return None
        changed = np.flatnonzero(self._stale)
        self._stale[changed] = False
        self._dirty = False
        tr = ctx.outputs("traversability")
        self.update(changed, tr["cost"], tr["lethal"], tr["unknown"])
        return None

    @property
    def pending(self) -> int:
        """Cells flagged and not yet regraded (deferred layer)."""
        return int(np.count_nonzero(self._stale)) if self._dirty else 0

    def outputs(self) -> LayerOutputs:
        """``costmap``: see :attr:`costmap`."""
        return LayerOutputs(self, self._OUTPUTS)

    @property
    def costmap(self) -> np.ndarray:
        """``[nx, ny]`` uint8 Nav2 costs (read-only view)."""
        return read_only_view(self._costmap)

    def update(
        self, changed: np.ndarray, cost: np.ndarray, lethal: np.ndarray, unknown: np.ndarray
    ) -> None:
        """Refresh after the traversability cells ``changed`` (flat indices) changed."""
        changed = np.ascontiguousarray(changed, dtype=np.int64).ravel()
        if changed.size == 0:
            return
        _update_kernel(
            changed,
            (
                np.ascontiguousarray(cost).ravel(),
                np.ascontiguousarray(lethal, dtype=np.bool_).ravel(),
                np.ascontiguousarray(unknown, dtype=np.bool_).ravel(),
            ),
            (self._base.ravel(), self._inflation.ravel(), self._costmap.ravel()),
            self.grid.shape[0],
            self.grid.shape[1],
            (self._off_i, self._off_j, self._off_cost),
            self._mark,
        )

    def reset(self) -> None:
        """All cells unknown."""
        self._base[:] = NO_INFORMATION
        self._inflation[:] = 0
        self._costmap[:] = NO_INFORMATION
        self._stale[:] = False
        self._dirty = False

    @property
    def nbytes(self) -> int:
        """Bytes held by the costmap arrays (with the regrade flags when deferred)."""
        return int(
            sum(
                a.nbytes
                for a in (self._base, self._inflation, self._costmap, self._mark, self._stale)
            )
        )


# ---------------------------------------------------------------------- ROS messages
def to_occupancy_grid_data(costmap: np.ndarray) -> np.ndarray:
    """nav_msgs/OccupancyGrid ``data`` from a Nav2 costmap ``[nx, ny]`` (indexed [ix, iy]).

    255 -> -1 (unknown); 254 and 253 -> 100; 0..252 -> ``round(c * 99 / 252)`` (0..99).
    Row-major with x fastest, as ROS expects: ``data[iy * nx + ix]``.

    Returns:
        ``[nx * ny]`` int8.
    """
    c = np.asarray(costmap)
    if c.ndim != 2 or c.dtype != np.uint8:
        raise ValueError(f"costmap must be a 2D uint8 array, got {c.dtype} {c.shape}")
    out = np.rint(c.astype(np.float64) * 99.0 / MAX_NON_OBSTACLE).astype(np.int8)
    out[c >= INSCRIBED_INFLATED_OBSTACLE] = 100
    out[c == NO_INFORMATION] = -1
    return np.ascontiguousarray(out.T).ravel()


def occupancy_to_grid_data(probability: np.ndarray, known: np.ndarray) -> np.ndarray:
    """nav_msgs/OccupancyGrid ``data`` from an occupancy map ``[nx, ny]`` (indexed [ix, iy]).

    ``round(100 * p)`` (0..100) where known, -1 where unknown; row-major with x fastest:
    ``data[iy * nx + ix]``.

    Returns:
        ``[nx * ny]`` int8.
    """
    p = np.asarray(probability, dtype=np.float64)
    k = np.asarray(known, dtype=bool)
    if p.ndim != 2 or k.shape != p.shape:
        raise ValueError(f"probability and known must be 2D of one shape, got {p.shape}, {k.shape}")
    out = np.rint(np.clip(np.nan_to_num(p, nan=0.5), 0.0, 1.0) * 100.0).astype(np.int8)
    out[~k] = -1
    return np.ascontiguousarray(out.T).ravel()


def from_occupancy_grid_data(data: np.ndarray, width: int, height: int) -> np.ndarray:
    """Inverse layout of :func:`to_occupancy_grid_data`: int8 ``[width * height]`` (x
    fastest) -> int8 ``[nx, ny]`` indexed [ix, iy]."""
    d = np.asarray(data, dtype=np.int8).ravel()
    if d.size != width * height:
        raise ValueError(f"data has {d.size} entries, expected width*height = {width * height}")
    return d.reshape(height, width).T.copy()


# ---------------------------------------------------------------------- map_server files
def occupancy_to_pgm_pixels(state: np.ndarray) -> np.ndarray:
    """Trinary map_server pixels from an int8 state ``[nx, ny]`` (-1/0/1): 0 occupied,
    254 free, 205 unknown. Returned as an image ``[rows, cols]``: transposed and flipped so
    that the grid origin is the bottom-left pixel."""
    s = np.asarray(state)
    pix = np.full(s.shape, PGM_UNKNOWN, dtype=np.uint8)
    pix[s == 0] = PGM_FREE
    pix[s == 1] = PGM_OCCUPIED
    return np.flipud(pix.T)


MAX_PGM_PIXELS = 8192 * 8192
"""Largest map image read, pixels (a 1.6 km square at 0.2 m)."""
_PGM_HEADER_BYTES = 4096  # room for the magic, size, maxval and comment lines


def save_map_server(
    path_yaml: str | os.PathLike,
    state: np.ndarray,
    grid: GridSpec,
    yaw: float = 0.0,
) -> None:
    """Write a ROS map_server map: a trinary PGM (P5) and its YAML.

    Args:
        path_yaml: Output ``.yaml`` (or ``.yml``) path; the image goes next to it as
            ``<stem>.pgm``.
        state: ``[nx, ny]`` int8 occupancy state (-1 unknown, 0 free, 1 occupied).
        grid: 2D geometry of ``state``; ``origin`` becomes the YAML ``origin [x, y, yaw]``.
        yaw: Map yaw, radians.

    Raises:
        ValueError: for a path that does not end in ``.yaml``/``.yml`` (the YAML would
            overwrite its own image), or a state that does not match ``grid``.
    """
    path_yaml = Path(path_yaml)
    if path_yaml.suffix.lower() not in (".yaml", ".yml"):
        raise ValueError(f"path_yaml must end in .yaml or .yml, got {str(path_yaml)!r}")
    st = np.asarray(state)
    if grid.ndim != 2 or st.shape != grid.shape:
        raise ValueError(f"state shape {st.shape} does not match grid shape {grid.shape}")
    if not math.isfinite(float(yaw)):
        raise ValueError(f"yaw must be finite, got {yaw!r}")
    pix = occupancy_to_pgm_pixels(st)
    rows, cols = pix.shape
    pgm = f"P5\n{cols} {rows}\n255\n".encode("ascii") + pix.tobytes()
    image_name = path_yaml.with_suffix(".pgm").name
    meta = {
        "image": image_name,
        "mode": "trinary",
        "resolution": float(grid.resolution),
        "origin": [float(grid.origin[0]), float(grid.origin[1]), float(yaw)],
        "negate": 0,
        "occupied_thresh": OCCUPIED_THRESH,
        "free_thresh": FREE_THRESH,
    }
    atomic_write_bytes(path_yaml.with_suffix(".pgm"), pgm)
    atomic_write_bytes(path_yaml, yaml.safe_dump(meta, sort_keys=False).encode("utf-8"))


def _pgm_header(head: bytes, path: Path) -> tuple[int, int, int, int]:
    """``(cols, rows, maxval, offset of the pixels)`` from the start of a P5 file."""
    if not (head[:2] == b"P5" and head[2:3].isspace()):
        raise ValueError(f"{path}: not a binary PGM (its magic is not P5)")
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:
        while pos < len(head) and head[pos : pos + 1].isspace():
            pos += 1
        if pos < len(head) and head[pos : pos + 1] == b"#":
            while pos < len(head) and head[pos : pos + 1] not in (b"\n", b"\r"):
                pos += 1
            continue
        start = pos
        while pos < len(head) and not head[pos : pos + 1].isspace():
            pos += 1
        if start == pos or pos >= len(head):
            raise ValueError(f"{path}: truncated PGM header")
        tokens.append(head[start:pos])
    if tokens[0] != b"P5":
        raise ValueError(f"{path}: not a binary PGM (its magic is not P5)")
    if not all(t.isdigit() and len(t) <= 9 for t in tokens[1:]):
        raise ValueError(f"{path}: bad PGM header: width, height and maxval must be integers")
    cols, rows, maxval = (int(t) for t in tokens[1:])
    if cols <= 0 or rows <= 0:
        raise ValueError(f"{path}: bad PGM size {cols} x {rows}")
    if cols * rows > MAX_PGM_PIXELS:
        raise ValueError(f"{path}: PGM of {cols} x {rows} pixels, at most {MAX_PGM_PIXELS}")
    if not 0 < maxval < 65536:
        raise ValueError(f"{path}: PGM maxval {maxval} is not in 1..65535")
    return cols, rows, maxval, pos + 1  # one whitespace byte ends the header


def _read_pgm(path: Path) -> tuple[np.ndarray, int]:
    """Pixels ``[rows, cols]`` (uint8 or uint16) and maxval of a binary PGM (P5).

    Only a regular file is opened, and only the pixels its header declares are read.
    Errors name the file and never quote its content.
    """
    try:
        st = path.stat()
    except OSError as exc:
        raise ValueError(f"{path}: cannot read image: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{path}: cannot read image: not a regular file")
    try:
        with open(path, "rb") as f:
            head = f.read(_PGM_HEADER_BYTES)
            cols, rows, maxval, offset = _pgm_header(head, path)
            width = 1 if maxval < 256 else 2
            need = rows * cols * width
            if st.st_size - offset < need:
                raise ValueError(
                    f"{path}: truncated PGM pixel data ({max(st.st_size - offset, 0)} bytes, "
                    f"expected {need})"
                )
            f.seek(offset)
            data = f.read(need)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read image: {exc.strerror}") from None
    if len(data) < need:
        raise ValueError(f"{path}: truncated PGM pixel data ({len(data)} bytes, expected {need})")
    dtype = np.uint8 if width == 1 else np.dtype(">u2")
    pix = np.frombuffer(data, dtype=dtype).reshape(rows, cols)
    if width == 2:
        pix = pix.astype(np.uint16)
    if int(pix.max(initial=0)) > maxval:
        raise ValueError(f"{path}: PGM pixel values exceed maxval {maxval}")
    return pix, maxval


def _map_number(path: Path, meta: dict, key: str, lo=-math.inf, hi=math.inf) -> float:
    value = meta[key]
    try:
        if isinstance(value, bool):
            raise TypeError
        x = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{path}: {key}: must be a number (got {short_repr(value)})") from None
    if not (math.isfinite(x) and lo <= x <= hi):
        raise ValueError(
            f"{path}: {key}: must be finite, in [{lo}, {hi}] (got {short_repr(value)})"
        )
    return x


def load_map_server(path_yaml: str | os.PathLike) -> tuple[np.ndarray, GridSpec, float]:
    """Read a ROS map_server map (YAML + PGM) written by :func:`save_map_server` or ROS.

    Pixels are thresholded like map_server's trinary mode, with the PGM's own maxval
    ``m``: occupancy ``p = (m - v) / m`` (``v / m`` with ``negate: 1``); ``p >
    occupied_thresh`` occupied, ``p < free_thresh`` free, else unknown. ``image`` is
    resolved relative to the YAML file, as map_server does.

    Returns:
        ``(state [nx, ny] int8, grid, yaw)``.

    Raises:
        ValueError: ``FILE: field: message (got value)`` for a missing or malformed entry
            or image; never quoting the content of a file that is not a map.
    """
    path_yaml = Path(path_yaml)
    meta = read_yaml(path_yaml, "map YAML")
    for key in ("image", "resolution", "origin", "occupied_thresh", "free_thresh"):
        if key not in meta:
            raise ValueError(f"{path_yaml}: {key}: missing")
    res = _map_number(path_yaml, meta, "resolution", lo=1e-6)
    occ_t = _map_number(path_yaml, meta, "occupied_thresh", 0.0, 1.0)
    free_t = _map_number(path_yaml, meta, "free_thresh", 0.0, 1.0)
    if not free_t < occ_t:
        raise ValueError(
            f"{path_yaml}: free_thresh: must be below occupied_thresh ({occ_t}) (got {free_t})"
        )
    origin_in = meta["origin"]
    if not isinstance(origin_in, (list, tuple)) or len(origin_in) != 3:
        raise ValueError(f"{path_yaml}: origin: must be [x, y, yaw] (got {short_repr(origin_in)})")
    origin = [
        _map_number(path_yaml, {f"origin[{i}]": v}, f"origin[{i}]") for i, v in enumerate(origin_in)
    ]
    negate = meta.get("negate", 0)
    if negate not in (0, 1) or isinstance(negate, float):
        raise ValueError(f"{path_yaml}: negate: must be 0 or 1 (got {short_repr(negate)})")
    mode = meta.get("mode", "trinary")
    if mode not in ("trinary", "scale", "raw"):
        raise ValueError(
            f"{path_yaml}: mode: must be trinary, scale or raw (got {short_repr(mode)})"
        )
    image = meta["image"]
    if not isinstance(image, str) or not image or "\0" in image:
        raise ValueError(f"{path_yaml}: image: must be a file name (got {short_repr(image)})")
    pix, maxval = _read_pgm(path_yaml.parent / image)
    img = pix.T[:, ::-1]  # back to [ix, iy] with iy growing upwards
    v = img.astype(np.float64)
    p = v / maxval if negate else (maxval - v) / maxval
    state = np.full(img.shape, -1, dtype=np.int8)
    state[p > occ_t] = 1
    state[p < free_t] = 0
    try:
        grid = GridSpec((origin[0], origin[1]), res, img.shape)
    except ValueError as exc:
        raise ValueError(f"{path_yaml}: resolution/origin: {exc}") from None
    return state, grid, origin[2]
