"""Training steps/s of a recipe, end to end on the real env and on a zero-cost env (the learner's ceiling).

Used by ``tolman bench train`` (:mod:`tolman.agents.bench.cli`, which only parses arguments so that
``tolman --help`` never imports torch). A measurement runs the recipe exactly as the trainer does: its learner
class (:meth:`~tolman.agents.train.recipes.Recipe.algo_class`) and its torch threads per phase
(:class:`~tolman.agents.train.threads.ThreadSwitch`). A *variant* changes one of those for a side-by-side row:

* ``threads:N`` (or ``threads:all``, ``threads:auto``): ``N`` torch threads in updates;
* ``chunks:L:K`` / ``envs:K``: shuffled whole-sequence minibatches (:mod:`tolman.agents.learners.sequence_buffer`),
  ``K`` per epoch, instead of the recipe's ``batch_size``;
* ``rollout``: sb3-contrib's whole-rollout batch (``batch_size: rollout``) instead of the recipe's ``minibatch``;
* ``vec:KIND`` (``shared``, ``subproc``, ``dummy``), ``workers:N`` and ``local:on|off``: the training vector env
  (the recipe's ``vec_env``), e.g. ``vec:subproc`` for SB3's one process per env beside the default's
  shared-memory blocks, ``local:off`` for every block in a worker process of its own;
* ``rnd``: the ``rnd`` schedule's Random Network Distillation bonus (the recipe's ``rnd`` settings), wrapped and
  trained as the trainer does (:func:`~tolman.agents.train.trainer.build_vec_env_stack`), so its row is the cost of RND;

joined with ``+`` (``rollout+threads:1`` is the learner before issue 12).
"""

from __future__ import annotations

import copy
import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from tolman.agents.learners.rnd import RNDCallback, RNDRewardWrapper
from tolman.agents.learners.sequence_buffer import MinibatchSpec
from tolman.agents.train.envs import cpu_count, learner_env_kwargs, make_vec_env
from tolman.agents.train.evaluation import env_episode_limit
from tolman.agents.train.recipes import ROLLOUT_BATCH, Recipe, load_recipe
from tolman.agents.train.threads import ThreadSwitch
from tolman.validation import positive_int

__all__ = ["RND", "TrainSpeed", "ZeroCostEnv", "apply_variant", "measure_train_speed", "summarise"]

#: The variant that adds the ``rnd`` schedule's exploration bonus.
RND = "rnd"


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
    variant: str = ""  # "" for the recipe as written; see apply_variant
    rollout_threads: int = 1
    update_threads: int = 1  # the count most updates ran with
    update_threads_auto: str = ""  # with threads.update "auto": updates per count, e.g. "1:3 2:9"
    minibatch: str = ""  # "chunks:L:K", "envs:K", or "batch N" for sb3-contrib's own minibatches
    update_s: float = 0.0  # mean seconds per train() call (all epochs of one rollout)
    vec_env: str = ""  # the training vector env, "KIND" or "shared:WORKERS" ("" for the ceiling's in-process one)

    @property
    def label(self) -> str:
        """The row's name in tables: the recipe, plus ``+variant`` when there is one."""
        return f"{self.recipe}+{self.variant}" if self.variant else self.recipe


class _Timer(BaseCallback):
    """Time from the second rollout's start (after one warm-up rollout and update) to the end of training, and
    each timed update (from a rollout's end to the next rollout's start or the end of training)."""

    def __init__(self) -> None:
        super().__init__()
        self.rollouts = 0
        self.t0 = 0.0
        self.step0 = 0
        self.seconds = 0.0
        self.steps = 0
        self.updates: list[float] = []
        self._update_t0: float | None = None

    def _end_update(self) -> None:
        if self._update_t0 is not None and self.rollouts >= 2:
            self.updates.append(time.perf_counter() - self._update_t0)
        self._update_t0 = None

    def _on_rollout_start(self) -> None:
        self._end_update()
        self.rollouts += 1
        if self.rollouts == 2:
            self.t0 = time.perf_counter()
            self.step0 = self.model.num_timesteps

    def _on_rollout_end(self) -> None:
        self._update_t0 = time.perf_counter()

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self._end_update()
        self.seconds = time.perf_counter() - self.t0
        self.steps = self.model.num_timesteps - self.step0


