"""What a rollout step of the training envs costs per vector env, and what a policy forward costs for all envs and
for half of them (the figure that decides whether double-buffered sampling can pay).

Used by ``tolman bench vec-env`` (:mod:`tolman.agents.bench.cli`). The kinds alternate over ``rounds`` so drifts
of the machine hit all of them; every row carries its ratio to the in-process (``dummy``) row of the same round.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from tolman.agents.bench.train import ZeroCostEnv, _obs_label
from tolman.agents.train.envs import learner_env_kwargs, make_vec_env
from tolman.agents.train.recipes import load_recipe

__all__ = ["VEC_ENV_SETUPS", "ForwardSpeed", "VecEnvSpeed", "measure_forward", "measure_vec_env"]

#: (label, kind, in_process) of each vector env measured: in-process, SB3's one process per env, and the shared
#: blocks with and without the trainer stepping the first block (":no-local": every block in a worker process).
VEC_ENV_SETUPS: tuple[tuple[str, str, bool], ...] = (
    ("dummy", "dummy", False), ("subproc", "subproc", False), ("shared", "shared", True),
    ("shared:no-local", "shared", False),
)
_WARMUP = 50


@dataclass
class VecEnvSpeed:
    """Random-action steps of all envs at once, nothing else running in the process."""

    env_id: str
    vec_env: str
    round: int
    n_envs: int
    workers: int
    obs: str
    steps: int
    ms_per_step: float  # one step of all n_envs envs
    env_steps_per_s: float
    vs_dummy: float | None = None


@dataclass
class ForwardSpeed:
    """The recipe's policy forward (one torch thread, as in rollouts) for ``n_envs`` observations."""

    env_id: str
    recipe: str
    n_envs: int
    repeats: int
    ms_per_forward: float


def measure_vec_env(env_id: str, recipe_name: str, label: str, kind: str, in_process: bool, *, n_envs: int,
                    workers: int, steps: int, round_index: int, seed: int = 0) -> VecEnvSpeed:
    recipe = load_recipe(recipe_name, env_id)
    kwargs = learner_env_kwargs(env_id, recipe.gamma, recipe.env_kwargs)
    venv = make_vec_env(env_id, kwargs, n_envs, vec_env=kind, workers=workers, in_process=in_process)
    try:
        rng = np.random.default_rng(seed)
        actions = rng.integers(0, venv.action_space.n, size=(steps + _WARMUP, n_envs))
        venv.seed(seed)
        venv.reset()
        for a in actions[:_WARMUP]:
            venv.step(a)
        t0 = time.perf_counter()
        for a in actions[_WARMUP:]:
            venv.step(a)
        seconds = time.perf_counter() - t0
        obs = _obs_label(venv.observation_space)
        used = len(getattr(venv, "blocks", ())) or (n_envs if kind == "subproc" else 1)
    finally:
        venv.close()
    return VecEnvSpeed(env_id, label, round_index, n_envs, used, obs, steps, round(seconds / steps * 1e3, 3),
                       round(steps * n_envs / seconds, 1))


def measure_forward(env_id: str, recipe_name: str, n_envs: int, repeats: int, seed: int = 0) -> ForwardSpeed:
    """The recipe's policy forward under ``torch.no_grad`` on one thread, for ``n_envs`` random observations."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    recipe = load_recipe(recipe_name, env_id)
    kwargs = learner_env_kwargs(env_id, recipe.gamma, recipe.env_kwargs)
    probe = gym.make(env_id, **kwargs)
    obs_space, act_space = probe.observation_space, probe.action_space
    probe.close()
    venv = DummyVecEnv([lambda: ZeroCostEnv(obs_space, act_space, 100) for _ in range(n_envs)])
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        model = recipe.algo_class()(recipe.learner_policy(), venv, seed=seed, device="cpu", verbose=0,
                                    policy_kwargs=recipe.resolved_policy_kwargs(), **recipe.learner_kwargs(n_envs))
        batch: Any = {k: np.stack([obs_space[k].sample() for _ in range(n_envs)]) for k in obs_space.spaces} \
            if isinstance(obs_space, gym.spaces.Dict) else np.stack([obs_space.sample() for _ in range(n_envs)])
        obs = model.policy.obs_to_tensor(batch)[0]
        state = model._last_lstm_states
        starts = torch.zeros(n_envs)
        with torch.no_grad():
            for _ in range(20):
                model.policy.forward(obs, state, starts)
            t0 = time.perf_counter()
            for _ in range(repeats):
                *_, state = model.policy.forward(obs, state, starts)
            seconds = time.perf_counter() - t0
    finally:
        torch.set_num_threads(threads)
        venv.close()
    return ForwardSpeed(env_id, recipe_name, n_envs, repeats, round(seconds / repeats * 1e3, 3))
