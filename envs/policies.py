"""Policy networks for ``OffRoadNav-v0``'s Dict observations (stable-baselines3).

Two feature extractors, chosen by name (``PPOHyperparams.features_extractor``, recorded in
the model's :class:`~offroad.envs.policy_io.PolicySettings` so that loading rebuilds the
same network without unpickling a class from the file):

- ``nature``: SB3's ``CombinedExtractor``: ``NatureCNN`` per image key (32@8x8/4,
  64@4x4/2, 64@3x3/1, linear 512), the other keys flattened.
- ``compact``: ``CompactGridExtractor``: a small CNN per image key (16@4x4/4, 32@3x3/2,
  linear 128: about a third of ``nature``'s multiply-adds on a 4 x 64 x 64 grid), the
  other keys flattened, concatenated. Its images go through the CNN channels-last, the
  layout in which torch's CPU convolutions train fastest; the weights are the same.

Images are scaled to [0, 1] (SB3 ``normalize_images``).
"""

from __future__ import annotations

import functools
from typing import Any

#: Feature extractor names.
FEATURE_EXTRACTORS = ("nature", "compact")


def policy_kwargs(features_extractor: str) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` of a feature extractor name (``ValueError`` for another)."""
    if features_extractor == "nature":
        return {}
    if features_extractor == "compact":
        return {"features_extractor_class": _compact_class(), "features_extractor_kwargs": {}}
    raise ValueError(
        f"features_extractor must be one of {', '.join(FEATURE_EXTRACTORS)}, got "
        f"{features_extractor!r}"
    )


@functools.cache
def _compact_class():
    import torch as th
    from gymnasium import spaces
    from stable_baselines3.common.preprocessing import is_image_space
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class CompactGridExtractor(BaseFeaturesExtractor):
        """A small CNN per image key, the other keys flattened, all concatenated.

        Args:
            observation_space: The env's Dict space.
            image_features: Features per image key.
        """

        def __init__(self, observation_space: spaces.Dict, image_features: int = 128) -> None:
            nets, total = {}, 0
            for key, space in observation_space.spaces.items():
                if is_image_space(space, check_channels=False):
                    c = space.shape[0]
                    conv = th.nn.Sequential(
                        th.nn.Conv2d(c, 16, kernel_size=4, stride=4),
                        th.nn.ReLU(),
                        th.nn.Conv2d(16, 32, kernel_size=3, stride=2, padding=1),
                        th.nn.ReLU(),
                        th.nn.Flatten(),
                    )
                    with th.no_grad():
                        n = conv(th.zeros(1, *space.shape)).shape[1]
                    nets[key] = th.nn.Sequential(
                        conv, th.nn.Linear(n, image_features), th.nn.ReLU()
                    )
                    total += image_features
                else:
                    nets[key] = th.nn.Flatten()
                    total += int(th.tensor(space.shape).prod())
            super().__init__(observation_space, features_dim=total)
            self.nets = th.nn.ModuleDict(nets)
            self.image_keys = frozenset(
                k for k, n in nets.items() if isinstance(n, th.nn.Sequential)
            )

        def forward(self, observations: dict) -> th.Tensor:
            # channels-last images: torch's CPU convolutions (oneDNN) run their forward and
            # backward passes markedly faster in that layout than in NCHW
            return th.cat(
                [
                    net(observations[key].contiguous(memory_format=th.channels_last))
                    if key in self.image_keys
                    else net(observations[key])
                    for key, net in self.nets.items()
                ],
                dim=1,
            )

    return CompactGridExtractor