def _zero_cost_venv(env_id: str, kwargs: dict[str, Any], n_envs: int) -> tuple[VecEnv, str]:
    # The zero-cost env ends its episodes where the real one does: the run's limit, by the trainer's own rule.
    length = env_episode_limit(env_id, kwargs)
    if length is None:
        raise ValueError(f"--env {env_id} has no episode limit; the zero-cost ceiling needs one (max_episode_steps)")
    probe = gym.make(env_id, **kwargs)
    obs_space, act_space = probe.observation_space, probe.action_space
    probe.close()
    venv = DummyVecEnv([lambda: ZeroCostEnv(obs_space, act_space, length) for _ in range(n_envs)])
    return venv, _obs_label(obs_space)


def _obs_label(space: gym.Space) -> str:
    if isinstance(space, gym.spaces.Dict):
        return "+".join(f"{k}:{'x'.join(map(str, s.shape)) or 'discrete'}" for k, s in space.spaces.items())
    return "x".join(map(str, space.shape))


def apply_variant(recipe: Recipe, variant: str) -> Recipe:
    """``recipe`` with a variant's changes (module docstring); ``""`` is the recipe unchanged.

    :raises ValueError: an unknown part, naming it.
    """
    for part in filter(None, variant.split("+")):
        name, _, arg = part.partition(":")
        hyperparams = copy.deepcopy(recipe.hyperparams)
        if name == "threads" and arg:
            update = arg if arg in ("all", "auto") else _int_arg(arg, part)
            recipe = dataclasses.replace(recipe, threads={**recipe.threads, "update": update})
            recipe.torch_threads()  # validates
        elif name in ("chunks", "envs"):
            args = [_int_arg(a, part) for a in arg.split(":")] if arg else []
            if len(args) != (2 if name == "chunks" else 1):
                raise ValueError(f"variant {part!r}: write chunks:LENGTH:COUNT or envs:COUNT")
            given = {"sequences": name, "count": args[-1], **({"length": args[0]} if name == "chunks" else {})}
            spec = MinibatchSpec.parse(given, f"variant {part!r}: minibatch")
            hyperparams.pop("batch_size", None)
            recipe = dataclasses.replace(recipe, minibatch=spec.to_dict(), hyperparams=hyperparams)
        elif name == ROLLOUT_BATCH and not arg:
            hyperparams["batch_size"] = ROLLOUT_BATCH
            recipe = dataclasses.replace(recipe, minibatch=None, hyperparams=hyperparams)
        elif name == "vec" and arg:
            from tolman.agents.train.config import VEC_ENV_KINDS

            if arg not in VEC_ENV_KINDS:
                raise ValueError(f"variant {part!r}: the vector env must be one of {', '.join(VEC_ENV_KINDS)}")
            recipe = dataclasses.replace(recipe, vec_env={**recipe.vec_env, "kind": arg})
        elif name == "local" and arg in ("on", "off"):
            recipe = dataclasses.replace(recipe, vec_env={**recipe.vec_env, "in_process": arg == "on"})
        elif name == "workers" and arg:
            recipe = dataclasses.replace(recipe, vec_env={**recipe.vec_env, "workers": _int_arg(arg, part)})
            positive_int(f"variant {part!r}", recipe.vec_env["workers"])
        elif name == RND and not arg:
            pass  # not a recipe change: measure_train_speed wraps the envs
        else:
            raise ValueError(f"unknown variant {part!r}; known: threads:N, threads:all, threads:auto, "
                             f"chunks:LENGTH:COUNT, envs:COUNT, {ROLLOUT_BATCH}, vec:KIND, workers:N, local:on|off, "
                             f"{RND}")
    return recipe


