"""Held-out evaluation of a training run: runs episodes of the learner on the eval split, writes ``eval.csv``.

:class:`HeldOutEvaluator` is the whole boundary with the trainer: it is built with the split and the training
env's kwargs, owns its (in-process) eval venv, takes the model at each evaluation and appends that step's rows
to ``eval.csv`` (columns :data:`EVAL_COLUMNS`). What an evaluation measures lives here and nowhere else.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from tolman.agents.envs import EvalSplit, make_vec_env
from tolman.agents.runfiles import atomic_write_csv

__all__ = ["EVAL_COLUMNS", "HeldOutEvaluator", "eval_rows", "evaluate"]

EVAL_COLUMNS = ("step", "split", "goal", "success_rate", "episode_length", "return", "n_episodes")

#: Eval envs run in-process; a few in parallel keep the LSTM batched without another worker pool.
_MAX_EVAL_ENVS = 4


def evaluate(
    model: Any,
    venv: VecEnv,
    episodes: int,
    *,
    deterministic: bool = False,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Run ``episodes`` episodes (rounded up to a multiple of ``venv.num_envs``) of ``model`` on ``venv``.

    Every env runs the same number of episodes, so short (e.g. failed-fast) episodes cannot crowd out long
    ones. The venv is reseeded each call: every evaluation of a run sees the same episodes. Returns one dict
    per episode: ``goal`` (``info["goal_index"]``), ``success``, ``length`` and the unshaped ``return``.
    """
    n = venv.num_envs
    per_env = max(1, math.ceil(episodes / n))
    venv.seed(seed)
    obs = venv.reset()
    states = None
    starts = np.ones((n,), dtype=bool)
    done_count = np.zeros(n, dtype=int)
    returns = np.zeros(n)
    lengths = np.zeros(n, dtype=int)
    results: list[dict[str, Any]] = []
    while (done_count < per_env).any():
        actions, states = model.predict(obs, state=states, episode_start=starts, deterministic=deterministic)
        obs, _, dones, infos = venv.step(actions)
        for i in range(n):
            returns[i] += float(infos[i].get("sparse_reward", 0.0))
            lengths[i] += 1
            if dones[i]:
                if done_count[i] < per_env:
                    results.append({
                        "goal": infos[i].get("goal_index"),
                        "success": bool(infos[i].get("is_success", False)),
                        "length": int(lengths[i]),
                        "return": float(returns[i]),
                    })
                done_count[i] += 1
                returns[i] = 0.0
                lengths[i] = 0
        starts = dones
    return results


def _summary(step: int, split: str, goal: str, episodes: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "step": step,
        "split": split,
        "goal": goal,
        "success_rate": round(float(np.mean([e["success"] for e in episodes])), 6),
        "episode_length": round(float(np.mean([e["length"] for e in episodes])), 3),
        "return": round(float(np.mean([e["return"] for e in episodes])), 6),
        "n_episodes": len(episodes),
    }


def eval_rows(step: int, split: EvalSplit, results: list[dict[str, Any]], held_out: int | None) -> list[dict]:
    """One row per goal (CrossMaze), then ``train`` / ``held_out`` goal groups, then ``all``."""
    rows = []
    if split.per_goal:
        goals = sorted({int(e["goal"]) for e in results if e["goal"] is not None})
        for goal in goals:
            rows.append(_summary(step, split.split, str(goal), [e for e in results if e["goal"] == goal]))
        if held_out is not None:
            trained = [e for e in results if e["goal"] != held_out]
            unseen = [e for e in results if e["goal"] == held_out]
            if trained:
                rows.append(_summary(step, split.split, "train", trained))
            if unseen:
                rows.append(_summary(step, split.split, "held_out", unseen))
    rows.append(_summary(step, split.split, "all", results))
    return rows


class HeldOutEvaluator:
    """Evaluates a model on one held-out split and keeps ``eval.csv`` (one table, rewritten atomically).

    :param split: where to evaluate (:func:`tolman.agents.envs.eval_split_for`).
    :param env_kwargs: the training env's kwargs; the split's kwargs and ``reward="sparse"`` go on top (eval
        returns are unshaped whatever the schedule).
    :param episodes: episodes per evaluation.
    :param deterministic: greedy actions instead of sampled ones.
    :param seed: seed of the eval episodes (the same at every evaluation, so evaluations compare).
    :param csv_path: ``eval.csv``.
    :param rows: rows of earlier sessions of the run (already rewound to the resume point), kept in front.
    """

    def __init__(
        self,
        split: EvalSplit,
        env_kwargs: dict[str, Any],
        *,
        episodes: int,
        deterministic: bool,
        seed: int,
        csv_path: Path,
        rows: Sequence[dict[str, Any]] = (),
    ) -> None:
        self.split = split
        self.env_kwargs = {**env_kwargs, **split.kwargs, "reward": "sparse"}
        self.episodes = int(episodes)
        self.deterministic = bool(deterministic)
        self.seed = int(seed)
        self.csv_path = Path(csv_path)
        self.rows: list[dict[str, Any]] = list(rows)
        self._venv: VecEnv | None = None

    def has_step(self, step: int) -> bool:
        """Whether ``eval.csv`` already holds an evaluation at ``step``."""
        return any(int(r["step"]) == step for r in self.rows)

    def evaluate(self, model: Any) -> None:
        """Evaluate ``model`` at its ``num_timesteps`` (once per step) and rewrite ``eval.csv``."""
        step = int(model.num_timesteps)
        if self.has_step(step):
            return
        venv = self._eval_venv()
        episodes = self.episodes
        if self.split.per_goal:
            # CrossMaze's eval split cycles goals 0, 1, 2 per env: whole cycles give every goal equal episodes.
            per_env = 3 * math.ceil(episodes / (3 * venv.num_envs))
            episodes = per_env * venv.num_envs
        results = evaluate(model, venv, episodes, deterministic=self.deterministic, seed=self.seed)
        self.rows.extend(eval_rows(step, self.split, results, self._held_out_goal()))
        atomic_write_csv(self.csv_path, self.rows, EVAL_COLUMNS)

    def _eval_venv(self) -> VecEnv:
        if self._venv is None:  # built at the first evaluation: a run with eval_every=0 builds it only at the end
            n = min(_MAX_EVAL_ENVS, self.episodes)
            self._venv = make_vec_env(self.split.env_id, self.env_kwargs, n, vec_env="dummy", monitor=False)
        return self._venv

    def _held_out_goal(self) -> int | None:
        if not self.split.per_goal or self._venv is None:
            return None
        try:
            return int(self._venv.get_attr("held_out_goal", indices=[0])[0])
        except (AttributeError, TypeError, ValueError):
            return None

    def close(self) -> None:
        """Close the eval venv (idempotent)."""
        if self._venv is not None:
            self._venv.close()
            self._venv = None
