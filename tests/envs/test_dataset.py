"""``offroad dataset``: generation, the files, resuming, crashes and the loader."""

from __future__ import annotations

import filecmp
import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

from offroad.envs.cli import main
from offroad.envs.dataset import OccupancyDataset
from offroad.envs.dataset_config import DatasetConfig
from offroad.envs.dataset_frame import Frame
from offroad.envs.dataset_gen import generate_dataset
from offroad.envs.dataset_io import SequenceWriter
from offroad.mapping.config_base import load_yaml
from offroad.mapping.semantic import ORAD_SHAPE

#: Three two-frame sequences in 40 m worlds with a 16 x 180 LiDAR: seconds, not minutes.
TINY = {
    "frames_per_sequence": 2,
    "goal_distance": [8.0, 12.0],
    "splits": {"train": 0.34, "val": 0.33, "test": 0.33},
    "world": {
        "terrain": {"size": 40.0},
        "objects": {"rocks": {"count": 10}, "bushes": {"count": 5}, "trees": {"count": 2}},
    },
    "randomise": {
        "terrain": {
            "random_ramps": [0, 0],
            "random_ditches": [0, 0],
            "random_steps": [0, 1],
            "random_rough": [0, 1],
            "random_mud": [1, 2],
            "random_water": [0, 1],
        },
        "objects": {"rocks": [10, 20], "bushes": [5, 10], "trees": [2, 4]},
        "lidar": {"columns": 180},
    },
}


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds")
    cfg = root / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    out = root / "data"
    code = main(["dataset", "--frames", "5", "--out", str(out), "--config", str(cfg),
                 "--backend", "serial"])  # fmt: skip
    assert code == 0
    return out, cfg


def test_the_dataset_has_its_files_splits_and_card(tiny_dataset):
    out, _ = tiny_dataset
    splits = json.loads((out / "splits.json").read_text())
    names = sorted(s for v in splits.values() for s in v)
    assert names == ["000000", "000001", "000002"]  # 5 frames: 3 sequences of 2
    assert all(len(v) == 1 for v in splits.values())  # one world per split, none shared
    for split, seqs in splits.items():
        for s in seqs:
            meta = json.loads((out / "sequences" / s / "sequence.json").read_text())
            assert meta["split"] == split and meta["frames"] == 2
    card = (out / "README.md").read_text()
    assert "| frames | 6 |" in card and "CC BY 4.0" in card and "| 72 | terrain |" in card
    assert not list((out / "sequences").glob(".*"))  # no partial folder left


def test_frames_are_consistent(tiny_dataset):
    out, _ = tiny_dataset
    data = OccupancyDataset(out)
    assert len(data) == 6
    for i in range(len(data)):
        s = data[i]
        m = len(s["points"])
        assert m > 100 and s["semantic"].shape == s["ring"].shape == s["time"].shape == (m,)
        assert np.all((s["points"][:, 3] >= 0) & (s["points"][:, 3] <= 1))
        assert s["ring"].max() < 16 and s["column"].max() < 180
        r = s["pose"][:3, :3]
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-6)
        gt = {tuple(v) for v in s["gt_voxels"].tolist()}
        visible = {tuple(v) for v in s["gt_visible_voxels"].tolist()}
        assert visible and visible <= gt and len(visible) < len(gt)
        assert np.all(s["gt_voxels"][:, :3] < ORAD_SHAPE)
        assert s["map_bev_occupancy"].shape == (100, 100)
        # instances only on objects: terrain (1), mud (6), water (7) have none
        surface = np.isin(s["semantic"], [1, 6, 7])
        assert np.all(s["instance"][surface] == 0) and np.all(s["instance"][~surface] > 0)
    # the file itself, read back exactly
    raw = np.fromfile(out / "sequences" / "000000" / "velodyne" / "000001.bin", "<f4")
    assert np.array_equal(raw.reshape(-1, 4), data[1]["points"])