def _int_arg(text: str, part: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise ValueError(f"variant {part!r}: {text!r} is not an int") from None


def _minibatch_label(recipe: Recipe, n_envs: int) -> str:
    if recipe.minibatch is not None:
        return MinibatchSpec.parse(recipe.minibatch).label()
    return f"batch {recipe.learner_kwargs(n_envs).get('batch_size', 'default')}"


def measure_train_speed(
    env_id: str, recipe_name: str, steps: int, *, n_envs: int | None = None, zero_cost: bool = False,
    seed: int = 0, round_index: int = 0, variant: str = "",
) -> TrainSpeed:
    """Train ``recipe_name`` (with ``variant``'s changes) on ``env_id`` for about ``steps`` timed steps (whole
    rollouts) and time it, end to end and per update."""
    recipe = apply_variant(load_recipe(recipe_name, env_id), variant)
    n = int(n_envs or recipe.n_envs or cpu_count())
    kwargs = learner_env_kwargs(env_id, recipe.gamma, recipe.env_kwargs)
    learner_kwargs = recipe.learner_kwargs(n)  # fails on a minibatch that does not fit before the envs start
    threads = ThreadSwitch(**recipe.torch_threads())  # as the trainer runs it
    torch.set_num_threads(threads.rollout_threads)
    vec_label = ""
    if zero_cost:
        venv, obs = _zero_cost_venv(env_id, kwargs, n)
    else:
        kind = str(recipe.vec_env["kind"])
        venv = make_vec_env(env_id, kwargs, n, vec_env=kind, workers=recipe.vec_env_workers(),
                            in_process=bool(recipe.vec_env["in_process"]))
        obs = _obs_label(venv.observation_space)
        vec_label = (f"{kind}:{len(venv.blocks)}{'' if recipe.vec_env['in_process'] else ':no-local'}"
                     if hasattr(venv, "blocks") else kind)
    hooks: list[BaseCallback] = [threads]
    try:
        if RND in variant.split("+"):  # apply_variant has validated the parts
            venv = RNDRewardWrapper(venv, seed=seed, **dict(recipe.rnd))
            hooks.append(RNDCallback(venv))
        model = recipe.algo_class()(recipe.learner_policy(), venv, seed=seed, device="cpu", verbose=0,
                                    policy_kwargs=recipe.resolved_policy_kwargs(), **learner_kwargs)
        rollout = model.n_steps * n
        timed = max(1, -(-steps // rollout)) * rollout
        timer = _Timer()
        model.learn(total_timesteps=timed + rollout, callback=CallbackList([*hooks, timer]))
    finally:
        venv.close()
    return TrainSpeed(env_id, recipe_name, "ceiling" if zero_cost else "end_to_end", round_index, n, obs,
                      timer.steps, round(timer.seconds, 3), round(timer.steps / timer.seconds, 2), variant,
                      threads.used["rollout_threads"], threads.used["update_threads"],
                      " ".join(f"{k}:{v['updates']}" for k, v in threads.used.get("update_threads_auto", {}).items()),
                      _minibatch_label(recipe, n),
                      round(float(np.mean(timer.updates)), 4) if timer.updates else 0.0, vec_label)


def summarise(rows: list[TrainSpeed]) -> list[dict[str, Any]]:
    """Per recipe (and variant): mean end-to-end and ceiling steps/s, their ratio, the threads and minibatches
    used and the mean end-to-end update time; plus each row's speed-up vs the last row."""
    out = []
    for label in dict.fromkeys(r.label for r in rows):
        e2e = [r for r in rows if r.label == label and r.kind == "end_to_end"]
        ceil = [r.steps_per_s for r in rows if r.label == label and r.kind == "ceiling"]
        mean_e2e, mean_ceil = float(np.mean([r.steps_per_s for r in e2e])), float(np.mean(ceil))
        out.append({"recipe": label, "end_to_end": round(mean_e2e, 1), "ceiling": round(mean_ceil, 1),
                    "of_ceiling": round(mean_e2e / mean_ceil, 3),
                    "threads": f"{e2e[0].rollout_threads}/{e2e[0].update_threads}"
                               + (" (auto)" if e2e[0].update_threads_auto else ""), "minibatch": e2e[0].minibatch,
                    "update_s": round(float(np.mean([r.update_s for r in e2e])), 3), "vec_env": e2e[0].vec_env})
    base = out[-1]["end_to_end"] if out else None
    for row in out:
        row["vs_" + out[-1]["recipe"]] = round(row["end_to_end"] / base, 2) if base else None
    return out
