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

**What an evaluation costs** is its env steps (one render each) plus one batched policy forward per venv step.
:func:`run_episodes` steps only the lanes that still have episodes to run, so the env steps are the sum of the
episodes' lengths (not ``lanes ×`` the longest lane's), and protocol version 2 (:data:`EVAL_PROTOCOL_VERSION`)
runs all the episodes of an evaluation side by side (up to 12 lanes), so one forward serves up to 12 envs instead
of 4: a forward costs nearly the same for 12 observations as for 4 (``tolman bench eval``). Version 2 also forwards
only the lanes still running (``compact``), so the lane of one long episode no longer drags the finished lanes'
rows through every forward; :class:`ModelActor` keeps the recurrent state per lane. Version 1, that of every run
started before it, ran 4 lanes, every lane's row in every forward; a resumed run keeps the version its manifest
records (:func:`run_protocol_version`), so one ``eval.csv`` never mixes two.

**Metrics** (per goal; :func:`eval_rows`), all on the unshaped task reward:

* ``success_rate``: success within the env's full limit ``max_episode_steps``, unfinished episodes counted as
  failures (exact when ``n_unfinished`` is 0, a lower bound otherwise);
* ``success_tight``: success within ``tight_limit`` steps (:data:`DEFAULT_TIGHT_LIMIT`, about 10× the mazes'
  shortest paths): it does not saturate when success within 20,000 steps does;
* ``episode_length`` / ``episode_length_median``: mean and median length, unfinished episodes counted at
  ``max_episode_steps`` (so the mean is an upper bound when ``n_unfinished`` > 0);
* ``return``: mean unshaped return of the steps that ran;
* ``n_finished`` + ``n_unfinished`` = ``n_episodes``; finished episodes ended by the env (goal, another
  termination, or its own time limit);
* ``terminated_rate``: the share of episodes the env terminated (reached the goal or another terminal state), not
  truncated. In the object rooms that is the share that touched an object, so ``success_rate / terminated_rate``
  is the touch accuracy: about 0.5 for a policy that walks into whichever object it meets. Appended last (runs
  written before it leave it blank in their older rows).
