"""Training steps/s of a recipe, end to end on the real env and on a zero-cost env (the learner's ceiling).

Used by ``tolman bench train`` (:mod:`tolman.agents.bench_train`, which only parses arguments so that
``tolman --help`` never imports torch).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from tolman.agents.envs import cpu_count, learner_env_kwargs, make_vec_env
from tolman.agents.recipes import load_recipe

__all__ = ["TrainSpeed", "ZeroCostEnv", "measure_train_speed", "summarise"]


class ZeroCostEnv(gym.Env):
    """An env with given spaces whose steps cost nothing: a fixed observation, zero reward, fixed-length episodes."""

    metadata = {"render_modes": []}

    def __init__(self, observation_space: gym.Space, action_space: gym.Space, episode_length: int) -> None:
        self.observation_space = observation_space
        self.action_space = action_space
        self.episode_length = int(episode_length)
        self._obs = observation_space.sample()
        self._t = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self._t = 0
        return self._obs, {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        self._t += 1
        return self._obs, 0.0, False, self._t >= self.episode_length, {}


@dataclass
class TrainSpeed:
    """One timed measurement."""

    env_id: str
    recipe: str
    kind: str  # "end_to_end" or "ceiling"
    round: int
    n_envs: int
    obs: str
    steps: int
    seconds: float
    steps_per_s: float


class _Timer(BaseCallback):
    """Time from the second rollout's start (after one warm-up rollout and update) to the end of training."""

    def __init__(self) -> None:
        super().__init__()
        self.rollouts = 0
        self.t0 = 0.0
        self.step0 = 0
        self.seconds = 0.0
        self.steps = 0

    def _on_rollout_start(self) -> None:
        self.rollouts += 1
        if self.rollouts == 2:
            self.t0 = time.perf_counter()
            self.step0 = self.model.num_timesteps

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self.seconds = time.perf_counter() - self.t0
        self.steps = self.model.num_timesteps - self.step0


def _zero_cost_venv(env_id: str, kwargs: dict[str, Any], n_envs: int) -> tuple[VecEnv, str]:
    probe = gym.make(env_id, **kwargs)
    obs_space, act_space = probe.observation_space, probe.action_space
    length = probe.spec.max_episode_steps if probe.spec and probe.spec.max_episode_steps else 500
    probe.close()
    venv = DummyVecEnv([lambda: ZeroCostEnv(obs_space, act_space, length) for _ in range(n_envs)])
    return venv, _obs_label(obs_space)


def _obs_label(space: gym.Space) -> str:
    if isinstance(space, gym.spaces.Dict):
        return "+".join(f"{k}:{'x'.join(map(str, s.shape)) or 'discrete'}" for k, s in space.spaces.items())
    return "x".join(map(str, space.shape))


def measure_train_speed(
    env_id: str, recipe_name: str, steps: int, *, n_envs: int | None = None, zero_cost: bool = False,
    seed: int = 0, round_index: int = 0,
) -> TrainSpeed:
    """Train ``recipe_name`` on ``env_id`` for about ``steps`` timed steps (whole rollouts) and time it."""
    recipe = load_recipe(recipe_name, env_id)
    n = int(n_envs or recipe.n_envs or cpu_count())
    kwargs = learner_env_kwargs(env_id, recipe.gamma, recipe.env_kwargs)
    torch.set_num_threads(1)  # as the trainer does; see TrainConfig.torch_threads
    if zero_cost:
        venv, obs = _zero_cost_venv(env_id, kwargs, n)
    else:
        venv = make_vec_env(env_id, kwargs, n, vec_env="subproc")
        obs = _obs_label(venv.observation_space)
    try:
        model = RecurrentPPO(recipe.policy, venv, seed=seed, device="cpu", verbose=0,
                             policy_kwargs=recipe.resolved_policy_kwargs(), **recipe.learner_kwargs(n))
        rollout = model.n_steps * n
        timed = max(1, -(-steps // rollout)) * rollout
        timer = _Timer()
        model.learn(total_timesteps=timed + rollout, callback=timer)
    finally:
        venv.close()
    return TrainSpeed(env_id, recipe_name, "ceiling" if zero_cost else "end_to_end", round_index, n, obs,
                      timer.steps, round(timer.seconds, 3), round(timer.steps / timer.seconds, 2))


def summarise(rows: list[TrainSpeed]) -> list[dict[str, Any]]:
    """Per recipe: mean end-to-end and ceiling steps/s and their ratio; plus each recipe's speed-up vs the last."""
    out = []
    for recipe in dict.fromkeys(r.recipe for r in rows):
        e2e = [r.steps_per_s for r in rows if r.recipe == recipe and r.kind == "end_to_end"]
        ceil = [r.steps_per_s for r in rows if r.recipe == recipe and r.kind == "ceiling"]
        mean_e2e, mean_ceil = float(np.mean(e2e)), float(np.mean(ceil))
        out.append({"recipe": recipe, "end_to_end": round(mean_e2e, 1), "ceiling": round(mean_ceil, 1),
                    "of_ceiling": round(mean_e2e / mean_ceil, 3)})
    base = out[-1]["end_to_end"] if out else None
    for row in out:
        row["vs_" + out[-1]["recipe"]] = round(row["end_to_end"] / base, 2) if base else None
    return out
