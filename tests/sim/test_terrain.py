import math
import re

import mujoco
import numpy as np
import pytest

from offroad.sim.config import (
    DitchConfig,
    HillsConfig,
    RampConfig,
    StepConfig,
    TerrainConfig,
    WorldConfig,
)
from offroad.sim.presets import NO_RANDOM_FEATURES
from offroad.sim.terrain import Terrain


def _terrain(**kw) -> Terrain:
    return Terrain.from_config(TerrainConfig(**kw), np.random.default_rng(0))


def test_height_at_matches_mujoco_surface_exactly():
    terrain = _terrain(size=20.0, hills=HillsConfig(amplitude=2.0, wavelength=5.0))
    spec = mujoco.MjSpec()
    terrain.add_to_spec(spec)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    # MuJoCo keeps the normalised [0, 1] data; the terrain handles scale and offset.
    assert model.hfield_data.min() == 0.0 and model.hfield_data.max() == 1.0
    rng = np.random.default_rng(3)
    xy = rng.uniform(-9.9, 9.9, (400, 2))
    bilinear_gap = []
    for x, y in xy:
        d = mujoco.mj_ray(
            model,
            data,
            np.array([x, y, 50.0]),
            np.array([0, 0, -1.0]),
            None,
            1,
            -1,
            np.zeros(1, np.int32),
        )
        z_mujoco = 50.0 - d
        assert terrain.height_at(x, y) == pytest.approx(z_mujoco, abs=1e-6)
        # Bilinear interpolation is a different surface: it must not be what we return.
        i, j, fu, fv = terrain._cell_coords(x, y)
        h = terrain.heights
        bil = (
            h[i, j] * (1 - fu) * (1 - fv)
            + h[i + 1, j] * fu * (1 - fv)
            + h[i, j + 1] * (1 - fu) * fv
            + h[i + 1, j + 1] * fu * fv
        )
        bilinear_gap.append(abs(bil - z_mujoco))
    assert max(bilinear_gap) > 1e-3


def test_heights_have_grid_geometry_and_vectorised_query():
    terrain = _terrain(size=10.0, resolution=0.5)
    assert terrain.shape == (21, 21)
    grid = terrain.sample_grid
    centers = grid.index_to_world(np.array([[0, 0], [20, 20]]))
    np.testing.assert_allclose(centers, [[-5.0, -5.0], [5.0, 5.0]])
    xs = np.array([-5.0, 0.0, 5.0])
    np.testing.assert_allclose(terrain.height_at(xs, xs), terrain.heights[[0, 10, 20], [0, 10, 20]])


def test_same_seed_same_terrain_and_different_seed_differs():
    a = Terrain.from_config(TerrainConfig(), np.random.default_rng(5))
    b = Terrain.from_config(TerrainConfig(), np.random.default_rng(5))
    c = Terrain.from_config(TerrainConfig(), np.random.default_rng(6))
    assert np.array_equal(a.heights, b.heights)
    assert np.array_equal(a.surface_labels, b.surface_labels)
    assert not np.array_equal(a.heights, c.heights)


def test_ramp_has_its_grade():
    ramp = RampConfig(
        center=(0.0, 0.0), yaw=0.0, length=8.0, width=6.0, grade_deg=20.0, top_length=4.0
    )
    terrain = _terrain(
        size=40.0, hills=HillsConfig(amplitude=0.0), ramps=[ramp], **NO_RANDOM_FEATURES
    )
    # Ascent runs from x = -10 to -2 along the centre line.
    x = np.linspace(-9.0, -3.0, 25)
    z = terrain.height_at(x, np.zeros_like(x))
    slope = np.degrees(np.arctan(np.polyfit(x, z, 1)[0]))
    assert slope == pytest.approx(20.0, abs=0.2)
    assert terrain.height_at(0.0, 0.0) == pytest.approx(
        8.0 * math.tan(math.radians(20.0)), abs=0.01
    )


def test_ditch_and_step_have_their_depth_and_height():
    ditch = DitchConfig(start=(-5.0, 5.0), end=(5.0, 5.0), width=2.0, depth=0.6)
    step = StepConfig(center=(0.0, -6.0), length=4.0, width=4.0, height=0.25)
    terrain = _terrain(
        size=30.0,
        hills=HillsConfig(amplitude=0.0),
        ditches=[ditch],
        steps=[step],
        **NO_RANDOM_FEATURES,
    )
    assert terrain.height_at(0.0, 5.0) == pytest.approx(-0.6, abs=1e-3)
    assert terrain.height_at(0.0, -6.0) - terrain.height_at(0.0, -10.0) == pytest.approx(
        0.25, abs=1e-3
    )