def test_the_bev_png_shows_each_column_s_highest_voxel(tiny_dataset):
    """``bev/NNNNNN.png``: per ORAD column the class colour of its highest ground-truth
    voxel (forward up, the robot's right to the right, 2 pixels a column); its palette
    index is the class id."""
    import imageio.v3 as iio
    from PIL import Image

    from offroad.sim.semantics import color_lut

    out, _ = tiny_dataset
    data = OccupancyDataset(out)
    for i in (0, 3):
        s = data[i]
        top = np.zeros(ORAD_SHAPE[:2], np.uint8)
        v = s["gt_voxels"].astype(np.int64)
        for ix, iy, _iz, label in v[np.argsort(v[:, 2], kind="stable")]:
            top[ix, iy] = label  # the highest written last
        np.testing.assert_array_equal(s["gt_bev_label"], top)
        seq, frame = divmod(i, 2)
        path = out / "sequences" / f"{seq:06d}" / "bev" / f"{frame:06d}.png"
        want = color_lut()[top.T[::-1]].repeat(2, axis=0).repeat(2, axis=1)
        np.testing.assert_array_equal(iio.imread(path), want)
        index = np.asarray(Image.open(path))
        np.testing.assert_array_equal(index[::2, ::2], top.T[::-1])


def test_a_frame_is_read_back_exactly(tmp_path):
    rng = np.random.default_rng(0)
    m = 50
    vox = rng.integers(0, 16, (30, 4)).astype(np.uint8)
    vox[:, 3] = rng.integers(0, 8, 30)
    frame = Frame(
        points=rng.normal(size=(m, 4)).astype(np.float32),
        labels=(rng.integers(0, 8, m) | (rng.integers(0, 9, m) << 16)).astype(np.uint32),
        ring=rng.integers(0, 16, m).astype(np.uint16),
        column=rng.integers(0, 1800, m).astype(np.uint16),
        time=rng.uniform(0, 0.1, m).astype(np.float32),
        sensor_pose=(np.array([1.0, 2.0, 3.0]), np.array([np.cos(0.2), 0, 0, np.sin(0.2)])),
        base_pose=(np.zeros(3), np.array([1.0, 0, 0, 0])),
        orad_pose=(1.0, 2.0, 2.5, 0.4),
        gt_voxels=vox,
        gt_visible_voxels=vox[:10],
        gt_bev_label=rng.integers(0, 8, (100, 100)).astype(np.uint8),
        map_voxels=vox[5:],
        map_bev_occupancy=rng.integers(0, 256, (100, 100)).astype(np.uint8),
        map_bev_cost=rng.integers(0, 256, (100, 100)).astype(np.uint8),
        map_bev_elevation=rng.normal(size=(100, 100)).astype(np.float32),
    )
    w = SequenceWriter(tmp_path, 0)
    w.add(frame, 0.1, 0)
    w.publish({"split": "train"})
    (tmp_path / "splits.json").write_text(json.dumps({"train": ["000000"]}))
    s = OccupancyDataset(tmp_path)[0]
    assert np.array_equal(s["points"], frame.points)
    assert np.array_equal(s["semantic"], frame.labels & 0xFFFF)
    assert np.array_equal(s["instance"], frame.labels >> 16)
    for k in ("ring", "column", "time", "map_bev_occupancy", "map_bev_cost"):
        assert np.array_equal(s[k], getattr(frame, k)), k
    assert np.array_equal(s["map_bev_elevation"], frame.map_bev_elevation)
    for k in ("gt_voxels", "gt_visible_voxels", "map_voxels"):
        assert np.array_equal(s[k], getattr(frame, k).astype(np.int64)), k
    # the file holds the voxel rows column-major, numpy's same [N, 4] uint8 array
    with np.load(tmp_path / "sequences" / "000000" / "maps" / "000000.npz") as z:
        assert z["gt_voxels"].flags.f_contiguous and z["gt_voxels"].dtype == np.uint8
        assert np.array_equal(z["gt_voxels"], vox) and z["gt_voxels"].shape == (30, 4)
    assert np.allclose(s["pose"][:3, 3], [1, 2, 3])
    yaw = np.arctan2(s["pose"][1, 0], s["pose"][0, 0])
    assert yaw == pytest.approx(0.4)
    # another label space
    kitti = OccupancyDataset(tmp_path, label_space="semantickitti")[0]
    assert set(np.unique(kitti["semantic"])) <= {0, 20, 49, 70, 71, 72, 99}


