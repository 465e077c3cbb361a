"""The recipe's ``prior_kl``: a ``coef * KL(pi || prior)`` term in the PPO loss whose gradient is the known one (zero at
the prior, twice the entropy bonus's against a uniform prior at ``coef = ent_coef``), the logged entropy stays the
true one, bad values fail on load or before any run file, and fresh and resumed models both carry it."""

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
from test_entropy_floor import PolicyAttributeSeen, _bias_gradient

from tolman.agents.learners.action_prior import apply_action_prior
from tolman.agents.learners.entropy_floor import install_entropy_floor
from tolman.agents.learners.prior_kl import check_prior_kl, install_prior_kl, parse_prior_kl, prior_kl_divergence
from tolman.agents.train import TrainConfig, train
from tolman.agents.train.recipes import load_recipe

FAKE = "Fake/PriorKLMaze-v0"
if FAKE not in gym.registry:
    gym.register(FAKE, entry_point="tolman.testing:FakeMazeEnv")  # Discrete(3), vector observations
PRIOR = [0.8, 0.1, 0.1]
KL_RECIPE = FAKE_LSTM_RECIPE + "  ent_coef: 0.01\n  prior_kl: 0.03\n  action_prior: [0.8, 0.1, 0.1]\n"


@pytest.mark.parametrize("value", [0, -0.1, float("nan"), float("inf"), "0.03", True, [0.03]])
def test_a_bad_coefficient_is_refused_naming_it(value: object) -> None:
    with pytest.raises(ValueError, match="prior_kl must be a number > 0"):
        parse_prior_kl(value)
    assert parse_prior_kl(1) == 1.0


def test_the_divergence_is_kl_in_nats() -> None:
    log_prior = torch.log(torch.tensor(PRIOR))
    rows = torch.log(torch.tensor([PRIOR, [1 / 3] * 3, [0.5, 0.25, 0.25]]))
    expected = [0.0, sum(1 / 3 * math.log(1 / 3 / p) for p in PRIOR),
                0.5 * math.log(0.5 / 0.8) + 2 * 0.25 * math.log(0.25 / 0.1)]
    assert prior_kl_divergence(rows, log_prior).tolist() == pytest.approx(expected, abs=1e-6)
    check_prior_kl(gym.spaces.Discrete(3))
    with pytest.raises(ValueError, match="prior_kl needs a Discrete action space"):
        check_prior_kl(gym.spaces.Box(-1, 1, (2,)))


def _model(start: list[float]) -> tuple[RecurrentPPO, gym.Env]:
    env = gym.make(FAKE)
    model = RecurrentPPO("MlpLstmPolicy", env, seed=0, n_steps=16, batch_size=16, ent_coef=0.01,
                         policy_kwargs={"lstm_hidden_size": 8, "shared_lstm": True, "enable_critic_lstm": False})
    apply_action_prior(model.policy, start)
    with torch.no_grad():  # the policy is then exactly ``start`` on every observation
        model.policy.action_net.weight.zero_()
    return model, env


def test_against_a_uniform_prior_at_ent_coef_the_gradient_is_twice_the_bonus() -> None:
    # KL(pi || uniform) = ln n - H, so ent_coef * H - ent_coef * KL has the gradient of 2 * ent_coef * H.
    model, env = _model(PRIOR)
    entropy, stock = _bias_gradient(model)
    install_prior_kl(model.policy, 0.01, ent_coef=0.01, prior=None)
    value, pulled = _bias_gradient(model)
    assert value == pytest.approx(entropy)  # the logged entropy is the true one
    assert np.abs(stock).max() > 0.1
    assert np.allclose(pulled, 2 * stock, rtol=1e-4, atol=1e-7)
    env.close()


def test_the_pull_is_zero_at_the_prior_and_points_back_to_it_elsewhere() -> None:
    model, env = _model(PRIOR)
    install_entropy_floor(model.policy, 0.5)  # below the policy's 0.639 nats: no entropy gradient
    install_prior_kl(model.policy, 0.03, ent_coef=0.01, prior=PRIOR)
    install_prior_kl(model.policy, 0.03, ent_coef=0.01, prior=PRIOR)  # installing twice replaces, not stacks
    _, at_prior = _bias_gradient(model)
    assert np.abs(at_prior).max() < 1e-6  # float32 rounding
    apply_action_prior(model.policy, [0.6, 0.2, 0.2])  # less forward than the prior
    value, away = _bias_gradient(model)
    pi, log_p = np.array([0.6, 0.2, 0.2]), np.log(PRIOR)
    kl = float((pi * (np.log(pi) - log_p)).sum())
    # The loss gains 0.03 * KL, i.e. ent_coef * (0.03 / ent_coef) * KL, and _bias_gradient differentiates the returned
    # entropy without ent_coef; d KL / d logits = pi * (log pi - log p - KL): descending raises the forward logit.
    assert value == pytest.approx(-(pi * np.log(pi)).sum(), abs=0.01)
    assert np.allclose(away, 0.03 / 0.01 * pi * (np.log(pi) - log_p - kl), rtol=1e-4, atol=1e-7)
    assert away[0] < 0 < away[1]
    env.close()


def test_installing_needs_a_bonus_and_a_prior_of_the_right_length() -> None:
    model, env = _model(PRIOR)
    with pytest.raises(ValueError, match="prior_kl needs ent_coef > 0"):
        install_prior_kl(model.policy, 0.03, ent_coef=0.0)
    with pytest.raises(ValueError, match="the prior has 2 probabilities but the action space has 3"):
        install_prior_kl(model.policy, 0.03, ent_coef=0.01, prior=[0.5, 0.5])
    env.close()


def test_fresh_and_resumed_runs_carry_the_pull_and_the_manifest_records_it(tmp_path: Path) -> None:
    from stop_at import StopAt

    recipe = tmp_path / "kl.yaml"
    recipe.write_text(KL_RECIPE)
    assert load_recipe(str(recipe), FAKE).prior_kl == 0.03
    config = dict(env_id=FAKE, schedule="sparse", seed=0, steps=128, out=tmp_path / "run", recipe=str(recipe),
                  n_envs=2, vec_env="dummy", progress=False, eval_every=64, checkpoint_every=64)
    seen = PolicyAttributeSeen("prior_kl")
    assert train(TrainConfig(**config), callbacks=[seen, StopAt(1)]).status == "interrupted"
    assert train(TrainConfig(**config, resume=True), callbacks=[seen]).status == "complete"
    assert seen.seen == [0.03, 0.03]
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["recipe"]["prior_kl"] == 0.03


def test_a_pull_without_a_bonus_fails_on_load(tmp_path: Path) -> None:
    recipe = tmp_path / "bad.yaml"
    recipe.write_text(FAKE_LSTM_RECIPE + "  prior_kl: 0.03\n")  # RecurrentPPO's own ent_coef is 0
    with pytest.raises(ValueError, match=r"\[\*\]: prior_kl needs ent_coef > 0"):
        load_recipe(str(recipe), FAKE)
    recipe.write_text(FAKE_LSTM_RECIPE + "  ent_coef: 0.01\n  prior_kl: -1\n")
    with pytest.raises(ValueError, match="prior_kl must be a number > 0"):
        load_recipe(str(recipe), FAKE)
