"""What one held-out evaluation costs: the protocol every run had before version 2 against version 2.

Used by ``tolman bench eval`` (:mod:`tolman.agents.bench.cli`). One evaluation of an *untrained* model of a recipe
(its episodes run to the episode limit, as early in a run), or of a saved checkpoint (``--model``), on the env's
held-out split, exactly as the trainer
runs it (:meth:`~tolman.agents.train.evaluation.HeldOutEvaluator.run`, one torch thread as in rollouts), under
each setup of :data:`EVAL_SETUPS`:

* ``v1-all``: protocol version 1 (at most 4 lanes) with every lane stepped until the slowest is done: how every
  evaluation ran before;
* ``v1-skip``: version 1 with finished lanes no longer stepped: the very same episodes (checked), fewer env steps
  where the lanes' episodes differ in length;
* ``v2``: version 2, all episodes side by side (the mazes' 12 as 12 lanes of 1), finished lanes neither stepped
  nor forwarded: one policy forward serves up to 12 envs instead of 4, and only the lanes still running;
* ``v2-full``: version 2 with every lane's row in every forward (a finished lane's last observation again), as
  version 2 ran before it forwarded only the running lanes: the cost of the finished lanes' rows.

The setups alternate over ``rounds`` so that drifts of a shared machine hit all of them. Each row gives the ms of
the evaluation, the env steps actually stepped (counted at each env's ``step``), the policy forwards, the rows
they forwarded (every lane's in version 1; in ``v2`` the sum of the episodes' lengths) and the ms spent in them,
and its speed-up against the round's first setup.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.vec_env import DummyVecEnv

from tolman.agents.bench.train import ZeroCostEnv
from tolman.agents.train.envs import cpu_count, env_accepts, eval_split_for, learner_env_kwargs
from tolman.agents.train.evaluation import HeldOutEvaluator, ModelActor, env_episode_limit, eval_seed
from tolman.agents.train.recipes import load_recipe

__all__ = ["EVAL_SETUPS", "EvalCost", "measure_evaluations"]

#: label -> (protocol version, skip finished lanes, forward only the running lanes); the first is the baseline
#: of every ratio.
EVAL_SETUPS: dict[str, tuple[int, bool, bool]] = {
    "v1-all": (1, False, False), "v1-skip": (1, True, False), "v2": (2, True, True), "v2-full": (2, True, False)}


@dataclass
class EvalCost:
    """One timed evaluation."""

    env_id: str
    setup: str
    round: int
    version: int
    lanes: int
    episodes: int
    episode_limit: int
    env_steps: int  # env.step calls, every lane counted
    forwards: int  # policy forwards (one per venv step)
    rows_forwarded: int  # observations in them: every lane's per forward, or (v2) the running lanes' only
    ms_per_eval: float
    ms_in_forward: float
    ms_per_forward: float
    same_episodes: bool | None = None  # v1-skip: the episodes of v1-all of the same round
    speedup: float | None = None  # the round's first setup's ms / this one's


class _CountSteps(gym.Wrapper):
    """Counts the env steps that run (each renders a frame)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.steps = 0

    def step(self, action: Any) -> Any:
        self.steps += 1
        return self.env.step(action)


class _TimedActor(ModelActor):
    """The trainer's actor, counting and timing its forwards and the rows they forward."""

    def __init__(self, model: Any, deterministic: bool) -> None:
        super().__init__(model, deterministic)
        self.forwards = 0
        self.rows = 0
        self.seconds = 0.0

    def act(self, obs: Any, episode_start: np.ndarray, infos: Any, lanes: np.ndarray | None = None) -> Any:
        t0 = time.perf_counter()
        actions = super().act(obs, episode_start, infos, lanes=lanes)
        self.seconds += time.perf_counter() - t0
        self.forwards += 1
        self.rows += len(episode_start)
        return actions


def _untrained_model(env_id: str, recipe_name: str, kwargs: dict[str, Any], seed: int) -> Any:
    """The recipe's learner, fresh (built on a zero-cost env with the eval env's spaces)."""
    recipe = load_recipe(recipe_name, env_id)
    probe = gym.make(env_id, **kwargs)
    obs_space, act_space = probe.observation_space, probe.action_space
    probe.close()
    n_envs = int(recipe.n_envs or cpu_count())
    venv = DummyVecEnv([lambda: ZeroCostEnv(obs_space, act_space, 100) for _ in range(n_envs)])
    model = recipe.algo_class()(recipe.learner_policy(), venv, seed=seed, device="cpu", verbose=0,
                                policy_kwargs=recipe.resolved_policy_kwargs(), **recipe.learner_kwargs(n_envs))
    venv.close()
    return model


def _evaluator(env_id: str, kwargs: dict[str, Any], episodes: int, episode_limit: int, deterministic: bool,
               version: int) -> HeldOutEvaluator:
    split = eval_split_for(env_id)
    evaluator = HeldOutEvaluator(split, kwargs, max_episode_steps=env_episode_limit(env_id, kwargs),
                                 episodes=episodes, deterministic=deterministic, seed=eval_seed(0),
                                 csv_path=Path("unused-eval.csv"),  # run() writes nothing
                                 episode_limit=episode_limit, held_out_goal=split.held_out_goal(env_id, kwargs),
                                 version=version)
    venv = evaluator.venv
    venv.envs = [_CountSteps(env) for env in venv.envs]  # type: ignore[attr-defined]  (a DummyVecEnv)
    return evaluator