def test_a_rerun_skips_finished_sequences_and_regenerates_a_lost_one_identically(
    tiny_dataset, tmp_path
):
    out, cfg = tiny_dataset
    copy = tmp_path / "data"
    shutil.copytree(out, copy)
    kept = copy / "sequences" / "000002"
    before = kept.stat().st_mtime_ns
    shutil.rmtree(copy / "sequences" / "000001")
    said = []
    result = generate_dataset(
        copy, 5, load_yaml(DatasetConfig, cfg), backend="serial", say=said.append
    )
    assert result["frames"] == 6 and result["failed"] == 0
    assert kept.stat().st_mtime_ns == before  # not written again
    a, b = out / "sequences" / "000001", copy / "sequences" / "000001"
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    for f in files:  # the same seed: the same bytes
        assert filecmp.cmp(a / f, b / f, shallow=False), f
    # another configuration in the same folder is refused
    with pytest.raises(ValueError, match="another configuration"):
        generate_dataset(copy, 5, DatasetConfig(), backend="serial")


def test_a_crash_mid_sequence_leaves_no_frame_under_a_final_name(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(Path(__file__).parent))  # py:sweep_drivers:...
    cfg = DatasetConfig.model_validate({**TINY, "drivers": {"py:sweep_drivers:crashing": 1.0},
                                        "frames_per_sequence": 5})  # fmt: skip
    said = []
    result = generate_dataset(tmp_path, 5, cfg, backend="serial", say=said.append)
    assert result["failed"] == 1 and result["frames"] == 0
    assert "crashed mid-sequence" in said[-1]
    seqs = tmp_path / "sequences"
    assert not any(seqs.iterdir())  # neither the final folder nor a partial one
    assert json.loads((tmp_path / "splits.json").read_text()) == {
        "test": [],
        "train": [],
        "val": [],
    }


def test_the_loader_rejects_bad_files_with_one_line(tiny_dataset, tmp_path):
    out, _ = tiny_dataset
    copy = tmp_path / "data"
    shutil.copytree(out, copy)
    seq = copy / "sequences" / "000000"
    data = OccupancyDataset(copy)
    (seq / "velodyne" / "000000.bin").write_bytes(b"\0" * 20)
    with pytest.raises(ValueError, match=r"000000\.bin: 20 bytes"):
        data[0]
    (seq / "labels" / "000001.label").write_bytes(b"\0" * 8)
    with pytest.raises(ValueError, match="2 labels for"):
        data[1]
    bad = copy / "sequences" / "000001" / "maps" / "000000.npz"
    np.savez(bad, gt_voxels=np.array([[200, 0, 0, 1]], np.uint8))
    with pytest.raises(ValueError, match="outside"):
        data[2]
    np.savez(bad, gt_voxels=np.array([object()], dtype=object))
    with pytest.raises(ValueError, match="not a readable .npz"):
        data[2]
    (copy / "splits.json").write_text('{"train": ["../../etc"]}')
    with pytest.raises(ValueError, match="bad sequence name"):
        OccupancyDataset(copy)
    with pytest.raises(ValueError, match="split 'dev'"):
        OccupancyDataset(out, split="dev")


