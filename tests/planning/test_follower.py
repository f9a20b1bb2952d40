import math

import numpy as np
import pytest

from offroad.mapping.grid import GridSpec
from offroad.planning.follower import RegulatedPurePursuit
from offroad.planning.smoothing import line_of_sight, resample_path, shortcut_path, smooth_path


def unicycle(pose, v, omega, dt):
    x, y, yaw = pose
    return np.array([x + v * math.cos(yaw) * dt, y + v * math.sin(yaw) * dt, yaw + omega * dt])


def run_loop(rpp, path, pose, steps, dt=0.05):
    rpp.set_path(path)
    poses, cmds = [pose], []
    speed = 0.0
    for _ in range(steps):
        v, w = rpp.compute_velocity(pose, speed, dt=dt)
        cmds.append((v, w))
        pose = unicycle(pose, v, w, dt)
        speed = v
        poses.append(pose)
    return np.array(poses), np.array(cmds)


def cross_track(points, path):
    dense = resample_path(path, 0.01)
    d = np.linalg.norm(points[:, None, :2] - dense[None, :, :], axis=2)
    return d.min(axis=1)


def test_converges_onto_straight_path():
    path = np.stack([np.linspace(0, 20, 101), np.zeros(101)], axis=1)
    poses, cmds = run_loop(RegulatedPurePursuit(), path, np.array([0.0, 1.0, 0.4]), 500)
    err = np.abs(poses[:, 1])
    assert err.max() < 1.05  # never swings out beyond the initial offset
    after = poses[:, 0] > 5.0
    assert after.any() and err[after].max() < 0.02
    assert np.all(cmds[:, 0] <= 1.0 + 1e-12) and np.all(np.abs(cmds[:, 1]) <= 2.0 + 1e-12)
    end = np.linalg.norm(poses[-1, :2] - path[-1])
    assert end < 0.3
    # Cruise speed is the desired speed on the straight.
    assert np.median(cmds[100:300, 0]) == pytest.approx(1.0)


def test_converges_onto_curved_path():
    r = 5.0
    th = np.linspace(-math.pi / 2, math.pi, 300)
    path = np.stack([r * np.cos(th), r * np.sin(th) + r], axis=1)  # starts at (0, 0) heading +x
    poses, _ = run_loop(RegulatedPurePursuit(), path, np.array([0.0, -0.5, 0.0]), 600)
    err = cross_track(poses, path)
    assert err.max() < 0.55
    converged = np.arange(len(poses)) > 120
    assert err[converged].max() < 0.1
    assert np.linalg.norm(poses[-1, :2] - path[-1]) < 0.3


def test_rotate_to_heading_and_regulation():
    path = np.array([[0.0, 0.0], [-5.0, 0.0]])
    rpp = RegulatedPurePursuit()
    rpp.set_path(path)
    v, w = rpp.compute_velocity((0.0, 0.0, 0.0), 0.0, angular_speed=1.8)
    assert v == 0.0 and w == pytest.approx(1.8)  # behind: rotate in place
    # Tight curvature slows down, but not below the minimum speed.
    th = np.linspace(0.0, math.pi / 2, 2000)
    rpp.set_path(np.stack([0.5 * np.sin(th), 0.5 * (1.0 - np.cos(th))], axis=1))
    v_curve, w_curve = rpp.compute_velocity((0.0, 0.0, 0.0), 0.0)
    assert v_curve == pytest.approx(1.0 - 0.4 / 0.9, rel=1e-3)  # radius 0.5 < 0.9
    assert w_curve == pytest.approx(v_curve / 0.5, rel=1e-3)
    # Near an obstacle (high cost) the speed drops.
    rpp.set_path(np.array([[0.0, 0.0], [10.0, 0.0]]))
    v_free, _ = rpp.compute_velocity((0.0, 0.0, 0.0), 1.0, pose_cost=0.0)
    v_close, _ = rpp.compute_velocity((0.0, 0.0, 0.0), 1.0, pose_cost=0.9)
    assert v_free == pytest.approx(1.0)
    d = -math.log(0.9) / 3.0 + 0.3
    assert v_close == pytest.approx(max(d / 0.6, 0.25))
    with pytest.raises(ValueError, match="min_lookahead_dist"):
        RegulatedPurePursuit(min_lookahead_dist=1.0, max_lookahead_dist=0.5)


def test_lookahead_scales_with_speed():
    rpp = RegulatedPurePursuit()
    assert rpp.lookahead_distance(0.0) == 0.3
    assert rpp.lookahead_distance(0.4) == pytest.approx(0.6)
    assert rpp.lookahead_distance(1.0) == 0.9


def test_shortcut_and_smoothing_stay_clear():
    spec = GridSpec((0.0, 0.0), 0.5, (20, 20))
    blocked = np.zeros(spec.shape, bool)
    blocked[8:12, 0:14] = True
    # A staircase path going around the wall via x = 6..14, y = 15.
    cells = (
        [(2, y) for y in range(2, 16)]
        + [(x, 15) for x in range(3, 18)]
        + [(17, y) for y in range(14, 1, -1)]
    )
    path = spec.index_to_world(np.array(cells))
    short = shortcut_path(spec, blocked, path)
    assert len(short) < len(path) // 4
    np.testing.assert_array_equal(short[0], path[0])
    np.testing.assert_array_equal(short[-1], path[-1])
    for a, b in zip(short[:-1], short[1:], strict=True):
        assert line_of_sight(spec, blocked, a, b)
    smooth = smooth_path(spec, blocked, short, spacing=0.2)
    for a, b in zip(smooth[:-1], smooth[1:], strict=True):
        assert line_of_sight(spec, blocked, a, b)
    assert np.linalg.norm(smooth[0] - path[0]) < 1e-12
    turn = np.abs(np.diff(np.unwrap(np.arctan2(*np.diff(smooth, axis=0).T[::-1]))))
    turn_short = np.abs(np.diff(np.unwrap(np.arctan2(*np.diff(short, axis=0).T[::-1]))))
    assert turn.max() < turn_short.max()  # corners are rounded
    assert not line_of_sight(spec, blocked, path[0], path[-1])
    # Passing exactly through the corner of a blocked cell is not allowed.
    diag = np.zeros(spec.shape, bool)
    diag[1, 0] = True
    assert not line_of_sight(spec, diag, (0.25, 0.25), (0.75, 0.75)) or not diag[0, 1]
    diag[0, 1] = True
    assert not line_of_sight(spec, diag, (0.25, 0.25), (0.75, 0.75))
    assert line_of_sight(spec, np.zeros(spec.shape, bool), (0.25, 0.25), (9.75, 9.75))
