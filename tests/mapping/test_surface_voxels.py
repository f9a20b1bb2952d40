"""The surface-preserving voxel mode on analytic scenes (VLP-16 pattern, exact casts)."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from offroad.mapping.config import MapperConfig, VoxelConfig
from offroad.mapping.occupancy import VoxelGrid3D
from offroad.mapping.surface3d import EXTENT_BYTES, quantise, record_return

PLANE_Z = 0.25  # mid-voxel: the voxel [0, 0.5) holds the surface, away from its faces
SENSOR_Z = PLANE_Z + 0.8


def vlp16(columns: int = 900) -> np.ndarray:
    """Unit beam directions ``[16 * columns, 3]`` of a VLP-16 (-15..+15 deg every 2)."""
    el = np.deg2rad(np.arange(-15.0, 16.0, 2.0))
    az = np.linspace(0.0, 2.0 * np.pi, columns, endpoint=False)
    e, a = np.meshgrid(el, az, indexing="ij")
    return np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], -1).reshape(-1, 3)


def cast(origin, directions, boxes=(), poles=(), max_range=50.0):
    """Exact returns on the plane ``z = PLANE_Z``, axis-aligned boxes ``(lo, hi)`` and
    vertical poles ``(x, y, radius, height)``: ``(points [N, 3], hit [N])``, no-returns
    at ``max_range + 10`` with ``hit`` False."""
    o = np.asarray(origin, dtype=float)
    d = directions
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(d[:, 2] < 0, (PLANE_Z - o[2]) / d[:, 2], np.inf)
        for lo, hi in boxes:
            lo, hi = np.asarray(lo, float), np.asarray(hi, float)
            ta = (lo - o) / d
            tb = (hi - o) / d
            t0 = np.nanmax(np.minimum(ta, tb), axis=1)
            t1 = np.nanmin(np.maximum(ta, tb), axis=1)
            t = np.where((t0 <= t1) & (t0 > 0), np.minimum(t, t0), t)
        for px, py, r, h in poles:
            # |o_xy + t d_xy - p|^2 = r^2
            ox, oy = o[0] - px, o[1] - py
            a = d[:, 0] ** 2 + d[:, 1] ** 2
            b = 2 * (ox * d[:, 0] + oy * d[:, 1])
            c = ox**2 + oy**2 - r**2
            disc = b * b - 4 * a * c
            tp = (-b - np.sqrt(disc)) / (2 * a)
            z = o[2] + tp * d[:, 2]
            ok = (disc >= 0) & (tp > 0) & (z >= PLANE_Z) & (z <= PLANE_Z + h)
            t = np.where(ok, np.minimum(t, tp), t)
    hit = t <= max_range
    t = np.where(hit, t, max_range + 10.0)
    return o + t[:, None] * d, hit


def grid(mode: str, **kw) -> VoxelGrid3D:
    return VoxelGrid3D(
        0.5, (120, 120, 12), z_below=3.0, num_labels=0, mode=mode, center_world=(0, 0, 1.0), **kw
    )


def surface_layer(v: VoxelGrid3D) -> int:
    return int(np.floor((PLANE_Z - v.spec.lower[2]) / v.spec.resolution))


def drive(v: VoxelGrid3D, xs, y=0.3, columns=900, **scene):
    """Scans along a straight line; the flat voxel indices that held a return."""
    d = vlp16(columns)
    returned = set()
    for x in xs:
        o = np.array([x, y, SENSOR_Z])
        pts, hit = cast(o, d, **scene)
        v.insert_scan(pts, o, hit=hit)
        inside = hit & (np.linalg.norm(pts - o, axis=1) <= v.max_range)
        idx, ok = v.spec.world_to_index(pts[inside])
        returned.update(np.ravel_multi_index(tuple(idx[ok].T), v.spec.shape).tolist())
    return np.array(sorted(returned), dtype=np.int64)


@pytest.mark.parametrize("discretize", [True, False])
def test_flat_plane_keeps_every_surface_voxel_within_15_m(discretize):
    xs = np.arange(-20.0, 0.01, 0.2)
    maps = {m: grid(m, discretize=discretize) for m in ("surface", "octomap")}
    returned = {m: drive(v, xs) for m, v in maps.items()}
    np.testing.assert_array_equal(returned["surface"], returned["octomap"])
    v = maps["surface"]
    idx = np.stack(np.unravel_index(returned["surface"], v.spec.shape), axis=1)
    centres = v.spec.lower + (idx + 0.5) * v.spec.resolution
    near = np.hypot(centres[:, 0], centres[:, 1] - 0.3) <= 15.0
    assert np.all(idx[:, 2] == surface_layer(v))  # only the surface voxels hold returns
    assert near.sum() > 2000
    for mode, m in maps.items():
        occ = m.occupied().ravel()
        kept = occ[returned[mode][near]].mean()
        if mode == "surface":
            assert kept == 1.0  # every surface voxel within 15 m that was seen
            assert occ.sum() == occ[returned[mode]].sum()  # and nothing else
        else:
            assert kept < 0.5  # OctoMap's grazing beams clear most of them


@pytest.mark.parametrize("slope_deg", [10.0, 30.0])
def test_a_sloped_plane_keeps_its_surface_voxels(slope_deg):
    # the plane z = PLANE_Z + x tan(slope), driven up along x with the sensor 0.8 m above it
    s = np.tan(np.deg2rad(slope_deg))
    d = vlp16(900)
    maps = {
        m: VoxelGrid3D(
            0.5, (120, 120, 40), z_below=11.0, num_labels=0, mode=m, center_world=(0, 0, 1)
        )
        for m in ("surface", "octomap")
    }
    returned = set()
    for x in np.arange(-10.0, 0.01, 0.2):
        o = np.array([x, 0.3, PLANE_Z + s * x + 0.8])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (PLANE_Z + s * o[0] - o[2]) / (d[:, 2] - s * d[:, 0])
        t = np.where((t > 0) & np.isfinite(t), t, np.inf)
        hit = t <= 50.0
        pts = o + np.where(hit, t, 60.0)[:, None] * d
        for v in maps.values():
            v.insert_scan(pts, o, hit=hit)
        idx, ok = maps["surface"].spec.world_to_index(pts[hit])
        returned.update(map(tuple, idx[ok].tolist()))
    v = maps["surface"]
    idx = np.array(sorted(returned))
    centres = v.spec.lower + (idx + 0.5) * v.spec.resolution
    near = idx[np.hypot(centres[:, 0] - o[0], centres[:, 1] - o[1]) <= 15.0]
    assert len(near) > 2000
    kept = {m: g.occupied()[tuple(near.T)].mean() for m, g in maps.items()}
    # the surface mode keeps (all but a few of) the voxels the slope's returns were in;
    # OctoMap's grazing beams clear many of them
    assert kept["surface"] >= 0.99
    assert kept["octomap"] < kept["surface"] - 0.1


def test_removed_box_clears_and_the_ground_stays():
    box = ((6.0, -0.75, PLANE_Z), (7.0, 0.75, PLANE_Z + 0.9))
    v = grid("surface")
    xs = np.arange(-2.0, 0.01, 0.25)
    drive(v, xs, boxes=[box])
    lo, ok = v.spec.world_to_index(np.array(box[0]) + 0.01)
    hi, _ = v.spec.world_to_index(np.array(box[1]) - 0.01)
    sl = tuple(slice(a, b + 1) for a, b in zip(lo, hi, strict=True))
    sl = (sl[0], sl[1], slice(surface_layer(v) + 1, hi[2] + 1))  # above the ground voxel
    assert v.occupied()[sl].any()
    before = int(v.occupied()[sl].sum())
    for _ in range(12):  # the box is gone; the robot stands still
        o = np.array([0.0, 0.3, SENSOR_Z])
        pts, hit = cast(o, vlp16())
        v.insert_scan(pts, o, hit=hit)
    assert before > 0 and not v.occupied()[sl].any()
    # the ground in front of the box, seen before and after, is still there
    g, _ = v.spec.world_to_index(np.array([4.0, 0.3, PLANE_Z]))
    assert v.occupied()[tuple(g)]


def test_thin_pole_is_kept():
    pole = (8.25, 2.25, 0.05, 1.5)  # 10 cm across, in the middle of a 0.5 m voxel column
    d = vlp16(360)  # 1 degree between columns: from some poses no beam hits the pole

    def hits_pole(x):
        pts, hit = cast(np.array([x, 0.3, SENSOR_Z]), d, poles=[pole])
        return np.any(hit & (np.hypot(pts[:, 0] - pole[0], pts[:, 1] - pole[1]) < 0.1))

    blind = next(x for x in np.arange(0.0, 1.0, 0.01) if not hits_pole(x))
    maps = {m: grid(m) for m in ("surface", "octomap")}
    kept = {}
    for mode, v in maps.items():
        drive(v, np.arange(-4.0, 0.01, 0.2), columns=360, poles=[pole])
        drive(v, [blind] * 10, columns=360, poles=[pole])  # beams pass either side of it
        idx, _ = v.spec.world_to_index(
            np.array([[pole[0], pole[1], PLANE_Z + z] for z in (0.3, 0.6, 0.9, 1.2)])
        )
        kept[mode] = v.occupied()[tuple(idx.T)]
    assert kept["surface"].all()
    assert not kept["octomap"].any()  # the beams beside it clear OctoMap's voxels


def test_octomap_mode_clears_every_crossed_voxel():
    # the same scans; the surface mode's occupied voxels are a superset of OctoMap's
    a, b = grid("surface"), grid("octomap")
    xs = np.arange(-6.0, 0.01, 0.5)
    drive(a, xs, boxes=[((5.0, -1.0, PLANE_Z), (5.5, 1.0, PLANE_Z + 0.6))])
    drive(b, xs, boxes=[((5.0, -1.0, PLANE_Z), (5.5, 1.0, PLANE_Z + 0.6))])
    assert np.all(a.occupied()[b.occupied()])
    assert a.occupied().sum() > b.occupied().sum()


def test_extents_scroll_with_the_window():
    v = grid("surface")
    drive(v, np.arange(-3.0, 0.01, 0.5))
    probe = np.array([[3.0, 0.3, PLANE_Z], [-6.0, 2.0, PLANE_Z]])
    before = v.occupied()[tuple(v.spec.world_to_index(probe)[0].T)]
    assert before.all()
    v.recenter(np.array([4.0, 1.0, 1.0]))
    # the scrolled map keeps the surface under beams passing over it
    drive(v, np.arange(0.0, 2.01, 0.5))
    idx, ok = v.spec.world_to_index(probe)
    assert ok.all() and v.occupied()[tuple(idx.T)].all()


def test_reset_forgets_the_extents():
    v = grid("surface")
    drive(v, [0.0])
    assert v._extents.any()
    v.reset()
    assert not v._extents.any() and not v.known().any()


def test_nbytes_counts_the_extents():
    assert grid("surface").nbytes - grid("octomap").nbytes == 120 * 120 * 12 * 8


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"mode": "voxblox"}, "mode"),
        ({"surface_margin": 0.5}, "surface_margin"),
        ({"surface_margin": float("nan")}, "surface_margin"),
        ({"surface_margin": -0.1}, "surface_margin"),
        ({"surface_protect": 9}, "surface_protect"),
        ({"surface_protect": 1.5}, "surface_protect"),
    ],
)
def test_bad_settings_name_the_field(kw, field):
    with pytest.raises(ValueError, match=field):
        VoxelGrid3D(0.5, (10, 10, 4), **kw)
    with pytest.raises(ValueError, match=field):
        MapperConfig.model_validate({"voxels": kw})


def test_config_defaults_to_the_surface_mode():
    cfg = MapperConfig()
    assert cfg.voxels.mode == "surface"
    v = VoxelGrid3D.from_config(cfg.voxels, cfg, None)
    assert v.mode == "surface" and v.surface_protect == VoxelConfig().surface_protect


def test_a_pickled_copy_goes_on_as_the_original():
    import pickle

    v = grid("surface", discretize=True)
    drive(v, [0.0, 0.5])
    w = pickle.loads(pickle.dumps(v))
    assert w.nbytes == v.nbytes
    drive(v, [1.0])
    drive(w, [1.0])
    np.testing.assert_array_equal(v.logodds, w.logodds)
    np.testing.assert_array_equal(v._extents, w._extents)


def scan_order(points, origins, n_bins):
    """The beams in the scan's own order, instead of by azimuth."""
    return np.arange(points.shape[0], dtype=np.int64)