def _saved_model(path: Path, recipe_name: str, env_id: str) -> Any:
    """A saved model (a run's ``checkpoints/step_N.zip``) of the recipe's learner class."""
    if not Path(path).is_file():
        raise ValueError(f"--model: no such file {path}")
    return load_recipe(recipe_name, env_id).algo_class().load(str(path), device="cpu")


def measure_evaluations(env_id: str, recipe_name: str, *, setups: list[str], episode_limit: int,
                        episodes: int | None = None, rounds: int = 2, seed: int = 0, model_path: Path | None = None,
                        progress: bool = True) -> list[EvalCost]:
    """``rounds`` × one evaluation per setup (:data:`EVAL_SETUPS`, alternating), of one untrained model (or of
    ``model_path``, a checkpoint of a run of ``recipe_name``: a learning agent's episodes differ in length, which is
    where skipping finished lanes pays).

    :param env_id: the training env (``held_out_goal=2`` where it takes one); its spec's held-out split is measured.
    :param recipe_name: the recipe whose frame, policy and eval settings are used.
    :param setups: labels of :data:`EVAL_SETUPS`, the first the baseline of ``speedup``.
    :param episode_limit: the evaluation episode limit (the trainer's is 5,000; an untrained agent's episodes
        run to it, so it sets the bench's duration).
    :param episodes: episodes per evaluation (default: the recipe's).
    :raises ValueError: an unknown setup.
    """
    unknown = [s for s in setups if s not in EVAL_SETUPS]
    if unknown or not setups:
        raise ValueError(f"--setups must name some of {', '.join(EVAL_SETUPS)}, got {' '.join(setups) or 'none'}")
    recipe = load_recipe(recipe_name, env_id)
    kwargs = learner_env_kwargs(env_id, recipe.gamma, recipe.env_kwargs,
                                {"held_out_goal": 2} if env_accepts(env_id, "held_out_goal") else {})
    deterministic = bool(recipe.eval["deterministic"])
    episodes = int(episodes or recipe.eval["episodes"])
    threads = torch.get_num_threads()
    evaluators: dict[str, HeldOutEvaluator] = {}
    rows: list[EvalCost] = []
    try:
        torch.set_num_threads(1)  # as in rollouts, where the trainer evaluates
        for label in setups:
            evaluators[label] = _evaluator(env_id, kwargs, episodes, episode_limit, deterministic,
                                           EVAL_SETUPS[label][0])
        model = (_untrained_model(env_id, recipe_name, kwargs, seed) if model_path is None
                 else _saved_model(model_path, recipe_name, env_id))
        for round_index in range(rounds):
            episodes_of: dict[str, list[dict[str, Any]]] = {}
            for label in setups:
                row, episodes_of[label] = _measure_one(env_id, label, evaluators[label], model, deterministic,
                                                       round_index, seed)
                if label == "v1-skip" and "v1-all" in episodes_of:
                    row.same_episodes = episodes_of[label] == episodes_of["v1-all"]
                base = next(r for r in [*rows, row] if r.round == round_index)
                row.speedup = round(base.ms_per_eval / row.ms_per_eval, 3)
                rows.append(row)
                if progress:
                    print(f"  round {round_index} {label:>8}: {row.ms_per_eval:10.1f} ms per evaluation, "
                          f"{row.env_steps} env steps, {row.forwards} forwards of {row.lanes} lanes, "
                          f"{row.rows_forwarded} rows ({row.ms_in_forward:.1f} ms in them)", flush=True)
    finally:
        torch.set_num_threads(threads)
        for evaluator in evaluators.values():
            evaluator.close()
    return rows


def _measure_one(env_id: str, label: str, evaluator: HeldOutEvaluator, model: Any, deterministic: bool,
                 round_index: int, seed: int) -> tuple[EvalCost, list[dict[str, Any]]]:
    version, skip, compact = EVAL_SETUPS[label]
    actor = _TimedActor(model, deterministic)
    for env in evaluator.venv.envs:  # type: ignore[attr-defined]
        env.steps = 0
    torch.manual_seed(seed)  # the same sampled actions in every setup of a round
    t0 = time.perf_counter()
    episodes = evaluator.run(actor, skip_finished=skip, compact=compact)
    seconds = time.perf_counter() - t0
    protocol = evaluator.protocol
    row = EvalCost(env_id, label, round_index, version, protocol.lanes, protocol.episodes, protocol.episode_limit,
                   sum(env.steps for env in evaluator.venv.envs), actor.forwards,  # type: ignore[attr-defined]
                   actor.rows,
                   round(seconds * 1e3, 1), round(actor.seconds * 1e3, 1),
                   round(actor.seconds * 1e3 / max(actor.forwards, 1), 3))
    return row, episodes
