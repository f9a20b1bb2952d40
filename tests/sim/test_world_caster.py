"""The world caster: Embree's fast traversal plus the exact guard must give what Embree's
robust traversal of the whole scene gives."""

from __future__ import annotations

import numpy as np

from offroad.mapping.grid import GridSpec
from offroad.sim.casters import EmbreeCaster
from offroad.sim.semantics import SemanticClass
from offroad.sim.world_caster import scene_mesh, terrain_hit


def _robust_scene(gt) -> EmbreeCaster:
    """The whole scene (terrain + parts, in the world caster's part order), robust."""
    vertices, faces, labels, face_part = scene_mesh(
        gt.terrain, [(p.vertices_world, p.faces, p.label) for p in gt.parts]
    )
    return EmbreeCaster(vertices, faces, labels, face_part=face_part, robust=True)


def _fans(world, count: int, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """LiDAR-like ray fans (all directions, 2 deg apart) from ``count`` random points
    0.3-2 m above the ground; float32 origins, directions, tmax."""
    el, az = np.meshgrid(np.radians(np.arange(-30, 31, 2.0)), np.radians(np.arange(0, 360, 2.0)))
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)
    d = d.reshape(-1, 3)
    x0, y0, x1, y1 = world.terrain.bounds
    origins, dirs = [], []
    for _ in range(count):
        x, y = rng.uniform(x0 + 10, x1 - 10), rng.uniform(y0 + 10, y1 - 10)
        z = world.terrain.height_at(x, y) + rng.uniform(0.3, 2.0)
        origins.append(np.tile([x, y, z], (len(d), 1)))
        dirs.append(d)
    o = np.concatenate(origins).astype(np.float32)
    return o, np.concatenate(dirs).astype(np.float32), np.full(len(o), 60.0, np.float32)


def _assert_same(ours, ref, o=None, d=None, terrain=None):
    """Equal results; with ``o``, ``d``, ``terrain``, a few rays may differ where the
    robust cast grazes the ground within 0.1 mm (Embree's vertices are float32, the
    exact terrain walk's float64)."""
    (d1, l1, b1, p1), (d2, l2, b2, p2) = ours, ref
    differ = (np.isfinite(d1) != np.isfinite(d2)) | (l1 != l2) | (b1 != b2) | (p1 != p2)
    if terrain is not None and differ.any():
        k = np.flatnonzero(differ)
        assert len(k) <= 3
        at = o[k] + d[k] * d2[k, None]
        assert np.all(p2[k] == -1) and np.all(np.isfinite(d2[k]))
        graze = np.abs(at[:, 2] - terrain.height_at(at[:, 0], at[:, 1]))
        assert graze.max() < 1e-4
        keep = ~differ
        d1, l1, b1, p1 = d1[keep], l1[keep], b1[keep], p1[keep]
        d2, l2, b2, p2 = d2[keep], l2[keep], b2[keep], p2[keep]
    np.testing.assert_array_equal(np.isfinite(d1), np.isfinite(d2))
    both = np.isfinite(d1)
    np.testing.assert_allclose(d1[both], d2[both], atol=1e-6)
    np.testing.assert_array_equal(l1, l2)
    np.testing.assert_array_equal(b1, b2)
    np.testing.assert_array_equal(p1, p2)