"""

from __future__ import annotations

import inspect
import math
import sys
from collections import Counter
from collections.abc import Mapping, Sequence
from copy import deepcopy
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from tolman.agents.rundir.files import atomic_write_csv
from tolman.agents.train.envs import EvalSplit, eval_split_for, make_vec_env
from tolman.mazes.cross_maze import EVAL_GOAL_OFFSET  # the reset option of a per-goal split's envs
from tolman.validation import positive_int
from tolman.wrappers import RewardWrapperSpec

__all__ = ["DEFAULT_EPISODE_LIMIT", "DEFAULT_TIGHT_LIMIT", "EVAL_COLUMNS", "EVAL_GOAL_OFFSET", "EVAL_PROTOCOL_VERSION",
           "EVAL_SEED_OFFSET", "Actor", "EvalProtocol", "HeldOutEvaluator", "ModelActor", "env_episode_limit",
           "eval_protocol", "eval_rows", "eval_seed", "evaluate", "run_episodes", "run_protocol_version"]

#: The first seven are the original columns (other code reads them); the rest came with 20,000-step episodes.
EVAL_COLUMNS = ("step", "split", "goal", "success_rate", "episode_length", "return", "n_episodes",
                "success_tight", "episode_length_median", "n_finished", "n_unfinished",
                "max_episode_steps", "episode_limit", "tight_limit", "terminated_rate")

#: Evaluation episodes stop here at the latest: 100× the cross maze's shortest paths, 10× the tight limit, and
#: a quarter of the paper's 20,000. With the mazes' 12 episodes an evaluation costs at most 60,000 env steps
#: (1-2 ms each on 2 CPU cores, plus a policy forward per step of the lanes: minutes; ``tolman bench eval``
#: times one), a trained agent's far less.
DEFAULT_EPISODE_LIMIT = 5_000

#: "Success within a tight limit": the cross maze's old episode limit, about 10× its shortest paths (45-49).
DEFAULT_TIGHT_LIMIT = 500

#: The protocol a new run gets. 1: at most 4 lanes, every lane's goal cycle starting at goal 0 (every run
#: started before version 2). 2: all episodes side by side, up to :data:`_MAX_EVAL_ENVS` lanes; per-goal
#: splits start lane ``i`` at goal ``i % 3`` (reset option :data:`EVAL_GOAL_OFFSET`).
EVAL_PROTOCOL_VERSION = 2

#: Eval envs run in-process, side by side, so one batched policy forward serves all of them: a forward costs
#: about as much for 12 observations as for 4, and more than an env step (``tolman bench eval``).
_MAX_EVAL_ENVS = 12

#: Version 1's lanes: what every run started before version 2 recorded (``evaluation.lanes`` ≤ 4).
_V1_MAX_EVAL_ENVS = 4

#: A run of seed ``s`` evaluates on episodes of seed ``s + EVAL_SEED_OFFSET`` (:func:`eval_seed`): never the
#: training episodes' seeds, and the same at every evaluation of the run.
EVAL_SEED_OFFSET = 1_000_003


def eval_seed(run_seed: int) -> int:
    """The seed of the evaluation episodes of a run of seed ``run_seed`` (the trainer's and ``tolman evaluate``'s)."""
    return int(run_seed) + EVAL_SEED_OFFSET


def run_protocol_version(manifest: Mapping[str, Any] | None) -> int:
    """The evaluation protocol version of the run whose manifest is ``manifest``: the ``version`` its
    ``evaluation`` records, 1 where it records none (every run started before version 2), and
    :data:`EVAL_PROTOCOL_VERSION` for no manifest (a new run).

    :raises ValueError: a version this tolman does not know (a run of a newer tolman, say).
    """
    if manifest is None:
        return EVAL_PROTOCOL_VERSION
    evaluation = manifest.get("evaluation")
    recorded = evaluation.get("version", 1) if isinstance(evaluation, Mapping) else 1
    return _check_version(recorded, "the manifest's evaluation.version")


def _check_version(version: Any, name: str = "version") -> int:
    if isinstance(version, bool) or not isinstance(version, int | np.integer) or \
            not 1 <= int(version) <= EVAL_PROTOCOL_VERSION:
        raise ValueError(f"{name} must be an evaluation protocol version of this tolman (1 to "
                         f"{EVAL_PROTOCOL_VERSION}), got {version!r}")
    return int(version)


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

    :ivar episodes: episodes per evaluation, the same number on every lane (per-goal splits: the same number
        per goal).
    :ivar lanes: eval envs run side by side.
    :ivar max_episode_steps: the env's full episode limit, the one training episodes get.
    :ivar episode_limit: the most steps an evaluation episode runs (≤ ``max_episode_steps``).
    :ivar tight_limit: the limit of ``success_tight`` (≤ ``episode_limit``).
    :ivar deterministic: greedy actions instead of sampled ones.
    :ivar version: how lanes and goals are laid out (:data:`EVAL_PROTOCOL_VERSION`); it decides which episodes
        run, so a run keeps its version across resumes.
    """

    episodes: int
    lanes: int
    max_episode_steps: int
    episode_limit: int
    tight_limit: int
    deterministic: bool
    version: int

    @property
    def goal_offsets(self) -> list[int] | None:
        """Per lane, the goal a per-goal split's first episode gets (version 2: lane ``i`` starts at goal
        ``i % 3``); None where the env's own cycle starts every lane at goal 0 (version 1)."""
        return [i % 3 for i in range(self.lanes)] if self.version >= 2 else None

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
    version: int = EVAL_PROTOCOL_VERSION,
) -> EvalProtocol:
    """The :class:`EvalProtocol` of ``split`` for a run whose episodes end at ``max_episode_steps``.

    :param max_episode_steps: the run's episode limit, resolved once per run (:func:`env_episode_limit` of the
        training env); None: the env has none, so the evaluation's own limit is "the" limit.
    :param episodes: requested episodes per evaluation, rounded up so that every lane runs as many (and, for
        per-goal splits, every goal gets as many): see :func:`_lanes`.
    :param episode_limit: evaluation episode limit (default :data:`DEFAULT_EPISODE_LIMIT`), capped at the env's.
    :param tight_limit: limit of ``success_tight`` (default :data:`DEFAULT_TIGHT_LIMIT`), capped likewise.
    :param version: the protocol version (default :data:`EVAL_PROTOCOL_VERSION`; a resumed run's own:
        :func:`run_protocol_version`).
    :raises ValueError: a non-positive ``episodes``, ``episode_limit``, ``tight_limit`` or ``max_episode_steps``,
        or an unknown ``version``.
    """
    episodes = positive_int("episodes", episodes)
    version = _check_version(version)
    cap = positive_int("episode_limit", DEFAULT_EPISODE_LIMIT if episode_limit is None else episode_limit)
    tight = positive_int("tight_limit", DEFAULT_TIGHT_LIMIT if tight_limit is None else tight_limit)
    # An env without a time limit has only the evaluation's: an episode stopped there timed out at "the" limit.
    full = cap if max_episode_steps is None else positive_int("max_episode_steps", max_episode_steps)
    cap = min(cap, full)
    lanes, episodes = _lanes(episodes, split.per_goal, version)
    return EvalProtocol(episodes, lanes, full, cap, min(tight, cap), bool(deterministic), version)


