"""The recipe's ``entropy_floor``: the entropy bonus pays only below the floor, the logged entropy stays the true one,
bad values fail on load or before any run file, and fresh and resumed models both carry the floor."""

from __future__ import annotations

import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import FAKE_LSTM_RECIPE
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.callbacks import BaseCallback

from tolman.agents.learners.action_prior import apply_action_prior
from tolman.agents.learners.entropy_floor import (
    check_entropy_floor,
    floored_entropy,
    install_entropy_floor,
    parse_entropy_floor,
)
from tolman.agents.train import TrainConfig, train
from tolman.agents.train.recipes import load_recipe

FAKE = "Fake/FloorMaze-v0"
if FAKE not in gym.registry:
    gym.register(FAKE, entry_point="tolman.testing:FakeMazeEnv")  # Discrete(3), vector observations
FLOOR_RECIPE = FAKE_LSTM_RECIPE + "  ent_coef: 0.01\n  entropy_floor: 0.5\n"


@pytest.mark.parametrize("value", [0, -0.1, float("nan"), float("inf"), "0.5", True, [0.5]])
def test_a_bad_floor_is_refused_naming_it(value: object) -> None:
    with pytest.raises(ValueError, match="entropy_floor must be a number of nats > 0"):
        parse_entropy_floor(value)
    assert parse_entropy_floor(1) == 1.0


def test_a_floor_that_never_binds_is_refused() -> None:
    with pytest.raises(ValueError, match=r"at least ln 3 = 1.099"):
        check_entropy_floor(gym.spaces.Discrete(3), 1.1)
    check_entropy_floor(gym.spaces.Discrete(3), 1.09)
    check_entropy_floor(gym.spaces.Box(-1, 1, (2,)), 5.0)  # a Gaussian's entropy has no ceiling


def test_floored_entropy_keeps_the_value_and_zeroes_the_gradient_above_the_floor() -> None:
    entropy = torch.tensor([0.2, 0.5, 0.9], requires_grad=True)
    out = floored_entropy(entropy, 0.6)
    assert torch.equal(out.detach(), entropy.detach())  # the logged value is the true entropy
    out.sum().backward()
    assert entropy.grad.tolist() == [1.0, 1.0, 0.0]


def _bias_gradient(model: RecurrentPPO, n_obs: int = 32) -> tuple[float, np.ndarray]:
    """The mean entropy ``evaluate_actions`` reports and the gradient of ``-mean(entropy)`` on the action bias."""
    policy = model.policy
    policy.zero_grad()
    policy.observation_space.seed(0)  # the same observations at every call
    obs = torch.as_tensor(np.stack([policy.observation_space.sample() for _ in range(n_obs)]), dtype=torch.float32)
    shape = (policy.lstm_actor.num_layers, n_obs, policy.lstm_actor.hidden_size)
    states = type("S", (), {"pi": (torch.zeros(shape), torch.zeros(shape)),
                            "vf": (torch.zeros(shape), torch.zeros(shape))})()
    actions = torch.zeros(n_obs)
    _, _, entropy = policy.evaluate_actions(obs, actions, states, torch.ones(n_obs))
    (-entropy.mean()).backward()
    return float(entropy.detach().mean()), policy.action_net.bias.grad.detach().numpy().copy()


def test_the_bonus_pays_only_below_the_floor() -> None:
    env = gym.make(FAKE)
    model = RecurrentPPO("MlpLstmPolicy", env, seed=0, n_steps=16, batch_size=16,
                         policy_kwargs={"lstm_hidden_size": 8, "shared_lstm": True, "enable_critic_lstm": False})
    apply_action_prior(model.policy, [0.8, 0.1, 0.1])  # entropy 0.639 nats in every state
    entropy, stock = _bias_gradient(model)
    assert entropy == pytest.approx(-(0.8 * math.log(0.8) + 0.2 * math.log(0.1)), abs=0.01)
    assert np.abs(stock).max() > 0.1  # PPO's own bonus pushes towards uniform

    install_entropy_floor(model.policy, 0.7)  # above the policy's entropy: the bonus as before
    above_value, above = _bias_gradient(model)
    assert above_value == pytest.approx(entropy)
    assert np.allclose(above, stock)
    install_entropy_floor(model.policy, 0.5)  # below it: value unchanged, no gradient (installing twice is fine)
    floored_value, floored = _bias_gradient(model)
    assert floored_value == pytest.approx(entropy)
    assert np.abs(floored).max() == 0.0
    env.close()


class PolicyAttributeSeen(BaseCallback):
    """Records one attribute of the live policy (None when absent) at the start of each session."""

    def __init__(self, name: str) -> None:
        super().__init__()
        self.name = name
        self.seen: list[float | None] = []

    def _on_training_start(self) -> None:
        self.seen.append(getattr(self.model.policy, self.name, None))

    def _on_step(self) -> bool:
        return True


def test_fresh_and_resumed_runs_carry_the_floor_and_the_manifest_records_it(tmp_path: Path) -> None:
    from stop_at import StopAt

    recipe = tmp_path / "floor.yaml"
    recipe.write_text(FLOOR_RECIPE)
    assert load_recipe(str(recipe), FAKE).entropy_floor == 0.5
    config = dict(env_id=FAKE, schedule="sparse", seed=0, steps=128, out=tmp_path / "run", recipe=str(recipe),
                  n_envs=2, vec_env="dummy", progress=False, eval_every=64, checkpoint_every=64)
    seen = PolicyAttributeSeen("entropy_floor")
    assert train(TrainConfig(**config), callbacks=[seen, StopAt(1)]).status == "interrupted"
    resumed = train(TrainConfig(**config, resume=True), callbacks=[seen])
    assert resumed.status == "complete"
    assert seen.seen == [0.5, 0.5]
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["recipe"]["entropy_floor"] == 0.5


def test_a_floor_without_a_bonus_fails_on_load_and_one_that_never_binds_before_any_run_file(tmp_path: Path) -> None:
    recipe = tmp_path / "bad.yaml"
    recipe.write_text(FAKE_LSTM_RECIPE + "  ent_coef: 0.0\n  entropy_floor: 0.5\n")
    with pytest.raises(ValueError, match=r"\[\*\]: entropy_floor needs ent_coef > 0"):
        load_recipe(str(recipe), FAKE)
    recipe.write_text(FAKE_LSTM_RECIPE + "  entropy_floor: 0.5\n")  # RecurrentPPO's own ent_coef is 0
    with pytest.raises(ValueError, match="entropy_floor needs ent_coef > 0"):
        load_recipe(str(recipe), FAKE)
    recipe.write_text(FAKE_LSTM_RECIPE + "  ent_coef: 0.01\n  entropy_floor: 2.0\n")
    out = tmp_path / "run"
    with pytest.raises(ValueError, match="never binds"):
        train(TrainConfig(env_id=FAKE, schedule="sparse", seed=0, steps=64, out=out, recipe=str(recipe),
                          n_envs=2, vec_env="dummy", progress=False))
    assert not out.exists()
