"""The recipe's ``action_prior``: parsed once, checked against the env before any run file exists, and the untrained
policy then acts with those probabilities (SB3's own start is uniform)."""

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

from tolman.agents.learners.action_prior import apply_action_prior, check_action_prior, parse_action_prior
from tolman.agents.train import TrainConfig, train
from tolman.agents.train.recipes import load_recipe

FAKE = "Fake/PriorMaze-v0"
if FAKE not in gym.registry:
    gym.register(FAKE, entry_point="tolman.testing:FakeMazeEnv")  # Discrete(3), vector observations


def action_probs(model: object, n_obs: int = 64) -> np.ndarray:
    """The policy's mean action probabilities over random observations (episode starts, zero LSTM state)."""
    policy = model.policy  # type: ignore[attr-defined]
    obs = torch.as_tensor(np.stack([policy.observation_space.sample() for _ in range(n_obs)]), dtype=torch.float32)
    with torch.no_grad():
        if isinstance(model, RecurrentPPO):
            shape = (policy.lstm_actor.num_layers, n_obs, policy.lstm_actor.hidden_size)
            states = (torch.zeros(shape), torch.zeros(shape))
            dist, _ = policy.get_distribution(obs, states, torch.ones(n_obs))
        else:
            dist = policy.get_distribution(obs)
    return dist.distribution.probs.mean(0).numpy()


@pytest.mark.parametrize("value", [[1.0], "0.5,0.5", 0.5, [0.5, 0.6], [1.0, 0.0], [0.5, -0.5, 1.0],
                                   [True, 0.0], [float("nan"), 0.5], None, {"a": 1}])
def test_parse_rejects_what_is_not_a_probability_vector(value: object) -> None:
    with pytest.raises(ValueError, match="action_prior"):
        parse_action_prior(value)


def test_parse_keeps_a_probability_vector_as_floats() -> None:
    assert parse_action_prior([0.7, 0.15, 0.15]) == (0.7, 0.15, 0.15)
    assert parse_action_prior((0.25, 0.25, 0.5), "x") == (0.25, 0.25, 0.5)


@pytest.mark.parametrize("algo, policy", [(RecurrentPPO, "MlpLstmPolicy"), (PPO, "MlpPolicy")])
def test_the_untrained_policy_acts_with_the_prior(algo: type, policy: str) -> None:
    env = gym.make("CartPole-v1")
    model = algo(policy, env, seed=0, n_steps=16, batch_size=16)
    before = action_probs(model)
    assert np.allclose(before, [0.5, 0.5], atol=0.02)  # SB3's own start: uniform up to the 0.01-gain weights
    apply_action_prior(model.policy, [0.8, 0.2])
    assert np.allclose(action_probs(model), [0.8, 0.2], atol=0.02)
    env.close()


def test_a_prior_that_does_not_fit_the_action_space_is_refused() -> None:
    with pytest.raises(ValueError, match="3 probabilities but the action space has 2 actions"):
        check_action_prior(gym.spaces.Discrete(2), (0.5, 0.25, 0.25))
    with pytest.raises(ValueError, match="needs a Discrete action space"):
        check_action_prior(gym.spaces.Box(-1, 1, (3,)), (0.5, 0.25, 0.25))
    check_action_prior(gym.spaces.Discrete(3), (0.5, 0.25, 0.25))


def test_a_recipe_reads_its_prior_and_the_manifest_records_it(tmp_path: Path) -> None:
    recipe = tmp_path / "prior.yaml"
    recipe.write_text(FAKE_LSTM_RECIPE + "  action_prior: [0.7, 0.15, 0.15]\n")
    assert load_recipe(str(recipe), FAKE).action_prior == (0.7, 0.15, 0.15)
    out = tmp_path / "run"
    result = train(TrainConfig(env_id=FAKE, schedule="sparse", seed=0, steps=64, out=out, recipe=str(recipe),
                               n_envs=2, vec_env="dummy", progress=False, eval_every=64))
    assert result.status == "complete"
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["recipe"]["action_prior"] == [0.7, 0.15, 0.15]


def test_a_bad_prior_fails_on_load_and_a_misfit_one_before_any_run_file(tmp_path: Path) -> None:
    recipe = tmp_path / "bad.yaml"
    recipe.write_text(FAKE_LSTM_RECIPE + "  action_prior: [0.7, 0.2]\n")
    with pytest.raises(ValueError, match=r"\[\*\]: action_prior: probabilities must sum to 1"):
        load_recipe(str(recipe), FAKE)
    recipe.write_text(FAKE_LSTM_RECIPE + "  action_prior: [0.5, 0.5]\n")
    out = tmp_path / "run"
    with pytest.raises(ValueError, match="2 probabilities but the action space has 3 actions"):
        train(TrainConfig(env_id=FAKE, schedule="sparse", seed=0, steps=64, out=out, recipe=str(recipe),
                          n_envs=2, vec_env="dummy", progress=False))
    assert not out.exists()