def _lanes(episodes: int, per_goal: bool, version: int) -> tuple[int, int]:
    """``(lanes, episodes)`` for ``episodes`` requested: every lane runs ``episodes / lanes`` of them.

    Version 1: ``min(4, episodes)`` lanes; a per-goal split runs whole goal cycles (0, 1, 2) per lane. Version 2:
    as few episodes per lane as :data:`_MAX_EVAL_ENVS` lanes allow, then as few lanes as hold them; a per-goal
    split takes a multiple of 3 lanes, lane ``i`` starting at goal ``i % 3``, so each round of episodes is
    balanced (12 requested: 12 lanes of 1; 40: 10 lanes of 4, a per-goal split's 12 lanes of 4).
    """
    if version == 1:
        lanes = min(_V1_MAX_EVAL_ENVS, episodes)
        cycle = 3 if per_goal else 1  # CrossMaze's eval split cycles goals 0, 1, 2 per env from goal 0
        return lanes, lanes * cycle * math.ceil(episodes / (cycle * lanes))
    per_lane = math.ceil(episodes / _MAX_EVAL_ENVS)
    group = 3 if per_goal else 1
    lanes = group * math.ceil(episodes / (group * per_lane))
    return lanes, lanes * per_lane


class Actor(Protocol):
    """What an evaluation runs: one batched decision per venv step.

    ``act`` gets the observations of the lanes it is to act for, one row per lane, which of them start a new
    episode with it, and each lane's latest info (its reset info at an episode's start, else the info of the step
    that led to the observation); it returns one action per row. Recurrent state is the actor's own.

    ``lanes`` says which lanes the rows are for (ascending lane indices): protocol version 2 forwards only the
    lanes that still have episodes to run (:func:`run_episodes`' ``compact``), so a lane's state must be kept per
    lane and left alone while it has no row. None: one row per lane, in lane order. An actor whose ``act`` takes
    no ``lanes`` parameter (an actor of one's own written before it) still works: it gets every lane's row at every
    step, a finished lane's last observation again, as in version 1.
    """

    def act(self, obs: Any, episode_start: np.ndarray, infos: Sequence[dict[str, Any]],
            lanes: np.ndarray | None = None) -> Any: ...


class ModelActor:
    """An SB3 model (``model.predict``) as an :class:`Actor`; its recurrent state is carried between steps and
    reset by ``episode_start``, as ``RecurrentPPO.predict`` expects. A feed-forward model (SB3's ``PPO``) takes the
    same call and returns ``None`` as its state, so one actor serves both.

    The state is kept for every lane (``RecurrentPPO``'s tuple of ``(n_layers, lanes, hidden)`` arrays): a call for
    some ``lanes`` predicts from their rows of it and writes back only those rows, so the state of a lane without a
    row (finished, in a compact evaluation) stays as it was.
    """

    def __init__(self, model: Any, deterministic: bool = False) -> None:
        self.model = model
        self.deterministic = bool(deterministic)
        self.state: Any = None

    def act(self, obs: Any, episode_start: np.ndarray, infos: Sequence[dict[str, Any]],
            lanes: np.ndarray | None = None) -> Any:
        if lanes is None:  # every lane in order: the call of version 1, kept exactly as it was
            actions, self.state = self.model.predict(obs, state=self.state, episode_start=episode_start,
                                                     deterministic=self.deterministic)
            return actions
        rows = np.asarray(lanes, dtype=np.intp)
        # No state yet: predict gives these rows zeros, what a lane that has never been forwarded has.
        state = None if self.state is None else tuple(s[:, rows] for s in self.state)
        actions, state = self.model.predict(obs, state=state, episode_start=episode_start,
                                            deterministic=self.deterministic)
        if state is not None:  # None: a feed-forward model
            self.state = _write_rows(self.state, state, rows)
        return actions


