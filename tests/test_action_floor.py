"""The recipe's ``action_floor``: every action keeps at least ``floor / n`` of probability, in rollouts, updates and
evaluation alike, a saved model loads with its floor, and bad values fail on load or before any run file."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import FAKE_LSTM_RECIPE
from sb3_contrib import RecurrentPPO
from stable_baselines3 import PPO

from tolman.agents.learners.action_floor import (
    FloorMlpLstmPolicy,
    FloorMlpPolicy,
    floored_policy_class,
    mix_logits,
    parse_action_floor,
)
from tolman.agents.learners.action_prior import apply_action_prior
from tolman.agents.train import TrainConfig, train
from tolman.agents.train.recipes import load_recipe
from tolman.agents.train.trainer import check_env_builds

FAKE = "Fake/ActionFloorMaze-v0"
if FAKE not in gym.registry:
    gym.register(FAKE, entry_point="tolman.testing:FakeMazeEnv")  # Discrete(3), vector observations


def test_the_mixture_is_the_floor_plus_the_scaled_softmax_and_keeps_the_argmax() -> None:
    logits = torch.tensor([[8.0, 0.0, -3.0], [0.0, 0.0, 0.0], [-1.0, 2.0, 0.5]])
    mixed = mix_logits(logits, 0.1).exp()
    expected = 0.9 * torch.softmax(logits, -1) + 0.1 / 3
    assert torch.allclose(mixed, expected, atol=1e-6)
    assert torch.allclose(mixed.sum(-1), torch.ones(3))
    assert float(mixed.min()) >= 0.1 / 3 - 1e-7
    assert torch.equal(mixed.argmax(-1), logits.argmax(-1))


@pytest.mark.parametrize("value", [0, 1, -0.1, 1.5, float("nan"), "0.1", True, None])
def test_a_bad_floor_is_refused_naming_it(value: object) -> None:
    with pytest.raises(ValueError, match=r"action_floor must be .* in \(0, 1\)"):
        parse_action_floor(value)


def policy_probs(model: object, n_obs: int = 16) -> np.ndarray:
    """Action probabilities of each of ``n_obs`` random observations (episode starts, zero LSTM state)."""
    policy = model.policy  # type: ignore[attr-defined]
    policy.observation_space.seed(0)
    obs = torch.as_tensor(np.stack([policy.observation_space.sample() for _ in range(n_obs)]), dtype=torch.float32)
    with torch.no_grad():
        if isinstance(model, RecurrentPPO):
            shape = (policy.lstm_actor.num_layers, n_obs, policy.lstm_actor.hidden_size)
            dist, _ = policy.get_distribution(obs, (torch.zeros(shape), torch.zeros(shape)), torch.ones(n_obs))
        else:
            dist = policy.get_distribution(obs)
    return dist.distribution.probs.numpy()


@pytest.mark.parametrize("algo, policy", [(RecurrentPPO, FloorMlpLstmPolicy), (PPO, FloorMlpPolicy)])
def test_a_near_deterministic_head_still_acts_with_the_floor(algo: type, policy: type, tmp_path: Path) -> None:
    env = gym.make(FAKE)
    model = algo(policy, env, seed=0, n_steps=16, batch_size=16, policy_kwargs={"action_floor": 0.15})
    apply_action_prior(model.policy, [0.998, 0.001, 0.001])  # what the network alone would do: one action
    probs = policy_probs(model)
    assert np.allclose(probs, 0.85 * np.array([0.998, 0.001, 0.001]) + 0.05, atol=1e-3)
    # The update's entropy and log-probabilities are the mixture's: on-policy for what the rollouts sampled.
    obs = torch.as_tensor(np.stack([env.observation_space.sample() for _ in range(4)]), dtype=torch.float32)
    actions = torch.tensor([0, 1, 2, 1])
    if algo is RecurrentPPO:
        shape = (1, 4, model.policy.lstm_actor.hidden_size)
        states = type("S", (), {"pi": (torch.zeros(shape),) * 2, "vf": (torch.zeros(shape),) * 2})()
        _, log_prob, entropy = model.policy.evaluate_actions(obs, actions, states, torch.ones(4))
    else:
        _, log_prob, entropy = model.policy.evaluate_actions(obs, actions)
    p = 0.85 * np.array([0.998, 0.001, 0.001]) + 0.05
    assert np.allclose(log_prob.detach().numpy(), np.log(p[[0, 1, 2, 1]]), atol=2e-3)
    assert np.allclose(entropy.detach().numpy(), -(p * np.log(p)).sum(), atol=2e-3)

    model.save(tmp_path / "model.zip")  # the floor is part of the saved policy
    loaded = algo.load(tmp_path / "model.zip")
    assert type(loaded.policy) is policy and loaded.policy.action_floor == 0.15
    assert np.allclose(policy_probs(loaded), probs, atol=1e-6)
    env.close()


def test_a_recipe_floor_trains_evaluates_and_loads_with_its_floor(tmp_path: Path) -> None:
    recipe = tmp_path / "floor.yaml"
    recipe.write_text(FAKE_LSTM_RECIPE + "  action_floor: 0.2\n")
    loaded = load_recipe(str(recipe), FAKE)
    assert loaded.action_floor == 0.2 and loaded.learner_policy() is floored_policy_class("MlpLstmPolicy")
    out = tmp_path / "run"
    result = train(TrainConfig(env_id=FAKE, schedule="sparse", seed=0, steps=64, out=out, recipe=str(recipe),
                               n_envs=2, vec_env="dummy", progress=False, eval_every=64))
    assert result.status == "complete"
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["recipe"]["action_floor"] == 0.2
    checkpoint = sorted((out / "checkpoints").glob("*.zip"))[-1]
    model = RecurrentPPO.load(checkpoint)
    assert type(model.policy) is FloorMlpLstmPolicy and model.policy.action_floor == 0.2
    assert float(policy_probs(model).min()) >= 0.2 / 3 - 1e-6


def test_a_bad_floor_fails_on_load_and_a_continuous_space_before_any_run_file(tmp_path: Path) -> None:
    recipe = tmp_path / "bad.yaml"
    recipe.write_text(FAKE_LSTM_RECIPE + "  action_floor: 1.0\n")
    with pytest.raises(ValueError, match=r"\[\*\]: action_floor must be"):
        load_recipe(str(recipe), FAKE)
    recipe.write_text(FAKE_LSTM_RECIPE.replace("MlpLstmPolicy", "MyPolicy") + "  action_floor: 0.1\n")
    with pytest.raises(ValueError, match="policy 'MyPolicy' has no floored class"):
        load_recipe(str(recipe), FAKE)
    with pytest.raises(ValueError, match="action_floor needs a Discrete action space"):
        check_env_builds("Pendulum-v1", {}, action_floor=0.1)
    check_env_builds(FAKE, {}, action_floor=0.1)