def test_terrain_walk_matches_robust_embree(default_world):
    terrain = default_world.terrain
    tv, tf = terrain.triangles()
    ref = EmbreeCaster(tv, tf, np.zeros(len(tf), np.uint8), robust=True)
    rng = np.random.default_rng(3)
    n = 3000
    x0, y0, x1, y1 = terrain.bounds
    xy = np.column_stack([rng.uniform(x0 + 1, x1 - 1, n), rng.uniform(y0 + 1, y1 - 1, n)])
    z = terrain.height_at(xy[:, 0], xy[:, 1]) + rng.uniform(-1.0, 3.0, n)  # some below
    d = rng.normal(size=(n, 3))
    d[: n // 3, 2] = -np.abs(d[: n // 3, 2]) * 0.2  # grazing, downward
    d[-50:] = [0.0, 0.0, -1.0]  # vertical, on the cell diagonals (where fast casts slip)
    xy[-50:] = np.round(xy[-50:] / terrain.resolution) * terrain.resolution + 0.5 * np.array(
        [terrain.resolution, terrain.resolution]
    )
    z[-50:] = 20.0
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.column_stack([xy, z]).astype(np.float32)
    d = d.astype(np.float32)
    tmax = np.full(n, 80.0, np.float32)
    dist, _, back = ref.cast(o, d, tmax)
    heights = np.ascontiguousarray(terrain.heights, np.float64)
    ours = np.array(
        [
            terrain_hit(
                heights,
                *terrain.origin,
                terrain.resolution,
                *map(float, o[i]),
                *map(float, d[i]),
                80.0,
            )  # fmt: skip
            for i in range(n)
        ]
    )
    np.testing.assert_array_equal(np.isfinite(ours[:, 0]), np.isfinite(dist))
    hit = np.isfinite(dist)
    assert hit.sum() > n // 2 and hit[-50:].all() and back.any()
    np.testing.assert_allclose(ours[hit, 0], dist[hit], atol=1e-7)
    np.testing.assert_array_equal(ours[hit, 1].astype(bool), back[hit])


def test_world_caster_matches_robust_scene(default_world):
    gt = default_world.ground_truth
    rng = np.random.default_rng(0)
    o, d, tmax = _fans(default_world, 40, rng)
    ours = gt.caster.cast_parts(o, d, tmax)
    _assert_same(ours, _robust_scene(gt).cast_parts(o, d, tmax), o, d, default_world.terrain)


def _faces_away(caster, prim, dirs) -> np.ndarray:
    """Whether each ray meets triangle ``prim`` from behind."""
    return np.einsum("ij,ij->i", caster.normals[np.maximum(prim, 0)], dirs) > 0


def test_rays_that_slip_through_are_caught_and_recast(default_world, monkeypatch):
    """Simulated slips: for some rays the fast pass reports what lies just past the true
    first surface (what a ray that slipped through an edge sees)."""
    gt = default_world.ground_truth
    caster = gt.caster
    ref = _robust_scene(gt)
    o, d, tmax = _fans(default_world, 6, np.random.default_rng(1))
    truth = ref.cast_parts(o, d, tmax)
    prim_true = ref.first_hits(o, d, tmax)
    hit = np.flatnonzero(np.isfinite(truth[0]))
    past = o[hit] + d[hit] * (truth[0][hit, None] + 1e-3).astype(np.float32)
    prim_past = ref.first_hits(past.astype(np.float32), d[hit], tmax[hit])
    # left unseen (module docstring): into a part, onto a surface inside it
    inner = (truth[3][hit] >= 0) & ~(
        (prim_past >= 0)
        & (ref.face_part[np.maximum(prim_past, 0)] == truth[3][hit])
        & _faces_away(ref, prim_past, d[hit])
    )
    slip = hit[~inner][::7]
    terrain_slips = int(np.count_nonzero(truth[3][slip] < 0))
    object_slips = len(slip) - terrain_slips
    assert terrain_slips > 100 and object_slips > 20
    fake = prim_true.copy()
    fake[slip] = prim_past[~inner][::7]
    full = caster._full
    monkeypatch.setattr(full, "first_hits", lambda *a: fake)
    before = caster.recast
    _assert_same(caster.cast_parts(o, d, tmax), truth)
    assert caster.recast - before >= len(slip)


def test_ground_truth_rasters_are_finite_and_match_robust_vertical_casts(default_world):
    gt = default_world.ground_truth
    x0, y0, x1, y1 = default_world.terrain.bounds
    grid = GridSpec((x0, y0), 0.5, (int((x1 - x0) / 0.5), int((y1 - y0) / 0.5)))
    solid = gt.elevation(grid)
    top = gt.elevation(grid, solid_only=False)
    assert np.isfinite(solid).all() and np.isfinite(top).all()
    assert (top >= solid - 1e-9).all() and (top > solid + 0.1).any()
    # the full scene, robust, cast straight down without skipping anything
    xy = gt._cell_centers(grid)
    n = len(xy)
    z0 = gt.z_top
    o = np.column_stack([xy, np.full(n, z0)]).astype(np.float32)
    dist, labels, _ = _robust_scene(gt).cast(
        o, np.tile(np.float32([0, 0, -1]), (n, 1)), np.full(n, 100.0, np.float32)
    )
    np.testing.assert_allclose(top.ravel(), z0 - dist, atol=1e-5)
    bev = gt.semantic_bev(grid, include_canopy=True).ravel()
    painted = labels == SemanticClass.TERRAIN  # the BEV relabels mud and water
    np.testing.assert_array_equal(bev[~painted], labels[~painted])


def test_a_nan_ray_hits_nothing(default_world):
    caster = default_world.ground_truth.caster
    o = np.array([[0.0, 0.0, np.nan]], np.float32)
    d = np.array([[0.0, 0.0, -1.0]], np.float32)
    dist, _, _ = caster.cast(o, d, np.array([10.0], np.float32))
    assert not np.isfinite(dist).any()


def test_the_whole_scene_is_built_at_the_first_cast_only():
    """A world that is never scanned never puts its terrain into Embree (most of its build
    time); its ground-truth rasters need the objects alone. The first scan builds it,
    and scans are then those of the scene built eagerly."""
    from offroad.sim.config import WorldConfig
    from offroad.sim.world import World

    objects = {"rocks": {"count": 20}, "bushes": {"count": 10}, "trees": {"count": 5}}
    world = World(WorldConfig(seed=3, terrain={"size": 40.0}, objects=objects))
    caster = world.ground_truth.caster
    world.ground_truth.elevation(GridSpec((-10.0, -10.0), 0.5, (40, 40)))
    world.ground_truth.semantic_bev(GridSpec((-10.0, -10.0), 0.5, (40, 40)))
    assert caster._full is None
    scan = world.scan()
    assert caster._full is caster.scene
    vertices, faces, labels, face_part = scene_mesh(
        world.terrain, [(p.vertices_world, p.faces, p.label) for p in world.ground_truth.parts]
    )
    eager = EmbreeCaster(
        vertices, faces, labels, caster.surface_label_fn, face_part=face_part, robust=False
    )
    for a, b in zip(
        (eager.normals, eager.offsets, eager.face_labels, eager.face_part),
        (
            caster.scene.normals,
            caster.scene.offsets,
            caster.scene.face_labels,
            caster.scene.face_part,
        ),
        strict=True,
    ):
        np.testing.assert_array_equal(a, b)
    assert np.isfinite(scan.ranges).any()
    assert caster.z_top == float(vertices[:, 2].max())
