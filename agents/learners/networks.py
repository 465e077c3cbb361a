"""Compact feature extractors for the ``default`` recipe.

SB3's NatureCNN (32-64-64 filters, a 512-unit dense layer) is sized for 84x84 Atari on a GPU. On a two-core
CPU the dense layer and the third conv dominate a RecurrentPPO update, so the default recipe uses a
two- or three-layer conv stack with few filters and a small projection. The extractor also takes Dict
observations (the rooms' ``{"image", "goal"}``): image keys go through the conv stack, every other key
(already one-hot / flattened by SB3's ``preprocess_obs``) is concatenated before the projection, so the goal
conditions the features the LSTM sees.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import torch
from gymnasium import spaces
from stable_baselines3.common.preprocessing import get_flattened_obs_dim, is_image_space
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

__all__ = ["CompactCNN", "conv_stack"]

#: (out_channels, kernel, stride) per conv layer; 16-32 filters with an aggressive first stride keep the
#: forward pass cheap at the mazes' 114x64 frames while keeping a few pixels per metre of corridor.
DEFAULT_CONVS: tuple[tuple[int, int, int], ...] = ((16, 8, 4), (32, 4, 2))


def conv_stack(in_channels: int, convs: Sequence[Sequence[int]]) -> nn.Sequential:
    """ReLU conv layers ``(out, kernel, stride)`` followed by a flatten."""
    layers: list[nn.Module] = []
    channels = in_channels
    for spec in convs:
        if len(spec) != 3:
            raise ValueError(f"each conv must be (out_channels, kernel, stride), got {spec!r}")
        out, kernel, stride = (int(v) for v in spec)
        layers += [nn.Conv2d(channels, out, kernel_size=kernel, stride=stride), nn.ReLU()]
        channels = out
    layers.append(nn.Flatten())
    return nn.Sequential(*layers)


def _is_channels_first_image(space: gym.Space) -> bool:
    # SB3 wraps the VecEnv in VecTransposeImage before building the policy, so images arrive as (C, H, W).
    return is_image_space(space, check_channels=False) and len(space.shape) == 3


class CompactCNN(BaseFeaturesExtractor):
    """A small conv stack plus one dense projection, for Box images or Dict observations.

    :param observation_space: a channel-first image Box, or a Dict whose image keys are such Boxes and
        whose other keys are any SB3-preprocessable space (Discrete goals become one-hot vectors).
    :param features_dim: size of the projected feature vector the LSTM receives.
    :param convs: ``(out_channels, kernel, stride)`` per conv layer.
    """

    def __init__(
        self,
        observation_space: gym.Space,
        features_dim: int = 128,
        convs: Sequence[Sequence[int]] = DEFAULT_CONVS,
    ) -> None:
        super().__init__(observation_space, features_dim)
        if isinstance(observation_space, spaces.Dict):
            subspaces = dict(observation_space.spaces)
        elif isinstance(observation_space, spaces.Box):
            subspaces = {"": observation_space}
        else:
            raise ValueError(f"CompactCNN needs a Box image or a Dict observation space, got {observation_space}")
        self._image_keys = [k for k, s in subspaces.items() if _is_channels_first_image(s)]
        self._other_keys = [k for k in subspaces if k not in self._image_keys]
        if not self._image_keys:
            raise ValueError(f"CompactCNN found no image in {observation_space}; use an MLP policy instead")
        self.cnns = nn.ModuleDict()
        flat = 0
        for key in self._image_keys:
            space = subspaces[key]
            cnn = conv_stack(space.shape[0], convs)
            with torch.no_grad():
                n = cnn(torch.zeros((1, *space.shape), dtype=torch.float32)).shape[1]
            self.cnns[key or "image"] = cnn
            flat += n
        flat += sum(get_flattened_obs_dim(subspaces[k]) for k in self._other_keys)
        self.linear = nn.Sequential(nn.Linear(flat, features_dim), nn.ReLU())

    def forward(self, observations: torch.Tensor | dict[str, torch.Tensor]) -> torch.Tensor:
        if not isinstance(observations, dict):
            return self.linear(self.cnns["image"](observations))
        parts = [self.cnns[k](observations[k]) for k in self._image_keys]
        parts += [observations[k].float().flatten(1) for k in self._other_keys]
        return self.linear(torch.cat(parts, dim=1))
