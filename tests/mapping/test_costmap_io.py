"""Nav2 costmap inflation, ROS map_server files, OccupancyGrid data and npz maps."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from offroad.mapping.costmap import (
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    Costmap2D,
    from_occupancy_grid_data,
    grade_cost,
    inflate,
    load_map_server,
    occupancy_to_grid_data,
    save_map_server,
    to_occupancy_grid_data,
)
from offroad.mapping.grid import GridSpec
from offroad.mapping.io import load_npz, save_npz

GRID = GridSpec((-2.0, -3.0), 0.05, (80, 120))


def test_inflation_follows_nav2_formula():
    base = np.zeros(GRID.shape, dtype=np.uint8)
    base[40, 60] = LETHAL_OBSTACLE
    out = inflate(base, GRID.resolution, 0.35, 0.55, 10.0)
    ii, jj = np.meshgrid(np.arange(80), np.arange(120), indexing="ij")
    d = np.hypot(ii - 40, jj - 60) * GRID.resolution
    assert out[40, 60] == LETHAL_OBSTACLE
    assert np.all(out[(d > 0) & (d <= 0.35)] == INSCRIBED_INFLATED_OBSTACLE)
    ring = (d > 0.35) & (d <= 0.55)
    expected = np.floor(252 * np.exp(-10.0 * (d[ring] - 0.35)))
    np.testing.assert_array_equal(out[ring], expected)
    assert np.all(out[d > 0.55] == 0)
    assert out[ring].max() <= 252 and out[ring].min() >= math.floor(252 * math.exp(-2.0))


def test_unknown_only_takes_inscribed_or_more():
    base = np.full((20, 20), NO_INFORMATION, dtype=np.uint8)
    base[:, :10] = 0
    base[10, 9] = LETHAL_OBSTACLE
    out = inflate(base, 0.05, 0.1, 0.5, 3.0)
    assert out[10, 10] == INSCRIBED_INFLATED_OBSTACLE  # unknown within inscribed radius
    assert out[10, 15] == NO_INFORMATION  # unknown in the graded ring stays unknown
    assert 0 < out[10, 2] < INSCRIBED_INFLATED_OBSTACLE


def test_grade_cost():
    cost = np.array([0.0, 0.5, 1.0, 0.2, np.nan])
    out = grade_cost(cost, np.array([0, 0, 0, 1, 0], bool), np.array([0, 0, 0, 0, 1], bool))
    np.testing.assert_array_equal(out, [0, 126, 252, 254, 255])


@given(
    st.lists(
        st.tuples(
            st.integers(0, 79), st.integers(0, 119), st.floats(0, 1), st.booleans(), st.booleans()
        ),
        min_size=1,
        max_size=40,
    ),
    st.integers(1, 4),
)
@settings(max_examples=25, deadline=None)
def test_incremental_costmap_equals_full_inflation(changes, n_batches):
    cm = Costmap2D(GRID, 0.15, 0.4, 5.0)
    cost = np.ones(GRID.shape, np.float32)
    lethal = np.zeros(GRID.shape, bool)
    unknown = np.ones(GRID.shape, bool)
    for batch in np.array_split(np.arange(len(changes)), n_batches):
        flat = []
        for k in batch:
            i, j, c, le, un = changes[k]
            cost[i, j], lethal[i, j], unknown[i, j] = c, le, un and not le
            flat.append(i * GRID.shape[1] + j)
        cm.update(np.array(flat), cost, lethal, unknown)
    full = inflate(grade_cost(cost, lethal, unknown), GRID.resolution, 0.15, 0.4, 5.0)
    np.testing.assert_array_equal(cm.costmap, full)


def test_map_server_round_trip_and_orientation(tmp_path):
    rng = np.random.default_rng(0)
    state = rng.integers(-1, 2, GRID.shape).astype(np.int8)
    state[0, 0] = 1  # origin cell
    state[-1, -1] = 0
    path = tmp_path / "map.yaml"
    save_map_server(path, state, GRID, yaw=0.25)
    meta = yaml.safe_load(path.read_text())
    assert meta["image"] == "map.pgm" and meta["mode"] == "trinary"
    assert meta["origin"] == [-2.0, -3.0, 0.25] and meta["resolution"] == 0.05
    assert meta["occupied_thresh"] == 0.65 and meta["free_thresh"] == 0.196
    assert meta["negate"] == 0
    raw = (tmp_path / "map.pgm").read_bytes()
    header = b"P5\n80 120\n255\n"  # width = nx, height = ny
    assert raw.startswith(header)
    pix = np.frombuffer(raw[len(header) :], np.uint8).reshape(120, 80)
    assert pix[-1, 0] == 0  # origin cell is the bottom-left pixel, occupied = 0
    assert pix[0, -1] == 254  # far corner, free = 254
    assert set(np.unique(pix)) <= {0, 205, 254}
    back, grid, yaw = load_map_server(path)
    np.testing.assert_array_equal(back, state)
    assert grid == GRID and yaw == 0.25
    assert not list(tmp_path.glob("*.tmp"))


def test_map_server_corrupt_files(tmp_path):
    state = np.zeros(GRID.shape, np.int8)
    path = tmp_path / "m.yaml"
    save_map_server(path, state, GRID)
    pgm = tmp_path / "m.pgm"
    data = pgm.read_bytes()
    pgm.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"m\.pgm.*truncated"):
        load_map_server(path)
    pgm.write_bytes(b"P2\n1 1\n255\n0")
    with pytest.raises(ValueError, match="P5"):
        load_map_server(path)
    save_map_server(path, state, GRID)
    meta = yaml.safe_load(path.read_text())
    del meta["resolution"]
    path.write_text(yaml.safe_dump(meta))
    with pytest.raises(ValueError, match=r"m\.yaml.*resolution"):
        load_map_server(path)
    meta["resolution"] = 0.05
    meta["origin"] = [1.0, 2.0]
    path.write_text(yaml.safe_dump(meta))
    with pytest.raises(ValueError, match="origin"):
        load_map_server(path)
    path.write_text("::: not yaml [")
    with pytest.raises(ValueError, match=r"m\.yaml"):
        load_map_server(path)


def test_occupancy_grid_data_layout():
    cm = np.zeros((4, 3), np.uint8)  # nx = 4, ny = 3
    cm[1, 0] = 254
    cm[3, 2] = 255
    cm[0, 1] = 126
    cm[2, 2] = 253
    data = to_occupancy_grid_data(cm)
    assert data.dtype == np.int8 and data.shape == (12,)
    assert data[0 * 4 + 1] == 100  # data[iy * width + ix]
    assert data[2 * 4 + 3] == -1
    assert data[1 * 4 + 0] == round(126 * 99 / 252)
    assert data[2 * 4 + 2] == 100
    assert data.min() >= -1 and data.max() <= 100
    np.testing.assert_array_equal(from_occupancy_grid_data(data, 4, 3).shape, (4, 3))
    back = from_occupancy_grid_data(data, 4, 3)
    assert back[1, 0] == 100 and back[3, 2] == -1


def test_occupancy_grid_from_probability():
    p = np.array([[0.12, 0.5, 0.97], [0.3, 0.7, 0.0]])  # nx = 2, ny = 3
    known = np.array([[True, False, True], [True, True, True]])
    data = occupancy_to_grid_data(p, known)
    np.testing.assert_array_equal(data, [12, 30, -1, 70, 97, 0])
    assert data.dtype == np.int8


def test_npz_round_trip_and_errors(tmp_path):
    path = tmp_path / "map.npz"
    layers = {
        "mean": np.arange(GRID.size, dtype=np.float32).reshape(GRID.shape),
        "state": np.zeros(GRID.shape, np.int8),
    }
    save_npz(path, GRID, layers)
    grid, back = load_npz(path, expected_grid=GRID)
    assert grid == GRID
    for k, v in layers.items():
        np.testing.assert_array_equal(back[k], v)
        assert back[k].dtype == v.dtype
    other = GridSpec((0.0, 0.0), 0.05, GRID.shape)
    with pytest.raises(ValueError, match=r"map\.npz.*grid"):
        load_npz(path, expected_grid=other)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    with pytest.raises(ValueError, match=r"map\.npz.*(corrupt|truncated)"):
        load_npz(path)
    np.savez(path, mean=np.zeros(3))
    with pytest.raises(ValueError, match="meta"):
        load_npz(path)
    with pytest.raises(ValueError, match="shape"):
        save_npz(path, GRID, {"bad": np.zeros((3, 3))})
    assert not list(tmp_path.glob("*.tmp"))


# ---------------------------------------------------------------------- untrusted map files
def _map_yaml(tmp_path, **fields):
    meta = {
        "image": "m.pgm",
        "resolution": 0.5,
        "origin": [0.0, 0.0, 0.0],
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        **fields,
    }
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(meta))
    return path


def test_pgm_maxval_is_honoured(tmp_path):
    # maxval 100: 100 is white (free), 0 black (occupied), 50 grey (unknown)
    (tmp_path / "m.pgm").write_bytes(b"P5\n3 1\n100\n" + bytes([100, 0, 50]))
    state, grid, _ = load_map_server(_map_yaml(tmp_path))
    assert state[:, 0].tolist() == [0, 1, -1] and grid.shape == (3, 1)
    # 16-bit PGMs: two big-endian bytes per pixel
    (tmp_path / "m.pgm").write_bytes(b"P5\n2 1\n1000\n" + (1000).to_bytes(2, "big") + bytes(2))
    state, _, _ = load_map_server(_map_yaml(tmp_path))
    assert state[:, 0].tolist() == [0, 1]


def test_saving_to_a_pgm_name_never_overwrites_the_image(tmp_path):
    state = np.zeros(GRID.shape, np.int8)
    with pytest.raises(ValueError, match=r"\.yaml or \.yml"):
        save_map_server(tmp_path / "x.pgm", state, GRID)
    assert not (tmp_path / "x.pgm").exists()


@pytest.mark.parametrize(
    ("fields", "field"),
    [
        ({"free_thresh": 0.7}, "free_thresh"),
        ({"occupied_thresh": 1.5}, "occupied_thresh"),
        ({"free_thresh": float("nan")}, "free_thresh"),
        ({"occupied_thresh": "high"}, "occupied_thresh"),
        ({"origin": [0.0, float("inf"), 0.0]}, r"origin\[1\]"),
        ({"origin": [0.0, 1.0]}, "origin"),
        ({"origin": "here"}, "origin"),
        ({"resolution": -1}, "resolution"),
        ({"resolution": 1e400}, "resolution"),
        ({"negate": 2}, "negate"),
        ({"image": 5}, "image"),
        ({"image": ["a"]}, "image"),
        ({"mode": "fancy"}, "mode"),
    ],
)
def test_map_yaml_fields_are_validated(tmp_path, fields, field):
    (tmp_path / "m.pgm").write_bytes(b"P5\n1 1\n255\n\xff")
    with pytest.raises(ValueError, match=rf"m\.yaml: {field}: "):
        load_map_server(_map_yaml(tmp_path, **fields))


def test_foreign_images_are_refused_without_quoting_them(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("root:x:0:0:root:/root:/bin/bash\n")
    with pytest.raises(ValueError) as info:
        load_map_server(_map_yaml(tmp_path, image="secret.txt"))
    assert "root:x" not in str(info.value) and "P5" in str(info.value)
    fifo = tmp_path / "fifo.pgm"
    os.mkfifo(fifo)  # reading it would block forever
    with pytest.raises(ValueError, match="not a regular file"):
        load_map_server(_map_yaml(tmp_path, image="fifo.pgm"))
    with pytest.raises(ValueError, match="not a regular file"):
        load_map_server(_map_yaml(tmp_path, image="."))
    # a header that declares far more pixels than the file holds is not read
    (tmp_path / "huge.pgm").write_bytes(b"P5\n8000 8000\n255\n" + bytes(10))
    with pytest.raises(ValueError, match="truncated"):
        load_map_server(_map_yaml(tmp_path, image="huge.pgm"))
    (tmp_path / "wide.pgm").write_bytes(b"P5\n99999999 99999999\n255\n")
    with pytest.raises(ValueError, match="at most"):
        load_map_server(_map_yaml(tmp_path, image="wide.pgm"))


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    header=st.binary(max_size=40),
    body=st.binary(max_size=64),
    meta=st.dictionaries(
        st.sampled_from(
            ["image", "resolution", "origin", "occupied_thresh", "free_thresh", "negate", "mode"]
        ),
        st.one_of(
            st.none(),
            st.booleans(),
            st.integers(),
            st.floats(),
            st.text(max_size=8),
            st.lists(st.floats(), max_size=4),
        ),
    ),
)
def test_fuzzed_map_files_only_raise_value_errors(tmp_path, header, body, meta):
    (tmp_path / "m.pgm").write_bytes(header + body)
    path = _map_yaml(tmp_path, **meta)
    try:
        load_map_server(path)
    except ValueError as exc:
        assert str(tmp_path) in str(exc)