def moving_drive(v: VoxelGrid3D, rng: np.random.Generator) -> None:
    """Noisy scans, from beams fired along a moving sweep, of two poles and of a box
    that is taken away halfway (the beams through its voxels then clear some)."""
    poles = [(6.25, -2.25, 0.08, 1.5), (-5.2, 3.1, 0.2, 2.0)]
    box = ((4.0, -1.0, PLANE_Z), (4.6, 1.0, PLANE_Z + 0.7))
    d = vlp16(450)
    for k, x in enumerate(np.arange(-3.0, 0.01, 0.25)):
        o = np.array([x, 0.3 * np.sin(k), SENSOR_Z])
        pts, hit = cast(o, d, boxes=[box] if k < 6 else [], poles=poles)
        pts = pts + rng.normal(0.0, 0.02, pts.shape)  # range noise: partly filled voxels
        shift = np.linspace(0.0, 0.1, len(pts))[:, None] * np.array([1.0, 0.0, 0.0])
        v.insert_scan(pts + shift, o, hit=hit, beam_origins_world=o + shift)


@pytest.mark.parametrize("mode", ["surface", "octomap"])
@pytest.mark.parametrize("discretize", [True, False])
def test_clearing_by_azimuth_gives_the_map_of_the_scan_order(mode, discretize, monkeypatch):
    # the beams clear in azimuth order, for the cache; the rule (each voxel once per
    # scan, occupied first, the guard fixed by the extents) makes that the same map as
    # the scan's own order, bit for bit
    maps = {}
    for name in ("azimuth", "scan"):
        if name == "scan":
            monkeypatch.setattr("offroad.mapping.occupancy.azimuth_order", scan_order)
        maps[name] = grid(mode, discretize=discretize)
        moving_drive(maps[name], np.random.default_rng(4))
    a, b = maps["azimuth"], maps["scan"]
    assert a.occupied().sum() > 500
    assert (a.logodds < 0).sum() > 10_000
    np.testing.assert_array_equal(b.logodds, a.logodds)
    np.testing.assert_array_equal(b._stamp, a._stamp)
    np.testing.assert_array_equal(b._extents, a._extents)


@njit(cache=True)
def _record(extents, g, scan_id):
    record_return(extents, 0, quantise(g, g, g), scan_id)


def test_extent_bytes_quantise_the_offset_in_the_voxel():
    # a return at grid coordinate g widens its voxel's box to floor(256 (g - floor g))
    # on each axis; the bytes hold 255 - lowest and highest
    rng = np.random.default_rng(7)
    cells = np.array([0, 1, 3, 17, 199, 1023], dtype=np.float64)
    frac = np.concatenate(
        [rng.uniform(0.0, 1.0, 200), [0.0, 1.0 / 256.0, 0.5, 255.0 / 256.0]]
        + [[np.nextafter(1.0, 0.0), np.nextafter(1.0 / 256.0, 0.0)]]
    )
    for c in cells:
        g = np.nextafter(c + frac, c) if c else c + frac  # below an integer by an ulp
        for gv in np.concatenate([c + frac, g]):
            if not (c <= gv < c + 1.0):
                continue
            q = int(np.floor(256.0 * (gv - np.floor(gv))))
            extents = np.zeros(EXTENT_BYTES, np.uint8)
            _record(extents, gv, 5)
            assert extents[:6].tolist() == [255 - q, q] * 3, (c, gv)
            assert extents[7] == 5