def _write_rows(full: tuple[np.ndarray, ...] | None, rows_state: tuple[np.ndarray, ...],
                rows: np.ndarray) -> tuple[np.ndarray, ...]:
    """``full`` (one recurrent state per lane along axis 1; None: none yet) with ``rows``' states set to
    ``rows_state``'s; a lane it does not hold yet is added as zeros, the state of a lane never forwarded."""
    width = int(rows.max()) + 1
    parts = []
    for i, part in enumerate(rows_state):
        have = part[:, :0] if full is None else full[i]
        if have.shape[1] < width:
            pad = np.zeros((have.shape[0], width - have.shape[1], *have.shape[2:]), dtype=have.dtype)
            have = np.concatenate([have, pad], axis=1)
        have[:, rows] = part
        parts.append(have)
    return tuple(parts)


def evaluate(
    model: Any,
    venv: VecEnv,
    episodes: int,
    *,
    deterministic: bool = False,
    seed: int = 0,
    cut_at: int | None = None,
    reset_options: Sequence[dict[str, Any]] | None = None,
) -> list[dict[str, Any]]:
    """:func:`run_episodes` of an SB3 ``model`` (:class:`ModelActor`)."""
    return run_episodes(ModelActor(model, deterministic), venv, episodes, seed=seed, cut_at=cut_at,
                        reset_options=reset_options)


