"""The Mapper pipeline, its configuration and its handling of bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from offroad.mapping.config import MapperConfig
from offroad.mapping.costmap import LETHAL_OBSTACLE, Costmap2D
from offroad.mapping.grid import GridSpec
from offroad.mapping.mapper import Mapper
from offroad.mapping.traversability import TraversabilityMap

GRID = GridSpec((-15.0, -15.0), 0.2, (150, 150))


def small_config(**overrides) -> MapperConfig:
    data = {"voxels": {"shape": (60, 60, 16)}, "occupancy": {"max_range": 20.0}}
    for k, v in overrides.items():
        data.setdefault(k, {}).update(v)
    return MapperConfig.model_validate(data)


def field_boxes(rng, x0, y0, label, n=12, height=(0.4, 0.9)):
    boxes = []
    for _ in range(n):
        c = rng.uniform([x0, y0], [x0 + 3.0, y0 + 3.0])
        s = rng.uniform(0.3, 0.6)
        h = rng.uniform(*height)
        boxes.append(((c[0] - s / 2, c[1] - s / 2, 0.0), (c[0] + s / 2, c[1] + s / 2, h), label))
    return boxes


def scan_sequence(lidar, boxes, n=6):
    d = lidar.beam_directions(32, 720, -25, 15)
    for k in range(n):
        origin = np.array([0.13 * k + 0.01, 0.07 * k - 0.02, 0.7])
        pts, lab, hit = lidar.cast(
            origin, d, planes=[((0, 0, 1), 0.0, lidar.TERRAIN)], boxes=boxes, max_range=20.0
        )
        yield pts, lab, hit, origin


def footprint_cells(boxes):
    mask = np.zeros(GRID.shape, bool)
    for lo, hi, _ in boxes:
        i0, _ = GRID.world_to_index(np.array(lo[:2]))
        i1, _ = GRID.world_to_index(np.array(hi[:2]))
        mask[i0[0] : i1[0] + 1, i0[1] : i1[1] + 1] = True
    return mask


def test_bush_field_traversable_rock_field_not(lidar):
    rng = np.random.default_rng(7)
    bushes = field_boxes(rng, 3.0, 1.5, lidar.BUSH)
    rocks = field_boxes(rng, 3.0, -4.5, lidar.ROCK)
    m = Mapper.from_config(small_config(), GRID)
    for pts, lab, hit, origin in scan_sequence(lidar, bushes + rocks):
        stats = m.update(
            pts, origin, labels=lab, hit=hit, robot_pose=np.r_[origin[:2], 0.0, 0, 0, 0]
        )
    assert stats.ground["obstacle"] > 100
    tr = m.traversability
    bush_cells = footprint_cells(bushes) & ~tr.unknown
    rock_cells = footprint_cells(rocks) & (m.semantics2d.label == lidar.ROCK)
    assert bush_cells.sum() > 30 and rock_cells.sum() > 30
    # vegetation: occupied in the LiDAR ...
    assert (m.occupancy2d.state()[footprint_cells(bushes)] == 1).sum() > 10
    # ... but drivable
    assert tr.lethal[bush_cells].mean() < 0.05
    assert np.median(tr.cost[bush_cells]) < 0.5
    assert tr.lethal[rock_cells].all()
    cm = m.costmap()
    assert (cm[rock_cells] == LETHAL_OBSTACLE).all()
    assert (cm[bush_cells] < LETHAL_OBSTACLE).mean() > 0.95
    # the same field without labels: geometry alone turns the bushes into obstacles
    m2 = Mapper.from_config(small_config(), GRID)
    for pts, _, hit, origin in scan_sequence(lidar, bushes):
        m2.update(pts, origin, hit=hit)
    assert m2.traversability.lethal[footprint_cells(bushes)].mean() > 0.2


def test_nan_inf_dropped_counted_never_written(lidar):
    m = Mapper.from_config(small_config(), GRID)
    pts, lab, hit, origin = next(scan_sequence(lidar, []))
    pts = pts.copy()
    pts[::7] = np.nan
    pts[3::11, 1] = np.inf
    n_bad = int((~np.isfinite(pts).all(axis=1)).sum())
    stats = m.update(pts, origin, labels=lab, hit=hit)
    assert stats.scan.nonfinite_dropped == n_bad and stats.scan.points_in == len(pts)
    for arr in (
        m.occupancy2d.logodds,
        m.voxels.logodds,
        m.elevation.mean,
        m.elevation.variance,
        m.traversability.cost,
        m.traversability.slope,
    ):
        assert np.isfinite(arr).all()


def test_empty_scan_and_origin_outside_window():
    m = Mapper.from_config(small_config(), GRID)
    stats = m.update(np.zeros((0, 3)), np.zeros(3))
    assert stats.scan.points_in == 0
    assert not m.occupancy2d.known().any() and m.traversability.unknown.all()
    far = np.array([100.0, 100.0, 0.7])
    pts = far + np.array([[1.0, 0.0, -0.7], [0.0, 2.0, -0.7], [-50.0, -50.0, -0.7]])
    m.update(pts, far)
    assert np.isfinite(m.occupancy2d.logodds).all()
    assert m.voxels.spec.contains(np.array([far]))[0]  # the window follows the robot
    # a beam from outside that crosses the 2D map only clears it
    assert not (m.occupancy2d.state() == 1).any()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"points_world": np.zeros((4, 2))}, "points_world"),
        ({"points_world": [["a", "b", "c"]]}, "points_world"),
        ({"origin_world": np.zeros(4)}, "origin_world"),
        ({"labels": np.zeros(3, int)}, "labels"),
        ({"labels": np.full(4, 9)}, "labels"),
        ({"hit": np.ones(4)}, "hit"),
        ({"robot_pose": np.zeros(3)}, "robot_pose"),
        ({"robot_pose": np.full(6, np.nan)}, "robot_pose"),
    ],
)
def test_bad_input_names_argument(kwargs, match):
    args = {"points_world": np.ones((4, 3)), "origin_world": np.zeros(3)}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        Mapper.from_config(small_config(), GRID).update(**args)


def test_deterministic_and_reset(lidar):
    rng = np.random.default_rng(1)
    boxes = field_boxes(rng, 2.0, -1.0, lidar.ROCK, n=5)
    runs = []
    for _ in range(2):
        m = Mapper.from_config(small_config(), GRID)
        for pts, lab, hit, origin in scan_sequence(lidar, boxes, n=3):
            m.update(pts, origin, labels=lab, hit=hit)
        runs.append(m)
    a, b = runs
    for get in (
        lambda m: m.occupancy2d.logodds,
        lambda m: m.voxels.logodds,
        lambda m: m.elevation.mean,
        lambda m: m.traversability.cost,
        lambda m: m.costmap(),
        lambda m: m.voxels.to_orad(np.zeros(4)),
    ):
        np.testing.assert_array_equal(get(a), get(b))
    a.reset()
    assert not a.occupancy2d.known().any() and not a.voxels.known().any()
    assert a.traversability.unknown.all() and (a.costmap() == 255).all()


def test_self_hits_dropped_by_label():
    m = Mapper.from_config(small_config(), GRID)
    pts = np.array([[0.3, 0.0, 0.5], [3.0, 0.0, 0.0]])
    stats = m.update(pts, np.array([0.0, 0.0, 0.7]), labels=np.array([8, 1]))
    assert stats.scan.label_dropped == 1
    assert not (m.voxels.state() == 1)[tuple(m.voxels.spec.world_to_index(pts[0])[0])]


def test_layers_can_be_switched_off(lidar):
    cfg = small_config(
        voxels={"enabled": False}, costmap={"enabled": False}, traversability={"enabled": False}
    )
    m = Mapper.from_config(cfg, GRID)
    assert m.voxels is None and m.traversability is None
    pts, lab, hit, origin = next(scan_sequence(lidar, []))
    stats = m.update(pts, origin, labels=lab, hit=hit)
    assert stats.voxels is None and m.elevation.valid.any()
    with pytest.raises(RuntimeError, match="costmap"):
        m.costmap()


def test_config_yaml(tmp_path):
    path = tmp_path / "mapper.yaml"
    path.write_text("occupancy:\n  max_range: 30.0\nvoxels:\n  resolution: 0.25\n")
    cfg = MapperConfig.from_yaml(path)
    assert cfg.occupancy.max_range == 30.0 and cfg.voxels.resolution == 0.25
    m = Mapper.from_config(cfg, GRID)
    assert m.occupancy2d.max_range == 30.0 and m.voxels.spec.resolution == 0.25
    path.write_text("occupancy:\n  max_rnage: 30.0\n")
    with pytest.raises(ValueError, match=r"mapper\.yaml.*occupancy\.max_rnage"):
        MapperConfig.from_yaml(path)
    path.write_text("occupancy:\n  p_hit: 1.5\n")
    with pytest.raises(ValueError, match=r"occupancy\.p_hit"):
        MapperConfig.from_yaml(path)
    path.write_text("traversability:\n  semantic_cost: [0.0, 0.5]\n")
    with pytest.raises(ValueError, match="semantic_cost"):
        MapperConfig.from_yaml(path)
    path.write_text("elevation:\n  enabled: false\n")
    with pytest.raises(ValueError, match="elevation"):
        MapperConfig.from_yaml(path)


@given(
    arrays(
        np.float64,
        st.tuples(st.integers(0, 30), st.just(3)),
        elements=st.one_of(
            st.floats(-20, 20),
            st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300, 1e150, 0.0]),
        ),
    ),
    st.lists(st.floats(-5, 5), min_size=3, max_size=3),
)
@settings(max_examples=30, deadline=None)
def test_property_no_nan_in_any_layer(points, origin):
    m = Mapper.from_config(small_config(), GRID)
    labels = np.arange(points.shape[0]) % 9
    hit = np.arange(points.shape[0]) % 4 != 0
    for _ in range(2):
        m.update(points, np.array(origin), labels=labels, hit=hit)
    for arr in (
        m.occupancy2d.logodds,
        m.voxels.logodds,
        m.elevation.mean,
        m.elevation.variance,
        m.elevation.min,
        m.elevation.max,
        m.traversability.cost,
        m.traversability.slope,
        m.traversability.roughness,
        m.traversability.step,
    ):
        assert np.isfinite(arr).all()
    assert np.all((m.traversability.cost >= 0) & (m.traversability.cost <= 1))
    lo = m.occupancy2d.logodds
    assert lo.min() >= np.float32(m.occupancy2d.model.l_min) - 1e-6
    assert lo.max() <= np.float32(m.occupancy2d.model.l_max) + 1e-6


def test_incremental_layers_match_full_recompute(lidar):
    # every traversability cell whose inputs changed is recomputed: with no elevation
    # change threshold, the incremental layers equal a recompute from scratch
    rng = np.random.default_rng(5)
    boxes = field_boxes(rng, 2.0, -2.0, lidar.ROCK, n=6) + field_boxes(rng, 2.0, 1.5, lidar.BUSH)
    m = Mapper.from_config(small_config(elevation={"change_epsilon": 0.0}), GRID)
    assert m.elevation.change_epsilon == 0.0
    for pts, lab, hit, origin in scan_sequence(lidar, boxes, n=4):
        m.update(pts, origin, labels=lab, hit=hit, robot_pose=np.r_[origin[:2], 0.0, 0, 0, 0])
    tr = m.traversability
    full = TraversabilityMap(
        GRID,
        slope_critical=float(tr.critical[0]),
        roughness_critical=float(tr.critical[1]),
        step_critical=float(tr.critical[2]),
    )
    drop = m.layers["dropoff"]
    full.update_all(
        m.elevation.mean,
        m.elevation.count,
        m.occupancy2d.state(),
        m.semantics2d.label,
        dropoff=(drop.cost, drop.lethal),
    )
    for name in ("slope", "roughness", "step", "cost", "lethal", "unknown"):
        np.testing.assert_array_equal(getattr(tr, name), getattr(full, name), err_msg=name)
    assert tr.lethal.any() and (~tr.unknown).sum() > 1000
    cm = Costmap2D(GRID)
    cm.update(np.arange(GRID.size), full.cost, full.lethal, full.unknown)
    np.testing.assert_array_equal(m.costmap(), cm.costmap)


def test_voxels_on_a_second_thread_give_the_same_maps(lidar):
    import copy
    import pickle

    rng = np.random.default_rng(3)
    boxes = field_boxes(rng, 2.0, -1.0, lidar.ROCK, n=5)
    data = small_config().model_dump()
    mappers = [
        Mapper.from_config(MapperConfig.model_validate({**data, "threads": t}), GRID)
        for t in (1, 2)
    ]
    assert [m.threads for m in mappers] == [1, 2]
    scans = list(scan_sequence(lidar, boxes, n=4))
    for pts, lab, hit, origin in scans[:2]:
        s1, s2 = (m.update(pts, origin, labels=lab, hit=hit) for m in mappers)
        assert s1.voxels == s2.voxels and s1.occupancy2d == s2.occupancy2d
        assert "voxels" in s2.timings_s
    # a threaded mapper copies and pickles (its thread is made again on use)
    mappers += [copy.deepcopy(mappers[1]), pickle.loads(pickle.dumps(mappers[1]))]
    for pts, lab, hit, origin in scans[2:]:
        for m in mappers:
            m.update(pts, origin, labels=lab, hit=hit)
    ref = mappers[0]
    for m in mappers[1:]:
        np.testing.assert_array_equal(m.voxels.logodds, ref.voxels.logodds)
        np.testing.assert_array_equal(
            m.voxels.to_orad(np.zeros(4)), ref.voxels.to_orad(np.zeros(4))
        )
        np.testing.assert_array_equal(m.occupancy2d.logodds, ref.occupancy2d.logodds)
        np.testing.assert_array_equal(m.costmap(), ref.costmap())
        m.close()
    with pytest.raises(ValueError, match="threads"):
        MapperConfig(threads=3)


def test_deferred_traversability_reads_the_same_maps(lidar):
    rng = np.random.default_rng(7)
    boxes = field_boxes(rng, 2.0, -2.0, lidar.ROCK, n=6) + field_boxes(rng, 2.0, 1.5, lidar.BUSH)
    exact = {"change_epsilon": 0.0}
    eager = Mapper.from_config(small_config(elevation=exact), GRID)
    lazy = Mapper.from_config(
        small_config(elevation=exact, traversability={"deferred": True}), GRID
    )
    assert lazy.deferred_traversability and not eager.deferred_traversability
    names = ("slope", "roughness", "step", "cost", "lethal", "unknown")
    for k, (pts, lab, hit, origin) in enumerate(scan_sequence(lidar, boxes, n=5)):
        pose = np.r_[origin[:2], 0.0, 0, 0, 0]
        s_eager = eager.update(pts, origin, labels=lab, hit=hit, robot_pose=pose)
        s_lazy = lazy.update(pts, origin, labels=lab, hit=hit, robot_pose=pose)
        assert s_eager.traversability_recomputed > 0 and s_lazy.traversability_recomputed == 0
        if k == 2:
            # a window read makes that window current, and only it
            i0, i1, j0, j1 = 60, 100, 50, 90
            tr = lazy.traversability_window(i0, i1, j0, j1)
            assert lazy.pending("traversability") > 0
            ref = eager.traversability
            for name in names:
                np.testing.assert_array_equal(
                    getattr(tr, name)[i0:i1, j0:j1], getattr(ref, name)[i0:i1, j0:j1], name
                )
        if k == 3:
            # an oriented square: every cell under it is current
            center, yaw, half = np.array([4.0, 0.5]), 0.6, 3.0
            tr = lazy.traversability_near(center, yaw, half)
            assert lazy.pending("traversability") > 0
            u = np.linspace(-half, half, 61)
            f, lt = np.meshgrid(u, u, indexing="ij")
            xy = center + np.stack(
                [np.cos(yaw) * f - np.sin(yaw) * lt, np.sin(yaw) * f + np.cos(yaw) * lt], -1
            ).reshape(-1, 2)
            idx, ok = GRID.world_to_index(xy)
            cells = tuple(idx[ok].T)
            ref = eager.traversability
            for name in names:
                np.testing.assert_array_equal(
                    getattr(tr, name)[cells], getattr(ref, name)[cells], name
                )
    for name in names:
        np.testing.assert_array_equal(
            getattr(lazy.traversability, name), getattr(eager.traversability, name), name
        )
    assert lazy.pending("traversability") == 0
    np.testing.assert_array_equal(lazy.costmap(), eager.costmap())
    assert (lazy.costmap() != 255).sum() > 1000
    lazy.reset()
    assert lazy.pending("traversability") == 0 and (lazy.costmap() == 255).all()


def test_a_shared_mapper_takes_turns():
    """Scans fed from two threads give the map that the same scans give fed in turn."""
    import sys
    import threading

    rng = np.random.default_rng(7)
    scans = []
    for _ in range(12):
        pts = rng.uniform(-8.0, 8.0, (3000, 3))
        pts[:, 2] = rng.uniform(-0.2, 1.5, 3000)
        scans.append(pts)
    origin = np.array([0.0, 0.0, 1.0])
    cfg = MapperConfig()
    shared = Mapper.from_config(cfg, GRID)
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    order: list[int] = []

    def feed(ids):
        for i in ids:
            shared.update(scans[i], origin)
            order.append(i)  # under the GIL, right after the update took its turn

    threads = [threading.Thread(target=feed, args=(range(k, 12, 2),)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    sys.setswitchinterval(old)
    # log-odds updates commute only approximately (clamping): replay in the same order
    serial = Mapper.from_config(cfg, GRID)
    for i in order:
        serial.update(scans[i], origin)
    np.testing.assert_array_equal(shared.occupancy2d.logodds, serial.occupancy2d.logodds)
    np.testing.assert_array_equal(shared.elevation.mean, serial.elevation.mean)
    np.testing.assert_array_equal(shared.costmap(), serial.costmap())
    import pickle

    assert pickle.loads(pickle.dumps(shared)).nbytes() == shared.nbytes()
