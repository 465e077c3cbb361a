"""tolman.wrappers.RewardSchedule: exact PBRS on any Gymnasium env, its set_reward contract, and training through it
(CartPole with PPO; LunarLander and the MiniGrid testbed when their optional extras are installed)."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from tolman.agents.train import TrainConfig, train
from tolman.cli import main as cli_main
from tolman.testbeds import cartpole_upright, lunar_pad_distance, minigrid_manhattan, paper_budget
from tolman.wrappers import RewardSchedule

#: A tiny PPO MLP recipe for the vector section (the section rule and algo: PPO are under test, not learning).
PPO_RECIPE = """
vector:
  algo: PPO
  policy: MlpPolicy
  n_steps: 16
  batch_size: 32
  n_epochs: 1
  gamma: 0.9
  policy_kwargs: {net_arch: [8]}
  n_envs: 2
  eval: {episodes: 2}
"*":
  policy: MlpLstmPolicy
"""


def _rollout(env: gym.Env, seed: int) -> tuple[dict[str, Any], list[tuple[float, bool, bool, dict[str, Any], Any]]]:
    rng = np.random.default_rng(seed)
    obs, info0 = env.reset(seed=seed)
    steps = []
    while True:
        obs, reward, terminated, truncated, info = env.step(int(rng.integers(env.action_space.n)))
        steps.append((float(reward), terminated, truncated, info, obs))
        if terminated or truncated:
            return info0, steps


def _discounted(x: list[float], gamma: float) -> float:
    return float(np.asarray(x) @ gamma ** np.arange(len(x)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_shaping_telescopes_exactly_on_a_terminated_cartpole_episode(seed: int) -> None:
    gamma = 0.9
    env = RewardSchedule(gym.make("CartPole-v1"), cartpole_upright, gamma=gamma, reward="dense")
    obs0, info0 = env.reset(seed=seed)
    phi0 = cartpole_upright(obs0, info0)
    _, steps = _rollout(env, seed)
    assert steps[-1][1] and not steps[-1][2], "a random CartPole policy falls within 500 steps"
    phis = [phi0] + [0.0 if term else cartpole_upright(obs, info) for _, term, _, info, obs in steps]
    assert info0["potential"] == phi0 > 0 and info0["shaping"] == 0.0 and info0["reward_mode"] == "dense"
    for t, (reward, _, _, info, _) in enumerate(steps):
        assert info["shaping"] == pytest.approx(gamma * phis[t + 1] - phis[t], abs=1e-12), t
        assert info["potential"] == phis[t + 1] and info["sparse_reward"] == 1.0
        assert reward == info["sparse_reward"] + info["shaping"]
    terms = [info["shaping"] for _, _, _, info, _ in steps]
    assert abs(_discounted(terms, gamma) + phi0) < 1e-9  # Φ(terminal) = 0: the sum is −Φ(s₀)
    for k in range(len(steps)):  # every suffix is an episode from s_k
        assert abs(_discounted(terms[k:], gamma) + phis[k]) < 1e-9, k


def test_truncation_keeps_the_last_potential() -> None:
    gamma = 0.99
    env = RewardSchedule(gym.make("CartPole-v1", max_episode_steps=5), cartpole_upright, gamma=gamma, reward="dense")
    obs0, info0 = env.reset(seed=0)
    steps = []
    for a in (0, 1, 0, 1, 0):
        obs, _, terminated, truncated, info = env.step(a)
        steps.append(info)
    assert truncated and not terminated
    assert steps[-1]["potential"] == cartpole_upright(obs, {}) > 0, "Φ(s_T) is kept on truncation"
    terms = [s["shaping"] for s in steps]
    assert abs(_discounted(terms, gamma) - (gamma ** 5 * steps[-1]["potential"] - info0["potential"])) < 1e-9


def test_sparse_mode_is_the_envs_own_reward_and_set_reward_waits_for_the_reset() -> None:
    env = RewardSchedule(gym.make("CartPole-v1"), "tolman.testbeds:cartpole_upright", gamma=0.99)
    assert env.potential_name == "tolman.testbeds:cartpole_upright"
    _, info = env.reset(seed=0)
    env.set_reward("dense")
    assert info["reward_mode"] == env.reward_mode == "sparse"
    _, reward, *_, info = env.step(0)  # this episode stays sparse
    assert info["reward_mode"] == "sparse" and info["shaping"] == 0.0 and reward == info["sparse_reward"] == 1.0
    _, info = env.reset()
    assert info["reward_mode"] == "dense"
    _, reward, *_, info = env.step(0)
    assert info["shaping"] != 0.0 and reward == 1.0 + info["shaping"]
    env.set_reward("none")
    env.reset()
    _, reward, *_, info = env.step(0)
    assert reward == 0.0 and info["sparse_reward"] == 1.0 and info["shaping"] == 0.0
    with pytest.raises(ValueError, match="reward"):
        env.set_reward("goal")  # FourObjects' Stage-2 is not a mode of a wrapped env


@pytest.mark.parametrize(("potential", "match"), [
    ("no_such_module_xyz:phi", "cannot import module"),
    ("tolman.testbeds:nope", "no attribute"),
    ("operator:not_", "2 positional arguments"),
    ("tolman.testbeds", "module:function"),
])
def test_a_bad_potential_name_is_refused(potential: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RewardSchedule(gym.make("CartPole-v1"), potential)


def test_a_non_float_potential_is_refused_at_the_reset() -> None:
    env = RewardSchedule(gym.make("CartPole-v1"), lambda obs, info: "high")
    with pytest.raises(ValueError, match="must return a finite float"):
        env.reset(seed=0)
    env = RewardSchedule(gym.make("CartPole-v1"), lambda obs, info: math.nan)
    with pytest.raises(ValueError, match="finite"):
        env.reset(seed=0)


def test_testbed_potentials_and_budgets() -> None:
    assert lunar_pad_distance(np.zeros(8), {}) == 50.0 and lunar_pad_distance(np.array([0.0, 0.6]), {}) == 0.0
    assert minigrid_manhattan(None, {"agent_pos": (1, 1), "goal_pos": (6, 6), "diameter": 12}) == pytest.approx(
        1 - 10 / 12)
    with pytest.raises(ValueError, match="Testbed/MiniGrid-v0"):
        minigrid_manhattan(None, {})
    assert paper_budget("LunarLander-v3").c_points == (100_000, 200_000, 400_000)
    assert paper_budget("CartPole-v1") is None


def test_train_switches_at_a_reset_and_records_it(tmp_path: Path) -> None:
    recipe = tmp_path / "ppo.yaml"
    recipe.write_text(PPO_RECIPE)
    result = train(TrainConfig(
        env_id="CartPole-v1", schedule="s2d@64", steps=320, out=tmp_path / "run", recipe=str(recipe),
        vec_env="dummy", potential="tolman.testbeds:cartpole_upright", eval_every=0, progress=False,
    ))
    m = result.manifest
    assert result.status == "complete" and m["recipe"]["section"] == "vector" and m["recipe"]["algo"] == "PPO"
    assert m["reward_wrapper"] == {"class": "tolman.wrappers:RewardSchedule",
                                   "potential": "tolman.testbeds:cartpole_upright", "gamma": 0.9, "success": None}
    assert m["schedule"]["stages"] == ["sparse", "dense"] and m["schedule"]["switch_steps"] == [64]
    switches = m["stage_switches"]
    assert sorted(s["env"] for s in switches) == [0, 1]
    # Each env switched at its first episode boundary at or after T = 64: a step on the 2-env step grid, within one
    # CartPole episode of T (a random policy's episodes are < 100 steps).
    assert all(s["mode"] == "dense" and 64 <= s["step"] < 64 + 2 * 100 and s["step"] % 2 == 0 for s in switches)
    rows = (tmp_path / "run" / "eval.csv").read_text().splitlines()
    assert len(rows) == 2 and rows[1].startswith("320,train,all,")
    # C points of a spec-less env under the wrapper: the default fractions of --steps.
    c1 = train(TrainConfig(
        env_id="CartPole-v1", schedule="s2d-c1", steps=320, out=tmp_path / "c1", recipe=str(recipe),
        vec_env="dummy", potential="tolman.testbeds:cartpole_upright", eval_every=0, progress=False,
    ))
    assert c1.manifest["schedule"]["switch_steps"] == [32]


def _cli_train(tmp_path: Path, env: str, potential: str) -> dict[str, Any]:
    out = tmp_path / "run"
    code = cli_main(["train", "--env", env, "--schedule", "s2d-c1", "--steps", "512", "--n-envs", "2",
                     "--potential", potential, "--success", "tolman.testbeds:terminated_with_reward",
                     "--eval-every", "0", "--eval-episodes", "2", "--out", str(out), "--no-progress"])
    assert code == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["recipe"]["section"] == "vector"
    assert (out / "eval.csv").read_text().splitlines()[-1].startswith("512,train,all,")
    return manifest


@pytest.mark.skipif(importlib.util.find_spec("Box2D") is None,
                    reason='LunarLander needs the box2d extra: pip install "tolman[box2d]"')
def test_tolman_train_on_lunar_lander(tmp_path: Path) -> None:
    m = _cli_train(tmp_path, "LunarLander-v3", "tolman.testbeds:lunar_pad_distance")
    assert m["schedule"]["switch_steps"] == [51]  # the paper's C1 = 100k of 1M frames, scaled to 512 steps


@pytest.mark.skipif(importlib.util.find_spec("minigrid") is None,
                    reason='the gridworld needs the minigrid extra: pip install "tolman[minigrid]"')
def test_tolman_train_on_the_minigrid_testbed(tmp_path: Path) -> None:
    m = _cli_train(tmp_path, "tolman.testbeds:Testbed/MiniGrid-v0", "tolman.testbeds:minigrid_manhattan")
    assert m["env"]["id"] == "Testbed/MiniGrid-v0" and m["schedule"]["switch_steps"] == [61]  # 3k of 25k
