import numpy as np
import pytest

from offroad.envs.observations import CropLayers, EgoGridObservation, crop_codes
from offroad.mapping.grid import GridSpec


class _Layers:
    """A map source over fixed layers (``static`` chooses the crop's path)."""

    def __init__(self, grid, layers, static):
        self.grid, self._layers, self.static = grid, layers, static

    def observation_layers(self, pose2d=None, half_size=None):
        return self._layers


def _random_layers(rng, shape):
    n = shape
    return CropLayers(
        logodds=rng.uniform(-4, 4, n).astype(np.float32),
        occupancy_known=rng.random(n) < 0.6,
        elevation_known=rng.random(n) < 0.3,
        cost=np.where(rng.random(n) < 0.05, np.nan, rng.uniform(-0.2, 1.2, n)).astype(np.float32),
        lethal=rng.random(n) < 0.1,
        cost_unknown=rng.random(n) < 0.1,
        elevation=rng.normal(0.0, 2.0, n),
        elevation_valid=rng.random(n) < 0.7,
    )


def test_static_layers_encoded_once_give_the_same_crop_as_sampling_them():
    rng = np.random.default_rng(3)
    grid = GridSpec.from_extent((-12.0, -9.0), (12.0, 9.0), 0.2)
    obs = EgoGridObservation()
    for _ in range(40):
        layers = _random_layers(rng, grid.shape)
        # poses inside, at the edge of and off the grid, every heading
        pose = np.array([rng.uniform(-16, 16), rng.uniform(-12, 12), rng.uniform(-4, 4)])
        z = float(rng.normal())
        live = obs.observe(_Layers(grid, layers, static=False), pose, z)
        coded = obs.observe(_Layers(grid, layers, static=True), pose, z)
        np.testing.assert_array_equal(coded, live)
        assert obs._static_src is layers  # re-encoded for each new layers object


def test_crop_codes_hold_the_channel_bytes_of_each_cell():
    logodds = np.array([[0.0, 3.476], [-1.995, 9.0]], np.float32)
    known = np.array([[True, True], [True, False]])
    layers = CropLayers(
        logodds=logodds,
        occupancy_known=known,
        elevation_known=np.zeros((2, 2), bool),
        cost=np.array([[0.5, np.nan], [2.0, 0.1]], np.float32),
        lethal=np.array([[False, True], [False, False]]),
        cost_unknown=np.zeros((2, 2), bool),
        elevation=np.zeros((2, 2)),
        elevation_valid=np.array([[True, False], [True, True]]),
    )
    codes = crop_codes(layers)
    p = 1.0 / (1.0 + np.exp(-logodds.astype(np.float64)))
    assert codes[0, 0].tolist() == [round(p[0, 0] * 255), 127, 1, 255]  # rint(0.5 * 254)
    assert codes[0, 1].tolist() == [round(p[0, 1] * 255), 255, 0, 255]  # lethal
    assert codes[1, 0].tolist() == [round(p[1, 0] * 255), 254, 1, 255]  # cost clipped to 1
    assert codes[1, 1].tolist() == [128, 128, 0, 0]  # never observed


@pytest.mark.parametrize("mode", ["ground_truth", "online"])
def test_the_env_crop_matches_the_layers_sampled_directly(mode):
    from offroad.envs.offroad_nav import OffRoadNavEnv

    from .conftest import SMALL_KW

    env = OffRoadNavEnv(observation_mode=mode, **SMALL_KW)
    obs, _ = env.reset(seed=2)
    for _ in range(5):
        obs, *_ = env.step(np.array([0.8, 0.3], np.float32))
    state = env.world.robot_state()
    direct = EgoGridObservation().observe(
        _Layers(env.maps.grid, env.maps.observation_layers(), static=False),
        state.pose2d,
        float(state.position[2]),
    )
    np.testing.assert_array_equal(obs["grid"], direct)
    assert env.maps.static == (mode == "ground_truth")
    env.close()
