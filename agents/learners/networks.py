"""Compact feature extractors for the ``default`` recipe.

SB3's NatureCNN (32-64-64 filters, a 512-unit dense layer) is sized for 84x84 Atari on a GPU. On a two-core
CPU the dense layer and the third conv dominate a RecurrentPPO update, so the default recipe uses a
two- or three-layer conv stack with few filters and a small projection. The extractor also takes Dict
observations (the rooms' ``{"image", "goal"}``): image keys go through the conv stack, every other key
(already one-hot / flattened by SB3's ``preprocess_obs``) is concatenated before the projection, so the goal
conditions the features the LSTM sees.

``goal_fusion="gated"`` also conditions the conv features themselves: gated attention (Chaplot et al. 2018,
"Gated-Attention Architectures for Task-Oriented Language Grounding", built for ViZDoom's "go to the <object>"
rooms). The non-image keys pass through one linear layer and a sigmoid to a gate per channel of each image's last
conv map, which multiplies that map before it is flattened. With plain concatenation the 2-wide goal one-hot is a
few of the projection's hundreds of inputs, and telling the target from the other object has to be learned
downstream of features that do not depend on it.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import torch
from gymnasium import spaces
from stable_baselines3.common.preprocessing import get_flattened_obs_dim, is_image_space
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

__all__ = ["GOAL_FUSIONS", "CompactCNN", "conv_stack"]

#: How the non-image keys of a Dict observation condition the features (see the module docstring).
GOAL_FUSIONS = ("concat", "gated")

#: (out_channels, kernel, stride) per conv layer; 16-32 filters with an aggressive first stride keep the
#: forward pass cheap at the mazes' 114x64 frames while keeping a few pixels per metre of corridor.
DEFAULT_CONVS: tuple[tuple[int, int, int], ...] = ((16, 8, 4), (32, 4, 2))


def conv_stack(in_channels: int, convs: Sequence[Sequence[int]], *, flatten: bool = True) -> nn.Sequential:
    """ReLU conv layers ``(out, kernel, stride)``, followed by a flatten unless ``flatten=False``."""
    layers: list[nn.Module] = []
    channels = in_channels
    for spec in convs:
        if len(spec) != 3:
            raise ValueError(f"each conv must be (out_channels, kernel, stride), got {spec!r}")
        out, kernel, stride = (int(v) for v in spec)
        layers += [nn.Conv2d(channels, out, kernel_size=kernel, stride=stride), nn.ReLU()]
        channels = out
    if flatten:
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
    :param goal_fusion: ``"concat"`` (the non-image keys join the flattened conv output) or ``"gated"`` (they also
        gate each image's last conv channels: gated attention); ``"gated"`` needs a non-image key.
    :param outcome_classes: > 0 adds ``outcome_head``, a linear layer from the features to that many classes, which
        ``forward`` does not use: the recipe's ``outcome_aux`` trains it
        (:mod:`tolman.agents.learners.outcome_aux`), and as a submodule it is saved with the policy.
    """

    def __init__(
        self,
        observation_space: gym.Space,
        features_dim: int = 128,
        convs: Sequence[Sequence[int]] = DEFAULT_CONVS,
        goal_fusion: str = "concat",
        outcome_classes: int = 0,
    ) -> None:
        super().__init__(observation_space, features_dim)
        if goal_fusion not in GOAL_FUSIONS:
            raise ValueError(f"goal_fusion must be one of {GOAL_FUSIONS}, got {goal_fusion!r}")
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
        goal_dim = sum(get_flattened_obs_dim(subspaces[k]) for k in self._other_keys)
        if goal_fusion == "gated" and goal_dim == 0:
            raise ValueError(f"goal_fusion='gated' needs a non-image key to gate with, got {observation_space}")
        self.goal_fusion = goal_fusion
        self.cnns = nn.ModuleDict()
        self.gates = nn.ModuleDict()
        flat = 0
        for key in self._image_keys:
            space = subspaces[key]
            cnn = conv_stack(space.shape[0], convs, flatten=False)
            with torch.no_grad():
                shape = cnn(torch.zeros((1, *space.shape), dtype=torch.float32)).shape
            self.cnns[key or "image"] = cnn
            if goal_fusion == "gated":
                self.gates[key or "image"] = nn.Sequential(nn.Linear(goal_dim, shape[1]), nn.Sigmoid())
            flat += int(shape[1:].numel())
        flat += goal_dim
        self.linear = nn.Sequential(nn.Linear(flat, features_dim), nn.ReLU())
        if isinstance(outcome_classes, bool) or not isinstance(outcome_classes, int) or outcome_classes < 0:
            raise ValueError(f"outcome_classes must be an int >= 0, got {outcome_classes!r}")
        self.outcome_head = nn.Linear(features_dim, outcome_classes) if outcome_classes else None

    def forward(self, observations: torch.Tensor | dict[str, torch.Tensor]) -> torch.Tensor:
        if not isinstance(observations, dict):
            return self.linear(self.cnns["image"](observations).flatten(1))
        goal = [observations[k].float().flatten(1) for k in self._other_keys]
        # "gated" has a non-image key (checked in __init__); concat never builds the gate's input.
        gate_input = torch.cat(goal, dim=1) if self.goal_fusion == "gated" else None
        parts = []
        for key in self._image_keys:
            maps = self.cnns[key](observations[key])
            if gate_input is not None:
                maps = maps * self.gates[key](gate_input)[:, :, None, None]
            parts.append(maps.flatten(1))
        return self.linear(torch.cat(parts + goal, dim=1))