def test_torch_dataset_gives_tensors(tiny_dataset):
    out, _ = tiny_dataset
    code = textwrap.dedent(
        f"""
        import numpy as np, torch
        from offroad.envs.dataset import OccupancyDataset, torch_dataset
        t = torch_dataset({str(out)!r}, split="train")
        n = OccupancyDataset({str(out)!r}, split="train")
        assert isinstance(t, torch.utils.data.Dataset) and len(t) == len(n) == 2
        a, b = t[1], n[1]
        assert torch.equal(a["points"], torch.from_numpy(b["points"]))
        assert a["semantic"].dtype == torch.int64
        assert torch.equal(a["gt_voxels"], torch.from_numpy(b["gt_voxels"]))
        print("ok")
        """
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0 and "ok" in run.stdout, run.stderr[-2000:]
    # the loader itself imports no torch
    check = "import sys, offroad.envs.dataset; print('torch' in sys.modules)"
    run = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True)
    assert run.stdout.strip() == "False", run.stderr[-2000:]


@pytest.mark.parametrize(
    "text, message",
    [
        ("randomise: {objects: {rocks: [9, 3]}}", "rocks must be \\[min, max\\]"),
        ("splits: {train: 0.5, val: 0.1}", "splits must sum to 1"),
        ("frames_per_sequence: 0", "frames_per_sequence"),
        ("drivers: {}", "drivers"),
        ("world: {terrain: {size: -4}}", "terrain.size"),
        ("colour: red", "colour"),
    ],
)
def test_config_errors_name_the_field(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as err:
        load_yaml(DatasetConfig, path)
    assert "\n" not in str(err.value)


def test_the_default_file_is_the_default_config():
    from offroad.envs.dataset_config import DatasetConfig as C

    path = Path(__file__).resolve().parents[2] / "assets" / "dataset" / "default.yaml"
    assert load_yaml(C, path) == C()


def test_splits_are_stable_and_balanced():
    cfg = DatasetConfig()
    first = [cfg.split_of(i) for i in range(100)]
    assert first[:10] == [cfg.split_of(i) for i in range(10)]  # adding never moves one
    counts = {s: first.count(s) for s in ("train", "val", "test")}
    assert abs(counts["train"] - 80) <= 2 and abs(counts["val"] - 10) <= 2


def test_the_label_table_in_the_docstring_is_the_table():
    from offroad.envs import label_map

    assert label_map.markdown() in label_map.__doc__


def test_intensity_is_the_reflectivity_times_the_incidence_on_terrain():
    from offroad.envs.dataset_frame import REFLECTIVITY, remission
    from offroad.envs.presets import SMALL_WORLD
    from offroad.sim.world import World

    world = World(SMALL_WORLD)
    scan = world.scan()
    got = remission(scan.point_labels, scan.points_world, scan.origin_world, world.terrain)
    want = np.array([REFLECTIVITY[int(c)] for c in scan.point_labels], np.float64)
    ground = np.isin(scan.point_labels, [1, 6, 7])
    p = scan.points_world[ground].astype(np.float64)
    d = p - scan.origin_world
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    n = world.terrain.normal_at(p[:, 0], p[:, 1])
    want[ground] *= np.abs(np.einsum("ij,ij->i", d, n))
    assert ground.any() and (~ground).any()
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-7)


def test_a_dataset_with_motion_distortion_keeps_raw_and_deskewed_points(tmp_path):
    cfg = DatasetConfig.model_validate(
        {**TINY, "randomise": {**TINY["randomise"], "lidar": {"columns": 180,
                                                             "motion_distortion": True}}}
    )  # fmt: skip
    result = generate_dataset(tmp_path, 2, cfg, backend="serial", say=lambda s: None)
    assert result["frames"] == 2  # one sequence of two
    data = OccupancyDataset(tmp_path, maps=False)
    s = data[1]  # the second frame: the robot is moving
    raw, fixed = s["points"][:, :3], s["points_undistorted"]
    assert raw.shape == fixed.shape
    shift = np.linalg.norm(raw - fixed, axis=1)
    assert shift.max() > 1e-3  # the sweep moved
    # within what the robot's limits allow over one sweep: 2 rad/s and 1 m/s for 0.1 s
    assert np.all(shift <= 0.2 * np.linalg.norm(raw, axis=1) + 0.1 + 1e-3)
