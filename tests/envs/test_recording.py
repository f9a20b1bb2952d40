"""ROS 2 MCAP recordings, read back by an independent reader (mcap + mcap_ros2's decoder)."""

from __future__ import annotations

import json
import math
from collections import Counter

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from offroad.envs import cli
from offroad.envs.drivers import PlannerDriver
from offroad.envs.offroad_nav import OffRoadNavEnv
from offroad.envs.recording import (
    POINT_DTYPE,
    TOPICS,
    RecordRos2,
    nav2_occupancy_values,
    occupancy_values,
)
from offroad.sim.semantics import SemanticClass

STEPS = 25


def read_back(path):
    """``(messages by topic: [(log_time_ns, schema name, decoded)], metadata records)``."""
    by_topic: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            by_topic.setdefault(channel.topic, []).append((message.log_time, schema.name, decoded))
    return by_topic, meta


def stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A recorded A* episode of STEPS steps, and what the sim produced at each step."""
    from offroad.envs.presets import SMALL_WORLD

    out = tmp_path_factory.mktemp("rec")
    base = OffRoadNavEnv(world_config=SMALL_WORLD, goal_distance=(10.0, 15.0))
    env = RecordRos2(base, out, map_rate_hz=2.0)
    obs, info = env.reset(seed=7)
    driver = PlannerDriver(base)
    sim = {"pose": [], "quat": [], "twist": [], "scan": [], "time": [], "action": [], "maps": {}}

    def keep(info):
        state = base.world.robot_state()
        sim["pose"].append(state.position.copy())
        sim["quat"].append(state.quat.copy())
        sim["twist"].append(np.concatenate([state.linear_velocity, state.angular_velocity]))
        sim["scan"].append(base.last_scan)
        sim["time"].append(info["time"])
        if round(info["time"] * 10) % 5 == 0:  # 2 Hz at 0.1 s steps
            sim["maps"][round(info["time"] * 1e9)] = (
                occupancy_values(base.maps.occupancy(), base.maps.known()),
                nav2_occupancy_values(base.maps.costmap()),
            )

    keep(info)
    for _ in range(STEPS):
        action = driver.act(obs, info)
        sim["action"].append(np.asarray(action, float))
        part = list(out.glob("*.part"))
        obs, _, _, _, info = env.step(action)
        keep(info)
    assert part and not list(out.glob("*.mcap")), "written under a temporary name"
    env.close()
    assert sorted(p.name for p in out.iterdir()) == ["7.mcap"]
    topics, meta = read_back(out / "7.mcap")
    return base, sim, topics, meta


def test_every_topic_has_its_standard_type_and_count(recorded):
    _, _, topics, _ = recorded
    for topic, msgs in topics.items():
        assert {name for _, name, _ in msgs} == {TOPICS[topic]}
    counts = Counter({t: len(m) for t, m in topics.items()})
    assert counts["/points"] == counts["/tf"] == counts["/odom"] == STEPS + 1
    assert counts["/cmd_vel"] == STEPS
    assert counts["/tf_static"] == counts["/goal_pose"] == 1
    assert counts["/map"] == counts["/costmap"] == 1 + STEPS // 5  # 0, 0.5, 1.0 ... s
    assert 1 <= counts["/plan"] <= STEPS + 1


def test_stamps_are_simulation_time_and_frames_follow_rep_105(recorded):
    _, sim, topics, _ = recorded
    want = [round(t * 1e9) for t in sim["time"]]
    assert [stamp_ns(m.header) for _, _, m in topics["/points"]] == want
    assert [log for log, _, _ in topics["/odom"]] == want
    assert {m.header.frame_id for _, _, m in topics["/points"]} == {"lidar"}
    odom = topics["/odom"][0][2]
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    tf = [m.transforms[0] for _, _, m in topics["/tf"]]
    assert {(t.header.frame_id, t.child_frame_id) for t in tf} == {("odom", "base_link")}
    static = {
        (t.header.frame_id, t.child_frame_id): t for t in topics["/tf_static"][0][2].transforms
    }
    assert set(static) == {("map", "odom"), ("base_link", "lidar")}
    lidar = static[("base_link", "lidar")].transform
    assert lidar.translation.z == pytest.approx(0.45) and lidar.rotation.w == pytest.approx(1.0)
    for _, _, m in topics["/map"] + topics["/costmap"] + topics["/plan"]:
        assert m.header.frame_id == "map"
    # /cmd_vel k is the command applied over step k, stamped when it began
    assert [log for log, _, _ in topics["/cmd_vel"]] == want[:-1]


def test_points_are_the_sweep_the_sim_cast(recorded):
    base, sim, topics, _ = recorded
    pattern = base.world.lidar.pattern
    c, h = pattern.shape
    dirs = pattern.directions_sensor().reshape(c, h, 3)
    for (_, _, msg), scan in zip(topics["/points"], sim["scan"], strict=True):
        assert (msg.height, msg.width, msg.point_step) == (c, h, 28)
        assert [(f.name, f.offset) for f in msg.fields] == [
            (n, POINT_DTYPE.fields[n][1]) for n in POINT_DTYPE.names
        ]
        cloud = np.frombuffer(bytes(msg.data), POINT_DTYPE).reshape(c, h)
        hit = scan.hit.reshape(c, h)
        assert msg.is_dense == bool(hit.all())
        # as many returns as the sim's scan, at its ranges, with its labels
        assert np.count_nonzero(np.isfinite(cloud["x"])) == len(scan.points_sensor)
        np.testing.assert_array_equal(cloud["range"][hit], scan.ranges.reshape(c, h)[hit])
        assert np.all(np.isinf(cloud["range"][~hit])) and np.all(np.isnan(cloud["z"][~hit]))
        np.testing.assert_array_equal(cloud["label"][hit], scan.labels.reshape(c, h)[hit])
        assert np.all(cloud["label"][~hit] == SemanticClass.NONE)
        xyz = np.stack([cloud["x"], cloud["y"], cloud["z"]], axis=-1)[hit]
        np.testing.assert_allclose(xyz, scan.points_sensor, atol=1e-5)
        np.testing.assert_allclose(
            xyz, dirs[hit] * scan.ranges.reshape(c, h)[hit][:, None], atol=1e-5
        )
        assert np.all(cloud["ring"] == np.arange(c)[:, None])
        np.testing.assert_allclose(cloud["t"][0], np.arange(h) / h * base.control_dt, atol=1e-7)


def test_odometry_tf_and_commands_match_the_sim(recorded):
    base, sim, topics, _ = recorded
    for k, (_, _, odom) in enumerate(topics["/odom"]):
        p, q = odom.pose.pose.position, odom.pose.pose.orientation
        np.testing.assert_allclose([p.x, p.y, p.z], sim["pose"][k], atol=1e-12)
        np.testing.assert_allclose([q.w, q.x, q.y, q.z], sim["quat"][k], atol=1e-12)
        tw = odom.twist.twist
        got = [tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z]
        np.testing.assert_allclose(got, sim["twist"][k], atol=1e-12)
        t = topics["/tf"][k][2].transforms[0].transform.translation
        np.testing.assert_allclose([t.x, t.y, t.z], sim["pose"][k], atol=1e-12)
    robot = base.world.robot
    for (_, _, cmd), action in zip(topics["/cmd_vel"], sim["action"], strict=True):
        a = np.clip(action, -1, 1)
        assert cmd.linear.x == pytest.approx(a[0] * robot.max_speed)
        assert cmd.angular.z == pytest.approx(a[1] * robot.max_yaw_rate)
    goal = topics["/goal_pose"][0][2].pose.position
    assert (goal.x, goal.y) == pytest.approx(tuple(base.goal[:2]))


def test_maps_are_the_online_maps_row_major_in_y(recorded):
    base, sim, topics, _ = recorded
    grid = base.maps.grid
    nx, ny = grid.shape
    for topic, which in (("/map", 0), ("/costmap", 1)):
        for log, _, msg in topics[topic]:
            info = msg.info
            assert (info.width, info.height) == (nx, ny)
            assert info.resolution == pytest.approx(grid.resolution)
            assert (info.origin.position.x, info.origin.position.y) == tuple(grid.lower)
            data = np.asarray(msg.data, np.int8).reshape(ny, nx).T  # back to [nx, ny]
            np.testing.assert_array_equal(data, sim["maps"][log][which])
    last = np.asarray(topics["/map"][-1][2].data)
    assert (last == -1).any() and (last >= 0).any() and last.max() <= 100


def test_metadata_carries_the_beam_pattern_for_the_no_returns(recorded):
    base, _, _, meta = recorded
    lidar = meta["offroad.lidar"]
    pattern = base.world.lidar.pattern
    np.testing.assert_array_equal(json.loads(lidar["elevations_rad"]), pattern.elevations)
    np.testing.assert_array_equal(json.loads(lidar["azimuths_rad"]), pattern.azimuths)
    assert float(lidar["max_range_m"]) == pattern.max_range
    assert meta["offroad.episode"]["seed"] == "7"


def test_nav2_translation_table():
    got = nav2_occupancy_values(np.array([0, 1, 128, 252, 253, 254, 255], np.uint8))
    assert got.tolist() == [0, 1, 1 + 97 * 127 // 251, 98, 99, 100, -1]
    occ = occupancy_values(np.array([0.0, 0.5, 0.994, 1.0]), np.array([1, 1, 1, 0], bool))
    assert occ.tolist() == [0, 50, 99, -1]


def test_bad_map_rate_and_record_targets_are_one_line_errors(tmp_path, capsys):
    env = OffRoadNavEnv()
    for rate in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="map_rate_hz"):
            RecordRos2(env, tmp_path, map_rate_hz=rate)
    env.close()
    out = str(tmp_path / "o")
    assert cli.main(["run", "--episodes", "2", "--record", "x.mcap", "--out", out]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "--record x.mcap names one file, but 2 episodes run" in err
    assert cli.main(["demo", "--record", "x.bag", "--out", out]) == 2
    assert "must end in .mcap" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["demo", "--record-map-hz", "0", "--out", out])
    assert not list(tmp_path.glob("**/*.mcap"))


def test_scenario_run_records_name_driver_mcap(tmp_path, capsys):
    code = cli.main(
        ["scenario", "run", "open_meadow", "--out", str(tmp_path), "--record", "--driver", "astar"]
    )
    assert code == 0
    path = tmp_path / "open_meadow-astar.mcap"
    assert path.is_file() and f"wrote {path}" in capsys.readouterr().out
    topics, _ = read_back(path)
    assert len(topics["/points"]) == len(topics["/odom"]) >= 10
    assert not list(tmp_path.glob("*.part"))


def test_run_records_one_file_per_episode_named_by_seed(tmp_path):
    import yaml

    from offroad.envs.presets import SMALL_WORLD

    cfg = tmp_path / "world.yaml"
    cfg.write_text(yaml.safe_dump(SMALL_WORLD.model_dump(mode="json")))
    out = tmp_path / "out"
    argv = ["run", "--episodes", "2", "--seed", "3", "--config", str(cfg)]
    argv += ["--goal-distance", "4", "6", "--out", str(out), "--record", "--record-map-hz", "5"]
    assert cli.main(argv) == 0
    assert sorted(p.name for p in out.glob("*.mcap")) == ["3.mcap", "4.mcap"]
    for seed in (3, 4):
        topics, meta = read_back(out / f"{seed}.mcap")
        assert meta["offroad.episode"]["seed"] == str(seed)
        n = len(topics["/odom"])
        assert len(topics["/points"]) == n and len(topics["/cmd_vel"]) == n - 1
        assert len(topics["/map"]) == 1 + (n - 1) // 2  # 5 Hz at 0.1 s steps
