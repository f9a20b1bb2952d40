import numpy as np
import pytest

th = pytest.importorskip("torch")


def test_compact_extractor_computes_the_nchw_network_in_channels_last():
    from gymnasium import spaces

    from offroad.envs.policies import policy_kwargs

    space = spaces.Dict(
        {
            "grid": spaces.Box(0, 255, (4, 64, 64), np.uint8),
            "goal": spaces.Box(-1.0, 1.0, (3,), np.float32),
        }
    )
    kw = policy_kwargs("compact")
    net = kw["features_extractor_class"](space, **kw["features_extractor_kwargs"])
    assert net.image_keys == {"grid"} and list(net.nets) == ["goal", "grid"]
    rng = np.random.default_rng(0)
    obs = {
        "grid": th.as_tensor(rng.integers(0, 256, (5, 4, 64, 64)), dtype=th.float32) / 255,
        "goal": th.as_tensor(rng.uniform(-1, 1, (5, 3)), dtype=th.float32),
    }
    with th.no_grad():
        got = net(obs)
        want = th.cat([obs["goal"], net.nets["grid"](obs["grid"].contiguous())], dim=1)
    assert got.shape == (5, 128 + 3)
    np.testing.assert_allclose(got.numpy(), want.numpy(), rtol=1e-5, atol=1e-5)
    # gradients reach every weight through the channels-last path
    net(obs).sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in net.parameters())