def run_episodes(
    actor: Actor,
    venv: VecEnv,
    episodes: int,
    *,
    seed: int = 0,
    cut_at: int | None = None,
    reset_options: Sequence[dict[str, Any]] | None = None,
    skip_finished: bool = True,
    compact: bool = False,
) -> list[dict[str, Any]]:
    """Run ``episodes`` episodes (rounded up to a multiple of ``venv.num_envs``) of ``actor`` on ``venv``.

    Every env runs the same number of episodes, so short (e.g. failed-fast) episodes cannot crowd out long
    ones. The venv is reseeded each call: every evaluation of a run sees the same episodes. An episode's steps
    are bounded by the venv's own time limit. ``cut_at`` is that limit when the evaluation set it below the
    env's full one: an episode truncated there is ``unfinished`` (the env did not end it). ``reset_options``: one
    ``options`` dict per env for the seeded reset that starts the call (SB3's ``VecEnv.set_options``); None:
    none. Returns one dict per episode: ``goal`` (``info["goal_index"]``), ``success``, ``length`` (steps run),
    the unshaped ``return``, ``unfinished`` and ``terminated`` (the env ended it by termination, not truncation).

    Cost: a lane (env) that has run its episodes is not stepped again where the venv is a ``DummyVecEnv``, whose
    envs step one by one (:func:`_step_lanes`; any other VecEnv steps all lanes until the slowest is done), so
    the call costs the sum of its episodes' lengths in env steps, at most ``episodes ×`` the venv's limit.
    ``skip_finished=False`` steps every lane until the slowest is done, as evaluations did before (``tolman bench
    eval`` times both).

    What the actor gets: ``compact=False`` (protocol version 1), one observation per lane at every step, a finished
    lane's last one again with ``episode_start`` False, its action dropped. So the batch keeps its size, sampled
    actions draw the same random numbers as when every lane was stepped, and each episode is the one it was then.
    ``compact=True`` (version 2): only the running lanes' rows, with ``lanes=`` their indices (:class:`Actor`), so
    the forwards cost the sum of the episodes' lengths in rows too; an actor whose ``act`` takes no ``lanes`` gets
    the full batch as with ``compact=False``. Sampled actions then draw per running row, so a lane's episode after
    another lane finished is not the one of the full batch (it is where the actor's randomness is its lanes' own).
    A finished lane that the venv still steps (not a plain ``DummyVecEnv``) repeats its last action.
    """
    n = venv.num_envs
    per_env = max(1, math.ceil(episodes / n))
    if reset_options is not None:
        if len(reset_options) != n:
            raise ValueError(f"reset_options must hold one dict per env ({n}), got {len(reset_options)}")
        venv.set_options([dict(o) for o in reset_options])
    venv.seed(seed)
    obs = venv.reset()
    last_infos: list[dict[str, Any]] = list(getattr(venv, "reset_infos", None) or [{} for _ in range(n)])
    starts = np.ones((n,), dtype=bool)
    done_count = np.zeros(n, dtype=int)
    returns = np.zeros(n)
    lengths = np.zeros(n, dtype=int)
    results: list[dict[str, Any]] = []
    alone = skip_finished and _steps_lanes_alone(venv)
    by_lane = compact and _takes_lanes(actor)
    actions: Any = None
    while (running := done_count < per_env).any():
        if by_lane and not running.all():  # never the first step (every lane runs then): actions holds every lane's
            rows = np.flatnonzero(running)
            # A finished lane keeps its last action, for a venv that steps it anyway.
            actions[rows] = actor.act(_rows_of(obs, rows), starts[rows], [last_infos[i] for i in rows], lanes=rows)
        else:
            actions = actor.act(obs, starts, last_infos)
            if by_lane:  # written into by the compact calls: a copy, not the actor's own buffer
                actions = np.array(actions)
        if alone:
            obs, dones, infos = _step_lanes(venv, actions, running, last=done_count == per_env - 1)
        else:
            obs, _, dones, infos = venv.step(actions)
        reset_infos = getattr(venv, "reset_infos", None)
        for i in np.flatnonzero(running):
            returns[i] += float(infos[i].get("sparse_reward", 0.0))
            lengths[i] += 1
            if dones[i]:
                truncated = bool(infos[i].get("TimeLimit.truncated", False))
                results.append({
                    "goal": infos[i].get("goal_index"),
                    "success": bool(infos[i].get("is_success", False)),
                    "length": int(lengths[i]),
                    "return": float(returns[i]),
                    "unfinished": truncated and cut_at is not None and lengths[i] == cut_at,
                    "terminated": not truncated,
                })
                done_count[i] += 1
                returns[i] = 0.0
                lengths[i] = 0
            # The observation of a lane that starts an episode is that episode's first: its info is the reset's.
            restarted = dones[i] and done_count[i] < per_env
            last_infos[i] = reset_infos[i] if restarted and reset_infos else infos[i]
        # A finished lane starts nothing: the actor keeps its state, and its actions are dropped.
        starts = np.asarray(dones, dtype=bool) & (done_count < per_env)
    return results


def _takes_lanes(actor: Actor) -> bool:
    """Whether ``actor.act`` takes ``lanes`` (by name): else it is given the full batch (:class:`Actor`)."""
    try:
        param = inspect.signature(actor.act).parameters.get("lanes")
    except (TypeError, ValueError):  # a callable without a signature: assume the old interface
        return False
    return param is not None and param.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD,
                                                inspect.Parameter.KEYWORD_ONLY)


def _rows_of(obs: Any, rows: np.ndarray) -> Any:
    """The batch ``obs`` (an array, or SB3's dict or tuple of arrays for dict and tuple spaces) at ``rows``."""
    if isinstance(obs, dict):
        return {k: v[rows] for k, v in obs.items()}
    if isinstance(obs, tuple):
        return tuple(v[rows] for v in obs)
    return obs[rows]


def _steps_lanes_alone(venv: VecEnv) -> bool:
    """Whether :func:`_step_lanes` may step ``venv``: a ``DummyVecEnv`` whose ``step_wait`` is SB3's own (the
    semantics it replicates)."""
    return isinstance(venv, DummyVecEnv) and type(venv).step_wait is DummyVecEnv.step_wait


