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
        TERRAIN, ROCK, BUSH, TRUNK, CANOPY = TERRAIN, ROCK, BUSH, TRUNK, CANOPY

    return _L
