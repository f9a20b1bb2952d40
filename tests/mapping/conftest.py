"""Synthetic LiDAR scans of analytic scenes (planes and boxes), for the mapping tests."""

from __future__ import annotations

import numpy as np
import pytest

TERRAIN, ROCK, BUSH, TRUNK, CANOPY = 1, 2, 3, 4, 5


def beam_directions(n_el: int, n_az: int, el_min_deg: float, el_max_deg: float) -> np.ndarray:
    """Unit beam directions ``[n_el * n_az, 3]`` of a spinning LiDAR (FLU = world here)."""
    el = np.deg2rad(np.linspace(el_min_deg, el_max_deg, n_el))
    az = np.linspace(-np.pi, np.pi, n_az, endpoint=False)
    e, a = np.meshgrid(el, az, indexing="ij")
    return np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], -1).reshape(-1, 3)


def cast(origin, directions, planes=(), boxes=(), max_range=50.0):
    """Ray-cast analytic primitives.

    Args:
        origin: ``[3]`` sensor origin, metres.
        directions: ``[N, 3]`` unit directions.
        planes: ``(normal [3], offset, label)``: points with ``normal . p = offset``; only
            hit from the side the normal points to.
        boxes: ``(lower [3], upper [3], label)`` axis-aligned boxes.
        max_range: Beams without a return within it become no-returns at max range.

    Returns:
        ``(points [N, 3], labels [N] int64, hit [N] bool)``.
    """
    o = np.asarray(origin, dtype=float)
    d = np.asarray(directions, dtype=float)
    n = d.shape[0]
    t = np.full(n, np.inf)
    lab = np.zeros(n, dtype=np.int64)
    for normal, offset, label in planes:
        nrm = np.asarray(normal, dtype=float)
        den = d @ nrm
        with np.errstate(divide="ignore", invalid="ignore"):
            tp = (offset - o @ nrm) / den
        ok = (den < 0) & (tp > 0) & (tp < t)
        t[ok] = tp[ok]
        lab[ok] = label
    for lower, upper, label in boxes:
        lo = np.asarray(lower, dtype=float)
        hi = np.asarray(upper, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo - o) / d
            t2 = (hi - o) / d
        tn = np.nanmax(np.minimum(t1, t2), axis=1)
        tf = np.nanmin(np.maximum(t1, t2), axis=1)
        ok = (tf >= tn) & (tn > 0) & (tn < t)
        t[ok] = tn[ok]
        lab[ok] = label
    hit = t <= max_range
    t = np.where(hit, t, max_range)
    lab[~hit] = 0
    return o + d * t[:, None], lab, hit


@pytest.fixture
def lidar():
    """Namespace with the scene helpers."""

    class _L:
        beam_directions = staticmethod(beam_directions)
        cast = staticmethod(cast)
        cast_heightfield = staticmethod(cast_heightfield)
        TERRAIN, ROCK, BUSH, TRUNK, CANOPY = TERRAIN, ROCK, BUSH, TRUNK, CANOPY

    return _L


def cast_heightfield(origin, directions, height, max_range=20.0, step=0.02):
    """Ray-cast a terrain ``z = height(x, y)`` (vectorised in ``x``, ``y``), metres.

    Marches every ray in ``step`` and bisects the first crossing below the surface to
    1e-6 m, so vertical faces (steps, pit walls) are hit where they stand.

    Returns:
        ``(points [N, 3], hit [N] bool)``; no-returns end at ``max_range``.
    """
    o = np.asarray(origin, dtype=float)
    d = np.asarray(directions, dtype=float)
    ts = np.arange(step, max_range + step, step)
    t_hit = np.full(d.shape[0], np.inf)
    for lo in range(0, d.shape[0], 2048):
        dd = d[lo : lo + 2048]
        p = o + dd[:, None, :] * ts[None, :, None]
        below = p[..., 2] < height(p[..., 0], p[..., 1])
        first = np.argmax(below, axis=1)
        ok = below[np.arange(dd.shape[0]), first]
        a = np.where(first > 0, ts[np.maximum(first - 1, 0)], 0.0)
        b = ts[first]
        for _ in range(30):
            m = 0.5 * (a + b)
            q = o + dd * m[:, None]
            under = q[:, 2] < height(q[:, 0], q[:, 1])
            b = np.where(under, m, b)
            a = np.where(under, a, m)
        t_hit[lo : lo + 2048] = np.where(ok, b, np.inf)
    hit = t_hit <= max_range
    t = np.where(hit, t_hit, max_range)
    return o + d * t[:, None], hit