def _step_lanes(
    venv: DummyVecEnv, actions: Any, active: np.ndarray, last: np.ndarray,
) -> tuple[Any, np.ndarray, list[dict[str, Any]]]:
    """One ``venv.step(actions)`` of the ``active`` envs only, as SB3's ``DummyVecEnv.step_wait`` steps each env.

    An active env's step is SB3's: ``done = terminated or truncated``, ``info["TimeLimit.truncated"] = truncated
    and not terminated``; on done ``info["terminal_observation"]`` and an auto-reset, its info in
    ``venv.reset_infos``, except where ``last`` says that episode was the env's last of the call: a finished
    lane is not stepped again, so its reset (a render) would be wasted, and the next call reseeds and resets
    every env anyway. An inactive env is not touched: its observation in the batch stays what it was, its done
    is False and its info empty. Returns ``(obs, dones, infos)``.
    """
    n = venv.num_envs
    dones = np.zeros(n, dtype=bool)
    for i in np.flatnonzero(active):
        obs, venv.buf_rews[i], terminated, truncated, info = venv.envs[i].step(actions[i])
        dones[i] = terminated or truncated
        info["TimeLimit.truncated"] = truncated and not terminated
        if dones[i]:
            info["terminal_observation"] = obs
            if not last[i]:
                obs, venv.reset_infos[i] = venv.envs[i].reset()
        venv.buf_infos[i] = info
        venv._save_obs(i, obs)
    venv.buf_dones[:] = dones
    infos = [deepcopy(venv.buf_infos[i]) if active[i] else {} for i in range(n)]
    return venv._obs_from_buf(), dones, infos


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
        "terminated_rate": round(float(np.mean([bool(e.get("terminated", False)) for e in episodes])), 6),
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
    :param wrapper: the run's :class:`tolman.wrappers.RewardSchedule` (``--potential``), around the eval envs too
        (in ``sparse`` mode: its ``sparse_reward`` and ``is_success`` are what is measured); None: none.
    :param version: the protocol version (:func:`eval_protocol`): :data:`EVAL_PROTOCOL_VERSION` for a new run,
        a resumed run's own (:func:`run_protocol_version`).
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
        wrapper: RewardWrapperSpec | None = None,
        version: int = EVAL_PROTOCOL_VERSION,
    ) -> None:
        self.split = split
        self.wrapper = wrapper
        self.max_episode_steps = max_episode_steps  # the run's limit; the manifest records this very value
        self.held_out_goal = held_out_goal if split.per_goal else None
        self.protocol = eval_protocol(split, max_episode_steps, episodes, deterministic=deterministic,
                                      episode_limit=episode_limit, tight_limit=tight_limit, version=version)
        self.env_kwargs = {**env_kwargs, **split.kwargs, "reward": "sparse",
                           "max_episode_steps": self.protocol.episode_limit}
        self.episodes = self.protocol.episodes
        self.deterministic = bool(deterministic)
        self.seed = int(seed)
        self.csv_path = Path(csv_path)
        self.rows: list[dict[str, Any]] = list(rows)
        self._venv: VecEnv | None = None

    @classmethod
    def for_run(
        cls,
        env_id: str,
        env_kwargs: dict[str, Any],
        *,
        episodes: int,
        deterministic: bool,
        run_seed: int,
        csv_path: Path,
        rows: Sequence[dict[str, Any]] = (),
        wrapper: RewardWrapperSpec | None = None,
        version: int = EVAL_PROTOCOL_VERSION,
        episode_limit: int | None = None,
    ) -> HeldOutEvaluator:
        """The evaluator of a run on the registered ``env_id`` with training ``env_kwargs``: the spec's held-out
        split (:func:`~tolman.agents.train.envs.eval_split_for`), the run's episode limit
        (:func:`env_episode_limit`), its held-out goal, the episodes of :func:`eval_seed` of ``run_seed``, and
        protocol ``version`` (:func:`run_protocol_version` of the run's manifest) and ``episode_limit`` (None:
        :data:`DEFAULT_EPISODE_LIMIT`); warns when the env has no held-out split."""
        split = eval_split_for(env_id)
        if split.split == "train":  # resolved, so env_id is filled in: the label says it
            print(f"tolman: warning: {env_id} has no held-out eval split; evaluating on the training env "
                  "(recorded as eval_env.eval_on_training_env in the manifest)", file=sys.stderr)
        return cls(split, env_kwargs, max_episode_steps=env_episode_limit(env_id, env_kwargs), episodes=episodes,
                   deterministic=deterministic, seed=eval_seed(run_seed), csv_path=csv_path, rows=rows,
                   held_out_goal=split.held_out_goal(env_id, env_kwargs), wrapper=wrapper, version=version,
                   episode_limit=episode_limit)

    def has_step(self, step: int) -> bool:
        """Whether ``eval.csv`` already holds an evaluation at ``step``."""
        return any(int(r["step"]) == step for r in self.rows)

    def evaluate(self, model: Any) -> None:
        """Evaluate ``model`` at its ``num_timesteps`` (once per step) and rewrite ``eval.csv``."""
        step = int(model.num_timesteps)
        if self.has_step(step):
            return
        self.rows.extend(self.measure(step, ModelActor(model, self.deterministic)))
        atomic_write_csv(self.csv_path, self.rows, EVAL_COLUMNS)

    def measure(self, step: int, actor: Actor) -> list[dict[str, Any]]:
        """One evaluation of ``actor`` under the protocol: the eval.csv rows of ``step`` (:func:`eval_rows`),
        not kept or written. ``tolman evaluate`` runs an agent it did not train through this, the trainer
        through :meth:`evaluate`."""
        return eval_rows(step, self.split, self.run(actor), self.held_out_goal, self.protocol)

    def run(self, actor: Actor, *, skip_finished: bool = True, compact: bool | None = None) -> list[dict[str, Any]]:
        """The episodes of one evaluation of ``actor`` (:func:`run_episodes`' dicts), each goal of a per-goal
        split given equal episodes. ``skip_finished=False``: every lane stepped to the end (``tolman bench eval``).
        ``compact``: forward only the running lanes (:func:`run_episodes`); None: the protocol's way, from version
        2 on (version 1's episodes need the full batch). The trainer and ``tolman evaluate`` both take the default.

        :raises ValueError: a per-goal split whose env did not give the goals equal episodes (it ignores the reset
            option :data:`EVAL_GOAL_OFFSET`).
        """
        limits = self.protocol
        cut_at = limits.episode_limit if limits.episode_limit < limits.max_episode_steps else None
        if compact is None:
            compact = self.protocol.version >= 2
        results = run_episodes(actor, self._eval_venv(), self.episodes, seed=self.seed, cut_at=cut_at,
                               reset_options=self._reset_options(), skip_finished=skip_finished, compact=compact)
        self._check_goals(results)
        return results

    def _reset_options(self) -> list[dict[str, Any]] | None:
        offsets = self.protocol.goal_offsets if self.split.per_goal else None
        return None if offsets is None else [{EVAL_GOAL_OFFSET: g} for g in offsets]

    def _check_goals(self, results: list[dict[str, Any]]) -> None:
        """A per-goal split's goals 0, 1, 2 got equal episodes: the per-goal rows compare only then, and an env
        that ignores :data:`EVAL_GOAL_OFFSET` (a per-goal split of one's own) would silently skew them."""
        if not self.split.per_goal:
            return
        counts = Counter(e["goal"] for e in results)
        if set(counts) != {0, 1, 2} or len(set(counts.values())) != 1:
            raise ValueError(
                f"the per-goal eval split of {self.split.env_id} gave episodes per goal {dict(counts)}, not "
                f"equal numbers of goals 0, 1 and 2: its eval envs must cycle goals 0, 1, 2 from a seeded "
                f"reset, starting at the reset option {EVAL_GOAL_OFFSET!r} (as CrossMaze's split='eval' does)")

    @property
    def venv(self) -> VecEnv:
        """The eval venv (``protocol.lanes`` in-process envs), built at first use."""
        return self._eval_venv()

    def _eval_venv(self) -> VecEnv:
        if self._venv is None:  # built at the first evaluation: a run with eval_every=0 builds it only at the end
            self._venv = make_vec_env(self.split.env_id, self.env_kwargs, self.protocol.lanes, vec_env="dummy",
                                      monitor=False, wrapper=self.wrapper)
        return self._venv

    def close(self) -> None:
        """Close the eval venv (idempotent)."""
        if self._venv is not None:
            self._venv.close()
            self._venv = None