def test_pads_are_flat():
    terrain = Terrain.from_config(
        TerrainConfig(hills=HillsConfig(amplitude=3.0)),
        np.random.default_rng(1),
        keep_clear=[(10.0, -5.0)],
    )
    ang = np.linspace(0, 2 * np.pi, 32)
    z = terrain.height_at(10.0 + 2.5 * np.cos(ang), -5.0 + 2.5 * np.sin(ang))
    assert np.ptp(z) < 1e-6


@pytest.mark.parametrize(
    ("section", "value", "field"),
    [
        ({"terrain": {"size": -10.0}}, -10.0, "terrain.size"),
        ({"terrain": {"resolution": 0.0}}, 0.0, "terrain.resolution"),
        ({"terrain": {"size": 10.0, "resolution": 0.3}}, 0.3, "terrain.resolution"),
        ({"terrain": {"ramps": [{"center": [0, 0], "grade_deg": 75.0}]}}, 75.0, "grade_deg"),
        (
            {"terrain": {"ramps": [{"center": [0, 0], "grade_deg": 59.0, "length": 30.0}]}},
            59.0,
            "grade_deg",
        ),
        ({"lidar": {"preset": "vlp99"}}, "vlp99", "lidar.preset"),
        ({"terrain": {"bogus": 1}}, 1, "terrain.bogus"),
        ({"mission": {"goal": [80.0, 0.0]}}, 80.0, "mission.goal"),
    ],
)
def test_bad_config_names_field_and_value(tmp_path, section, value, field):
    import yaml

    path = tmp_path / "world.yaml"
    path.write_text(yaml.safe_dump(section))
    with pytest.raises(ValueError) as info:
        WorldConfig.from_yaml(path)
    msg = str(info.value)
    assert str(path) in msg
    assert field in msg
    assert str(value) in msg


def _height_by_formula(t, x, y):
    """MuJoCo's triangulation of the heightfield, vectorised with numpy: the float
    operations ``surface_height_at`` documents, in their order."""
    nx, ny = t.shape
    u = np.clip((np.asarray(x, float) - t.origin[0]) / t.resolution, 0.0, nx - 1.0)
    v = np.clip((np.asarray(y, float) - t.origin[1]) / t.resolution, 0.0, ny - 1.0)
    i = np.minimum(np.floor(u).astype(np.int64), nx - 2)
    j = np.minimum(np.floor(v).astype(np.int64), ny - 2)
    fu, fv = u - i, v - j
    h = t.heights
    h00, h10, h01, h11 = h[i, j], h[i + 1, j], h[i, j + 1], h[i + 1, j + 1]
    lower = h00 + fu * (h10 - h00) + fv * (h11 - h10)
    upper = h00 + fv * (h01 - h00) + fu * (h11 - h01)
    return np.where(fu >= fv, lower, upper)


def test_compiled_height_and_label_lookups_equal_the_terrain_methods():
    """``height_at`` (compiled) is the triangulation's formula bit for bit, inside the
    field, on its sample lines and clamped outside it, for scalars, arrays and
    broadcast pairs; ``nearest_label_at`` (used inside compiled kernels such as the
    ground-truth voxeliser) gives ``label_at``'s labels."""
    from offroad.sim.config import WorldConfig
    from offroad.sim.terrain import Terrain, nearest_label_at

    t = Terrain.from_config(WorldConfig(seed=4).terrain, np.random.default_rng(4))
    rng = np.random.default_rng(0)
    x = rng.uniform(-60, 60, 5000)
    y = rng.uniform(-60, 60, 5000)
    x[:50] = np.round(x[:50] / t.resolution) * t.resolution  # on sample lines
    assert np.array_equal(t.height_at(x, y), _height_by_formula(t, x, y))
    grid = t.height_at(x[:60].reshape(6, 10), y[:60].reshape(6, 10))
    assert grid.shape == (6, 10) and np.array_equal(grid.ravel(), _height_by_formula(t, x, y)[:60])
    assert np.array_equal(t.height_at(1.5, y[:7]), _height_by_formula(t, np.full(7, 1.5), y[:7]))
    z = t.height_at(float(x[0]), float(y[0]))
    assert isinstance(z, float) and z == _height_by_formula(t, x[0], y[0])
    for bad in (np.nan, np.inf, -np.inf, 1e308):
        with pytest.raises(
            ValueError,
            match=rf"^height_at: x and y must be finite, got \(0\.0, {re.escape(str(bad))}\)$",
        ):
            t.height_at(np.array([0.0, 0.0]), np.array([0.0, bad]))
        with pytest.raises(
            ValueError,
            match=rf"^normal_at: x and y must be finite, got \({re.escape(str(bad))}, 0\.0\)$",
        ):
            t.normal_at(np.array([0.0, bad]), 0.0)
    labels = np.array(
        [
            nearest_label_at(a, b, *t.origin, t.resolution, t.surface_labels)
            for a, b in zip(x, y, strict=True)
        ]
    )
    assert np.array_equal(labels, t.label_at(x, y))
