"""Held-out evaluation of a training run: runs episodes of the learner on the eval split, writes ``eval.csv``.

:class:`HeldOutEvaluator` is the whole boundary with the trainer: it is built with the split and the training
env's kwargs, owns its (in-process) eval venv, takes the model at each evaluation and appends that step's rows
to ``eval.csv`` (columns :data:`EVAL_COLUMNS`). What an evaluation measures lives here and nowhere else.

**Bounded cost.** The mazes run 20,000-step episodes (the paper's limit), and an untrained agent's evaluation
episodes run to it, so an evaluation could cost more than the training between two of them. Each evaluation
therefore runs a fixed number of episodes (:class:`EvalProtocol`), each for at most ``episode_limit`` steps
(:data:`DEFAULT_EPISODE_LIMIT`, or the env's own limit where that is smaller): one evaluation never costs more
than ``episodes × episode_limit`` env steps. An episode the evaluation stopped at ``episode_limit`` before the
env ended it is *unfinished*; it counts as a failure at the env's full limit, as if it had timed out there.

**Metrics** (per goal; :func:`eval_rows`), all on the unshaped task reward:

* ``success_rate``: success within the env's full limit ``max_episode_steps``, unfinished episodes counted as
  failures (exact when ``n_unfinished`` is 0, a lower bound otherwise);
* ``success_tight``: success within ``tight_limit`` steps (:data:`DEFAULT_TIGHT_LIMIT`, about 10× the mazes'
  shortest paths): it does not saturate when success within 20,000 steps does;
* ``episode_length`` / ``episode_length_median``: mean and median length, unfinished episodes counted at
  ``max_episode_steps`` (so the mean is an upper bound when ``n_unfinished`` > 0);
* ``return``: mean unshaped return of the steps that ran;
* ``n_finished`` + ``n_unfinished`` = ``n_episodes``; finished episodes ended by the env (goal, another
  termination, or its own time limit).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from tolman.agents.rundir.files import atomic_write_csv
from tolman.agents.train.envs import EvalSplit, make_vec_env
from tolman.validation import positive_int

__all__ = ["DEFAULT_EPISODE_LIMIT", "DEFAULT_TIGHT_LIMIT", "EVAL_COLUMNS", "EvalProtocol", "HeldOutEvaluator",
           "env_episode_limit", "eval_protocol", "eval_rows", "evaluate"]

#: The first seven are the original columns (other code reads them); the rest came with 20,000-step episodes.
EVAL_COLUMNS = ("step", "split", "goal", "success_rate", "episode_length", "return", "n_episodes",
                "success_tight", "episode_length_median", "n_finished", "n_unfinished",
                "max_episode_steps", "episode_limit", "tight_limit")

#: Evaluation episodes stop here at the latest: 100× the cross maze's shortest paths, 10× the tight limit, and
#: a quarter of the paper's 20,000. With the mazes' 12 episodes an evaluation costs at most 60,000 env steps
#: (about a minute on 2 CPU cores), a trained agent's far less.
DEFAULT_EPISODE_LIMIT = 5_000

#: "Success within a tight limit": the cross maze's old episode limit, about 10× its shortest paths (45-49).
DEFAULT_TIGHT_LIMIT = 500

#: Eval envs run in-process; a few in parallel keep the LSTM batched without another worker pool.
_MAX_EVAL_ENVS = 4


def env_episode_limit(env_id: str, env_kwargs: dict[str, Any] | None = None) -> int | None:
    """The episode limit an env built with ``gym.make(env_id, **env_kwargs)`` gets: the ``max_episode_steps``
    kwarg (a ``gym.make`` argument, not an env kwarg) where given, else the registered one (None: no limit)."""
    given = (env_kwargs or {}).get("max_episode_steps")
    if given is not None:
        return positive_int("max_episode_steps", given)
    limit = gym.spec(env_id).max_episode_steps
    return None if limit is None else int(limit)


@dataclass(frozen=True)
class EvalProtocol:
    """How every evaluation of a run is done (recorded in the manifest as ``evaluation``).

    :ivar episodes: episodes per evaluation (whole goal cycles per lane for per-goal splits).
    :ivar lanes: eval envs run side by side.
    :ivar max_episode_steps: the env's full episode limit, the one training episodes get.
    :ivar episode_limit: the most steps an evaluation episode runs (≤ ``max_episode_steps``).
    :ivar tight_limit: the limit of ``success_tight`` (≤ ``episode_limit``).
    :ivar deterministic: greedy actions instead of sampled ones.
    """

    episodes: int
    lanes: int
    max_episode_steps: int
    episode_limit: int
    tight_limit: int
    deterministic: bool

    @property
    def step_budget(self) -> int:
        """The most env steps one evaluation can cost."""
        return self.episodes * self.episode_limit

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "step_budget": self.step_budget,
                "unfinished": "stopped at episode_limit before the env ended it; counted as a failure at "
                              "max_episode_steps"}


def eval_protocol(
    split: EvalSplit,
    max_episode_steps: int | None,
    episodes: int,
    *,
    deterministic: bool = False,
    episode_limit: int | None = None,
    tight_limit: int | None = None,
) -> EvalProtocol:
    """The :class:`EvalProtocol` of ``split`` for a run whose episodes end at ``max_episode_steps``.

    :param max_episode_steps: the run's episode limit, resolved once per run (:func:`env_episode_limit` of the
        training env); None: the env has none, so the evaluation's own limit is "the" limit.
    :param episodes: requested episodes per evaluation; per-goal splits round up to whole goal cycles per lane.
    :param episode_limit: evaluation episode limit (default :data:`DEFAULT_EPISODE_LIMIT`), capped at the env's.
    :param tight_limit: limit of ``success_tight`` (default :data:`DEFAULT_TIGHT_LIMIT`), capped likewise.
    :raises ValueError: a non-positive ``episodes``, ``episode_limit``, ``tight_limit`` or ``max_episode_steps``.
    """
    episodes = positive_int("episodes", episodes)
    cap = positive_int("episode_limit", DEFAULT_EPISODE_LIMIT if episode_limit is None else episode_limit)
    tight = positive_int("tight_limit", DEFAULT_TIGHT_LIMIT if tight_limit is None else tight_limit)
    # An env without a time limit has only the evaluation's: an episode stopped there timed out at "the" limit.
    full = cap if max_episode_steps is None else positive_int("max_episode_steps", max_episode_steps)
    cap = min(cap, full)
    lanes = min(_MAX_EVAL_ENVS, episodes)
    if split.per_goal:
        # CrossMaze's eval split cycles goals 0, 1, 2 per env: whole cycles give every goal equal episodes.
        episodes = lanes * 3 * math.ceil(episodes / (3 * lanes))
    else:
        episodes = lanes * math.ceil(episodes / lanes)
    return EvalProtocol(episodes, lanes, full, cap, min(tight, cap), bool(deterministic))


def evaluate(
    model: Any,
    venv: VecEnv,
    episodes: int,
    *,
    deterministic: bool = False,
    seed: int = 0,
    cut_at: int | None = None,
) -> list[dict[str, Any]]:
    """Run ``episodes`` episodes (rounded up to a multiple of ``venv.num_envs``) of ``model`` on ``venv``.

    Every env runs the same number of episodes, so short (e.g. failed-fast) episodes cannot crowd out long
    ones. The venv is reseeded each call: every evaluation of a run sees the same episodes. An episode's steps
    are bounded by the venv's own time limit. ``cut_at`` is that limit when the evaluation set it below the
    env's full one: an episode truncated there is ``unfinished`` (the env did not end it). Returns one dict per
    episode: ``goal`` (``info["goal_index"]``), ``success``, ``length`` (steps run), the unshaped ``return``,
    and ``unfinished``.

    Cost: the loop ends when the slowest env has run its episodes, stepping every env meanwhile, so it takes
    at most ``episodes × (the venv's episode limit)`` env steps.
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
                    truncated = bool(infos[i].get("TimeLimit.truncated", False))
                    results.append({
                        "goal": infos[i].get("goal_index"),
                        "success": bool(infos[i].get("is_success", False)),
                        "length": int(lengths[i]),
                        "return": float(returns[i]),
                        "unfinished": truncated and cut_at is not None and lengths[i] == cut_at,
                    })
                done_count[i] += 1
                returns[i] = 0.0
                lengths[i] = 0
        starts = dones
    return results


def _summary(step: int, split: str, goal: str, episodes: list[dict[str, Any]], limits: EvalProtocol) -> dict:
    full, tight = limits.max_episode_steps, limits.tight_limit
    unfinished = np.array([bool(e.get("unfinished", False)) for e in episodes])
    success = np.array([bool(e["success"]) for e in episodes]) & ~unfinished
    lengths = np.array([e["length"] for e in episodes], dtype=float)
    counted = np.where(unfinished, float(full), lengths)  # an unfinished episode: a failure at the full limit
    return {
        "step": step,
        "split": split,
        "goal": goal,
        "success_rate": round(float(success.mean()), 6),
        "episode_length": round(float(counted.mean()), 3),
        "return": round(float(np.mean([e["return"] for e in episodes])), 6),
        "n_episodes": len(episodes),
        "success_tight": round(float((success & (lengths <= tight)).mean()), 6),
        "episode_length_median": round(float(np.median(counted)), 3),
        "n_finished": int((~unfinished).sum()),
        "n_unfinished": int(unfinished.sum()),
        "max_episode_steps": full,
        "episode_limit": limits.episode_limit,
        "tight_limit": tight,
    }


def eval_rows(step: int, split: EvalSplit, results: list[dict[str, Any]], held_out: int | None,
              limits: EvalProtocol) -> list[dict]:
    """One row per goal (CrossMaze), then ``train`` / ``held_out`` goal groups, then ``all``."""
    rows = []
    if split.per_goal:
        goals = sorted({int(e["goal"]) for e in results if e["goal"] is not None})
        for goal in goals:
            rows.append(_summary(step, split.split, str(goal), [e for e in results if e["goal"] == goal], limits))
        if held_out is not None:
            trained = [e for e in results if e["goal"] != held_out]
            unseen = [e for e in results if e["goal"] == held_out]
            if trained:
                rows.append(_summary(step, split.split, "train", trained, limits))
            if unseen:
                rows.append(_summary(step, split.split, "held_out", unseen, limits))
    rows.append(_summary(step, split.split, "all", results, limits))
    return rows


class HeldOutEvaluator:
    """Evaluates a model on one held-out split and keeps ``eval.csv`` (one table, rewritten atomically).

    :param split: where to evaluate (:func:`tolman.agents.train.envs.eval_split_for`).
    :param env_kwargs: the training env's kwargs; the split's kwargs and ``reward="sparse"`` go on top (eval
        returns are unshaped whatever the schedule), and the eval envs' time limit is the protocol's
        ``episode_limit``.
    :param max_episode_steps: the run's episode limit (:func:`env_episode_limit`, resolved once by the trainer).
    :param episodes: episodes per evaluation (see :func:`eval_protocol` for the rounding).
    :param deterministic: greedy actions instead of sampled ones.
    :param seed: seed of the eval episodes (the same at every evaluation, so evaluations compare).
    :param csv_path: ``eval.csv``.
    :param rows: rows of earlier sessions of the run (already rewound to the resume point), kept in front.
    :param episode_limit: evaluation episode limit (default :data:`DEFAULT_EPISODE_LIMIT`).
    :param tight_limit: limit of ``success_tight`` (default :data:`DEFAULT_TIGHT_LIMIT`).
    :param held_out_goal: the goal the run never trains on (:meth:`tolman.spec.EvalSplit.held_out_goal`), for
        the ``train`` / ``held_out`` goal groups of a per-goal split; None: no such groups.
    """

    def __init__(
        self,
        split: EvalSplit,
        env_kwargs: dict[str, Any],
        *,
        max_episode_steps: int | None,
        episodes: int,
        deterministic: bool,
        seed: int,
        csv_path: Path,
        rows: Sequence[dict[str, Any]] = (),
        episode_limit: int | None = None,
        tight_limit: int | None = None,
        held_out_goal: int | None = None,
    ) -> None:
        self.split = split
        self.held_out_goal = held_out_goal if split.per_goal else None
        self.protocol = eval_protocol(split, max_episode_steps, episodes, deterministic=deterministic,
                                      episode_limit=episode_limit, tight_limit=tight_limit)
        self.env_kwargs = {**env_kwargs, **split.kwargs, "reward": "sparse",
                           "max_episode_steps": self.protocol.episode_limit}
        self.episodes = self.protocol.episodes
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
        limits = self.protocol
        cut_at = limits.episode_limit if limits.episode_limit < limits.max_episode_steps else None
        results = evaluate(model, venv, self.episodes, deterministic=self.deterministic, seed=self.seed,
                           cut_at=cut_at)
        self.rows.extend(eval_rows(step, self.split, results, self.held_out_goal, self.protocol))
        atomic_write_csv(self.csv_path, self.rows, EVAL_COLUMNS)

    def _eval_venv(self) -> VecEnv:
        if self._venv is None:  # built at the first evaluation: a run with eval_every=0 builds it only at the end
            self._venv = make_vec_env(self.split.env_id, self.env_kwargs, self.protocol.lanes, vec_env="dummy",
                                      monitor=False)
        return self._venv

    def close(self) -> None:
        """Close the eval venv (idempotent)."""
        if self._venv is not None:
            self._venv.close()
            self._venv = None
