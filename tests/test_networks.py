"""CompactCNN: Box and Dict observations, and the goal fusions (concat, gated attention)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.vec_env import DummyVecEnv

import tolman  # noqa: F401  (registers the ids)
from tolman.agents.learners.networks import GOAL_FUSIONS, CompactCNN

IMAGE = spaces.Box(0, 255, (4, 16, 16), np.uint8)  # channel-first, as SB3's VecTransposeImage hands it over
ROOM_SPACE = spaces.Dict({"image": IMAGE, "goal": spaces.Box(0.0, 1.0, (2,), np.float32)})
CONVS = [[8, 3, 2], [8, 3, 2]]


def _room_obs(goal: int, image: torch.Tensor) -> dict[str, torch.Tensor]:
    return {"image": image, "goal": torch.nn.functional.one_hot(torch.tensor([goal]), 2).float()}


@pytest.mark.parametrize("fusion", GOAL_FUSIONS)
def test_the_goal_changes_the_features_under_each_fusion(fusion: str) -> None:
    torch.manual_seed(0)
    net = CompactCNN(ROOM_SPACE, features_dim=16, convs=CONVS, goal_fusion=fusion)
    image = torch.rand(1, *IMAGE.shape)
    card, skull = net(_room_obs(0, image)), net(_room_obs(1, image))
    assert card.shape == (1, 16)
    assert not torch.allclose(card, skull)


def test_the_gate_scales_each_channel_of_the_last_conv_map() -> None:
    torch.manual_seed(0)
    net = CompactCNN(ROOM_SPACE, features_dim=16, convs=CONVS, goal_fusion="gated")
    gate = net.gates["image"]
    # A gate that shuts channel 0 for goal 0 and opens every channel for goal 1.
    with torch.no_grad():
        gate[0].weight.zero_()
        gate[0].bias.fill_(50.0)
        gate[0].weight[0, 0] = -100.0
    image = torch.rand(1, *IMAGE.shape)
    maps = net.cnns["image"](image)
    assert maps[:, 0].abs().sum() > 0  # a channel with signal, so shutting it is seen
    shut = maps * gate(_room_obs(0, image)["goal"])[:, :, None, None]
    assert torch.allclose(shut[:, 0], torch.zeros_like(shut[:, 0]), atol=1e-12)
    assert torch.allclose(shut[:, 1:], maps[:, 1:])
    expected = net.linear(torch.cat([shut.flatten(1), _room_obs(0, image)["goal"]], dim=1))
    assert torch.allclose(net(_room_obs(0, image)), expected)


def test_concat_is_the_default_and_has_no_gates() -> None:
    net = CompactCNN(ROOM_SPACE, features_dim=16, convs=CONVS)
    assert net.goal_fusion == "concat" and len(net.gates) == 0


def test_a_box_image_needs_no_goal_under_concat() -> None:
    net = CompactCNN(IMAGE, features_dim=16, convs=CONVS)
    assert net(torch.rand(3, *IMAGE.shape)).shape == (3, 16)


@pytest.mark.parametrize(("space", "kwargs", "match"), [
    (IMAGE, {"goal_fusion": "gated"}, "goal_fusion='gated' needs a non-image key"),
    (ROOM_SPACE, {"goal_fusion": "film"}, "goal_fusion must be one of"),
    (spaces.Discrete(3), {}, "needs a Box image or a Dict"),
])
def test_bad_arguments_are_refused_by_name(space: gym.Space, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CompactCNN(space, **kwargs)


def test_a_gated_recurrent_ppo_trains_on_the_room() -> None:
    env = DummyVecEnv([lambda: gym.make("Tolman/RoomSeen-v0", obs_width=16, obs_height=16, max_episode_steps=10)])
    model = RecurrentPPO("MultiInputLstmPolicy", env, n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu",
                         policy_kwargs={"features_extractor_class": CompactCNN, "lstm_hidden_size": 8,
                                        "features_extractor_kwargs": {"features_dim": 8, "convs": CONVS,
                                                                      "goal_fusion": "gated"}})
    before = [p.detach().clone() for p in model.policy.features_extractor.gates.parameters()]
    model.learn(16)
    after = list(model.policy.features_extractor.gates.parameters())
    assert any(not torch.allclose(b, a) for b, a in zip(before, after, strict=True))
    env.close()
