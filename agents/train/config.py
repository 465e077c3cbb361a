"""``TrainConfig``: everything that defines one training run, a dataclass with a docstring on every field.

It has no dependencies beyond the standard library, so the manifest, the sweep and the CLI can name it without
importing the trainer (torch, SB3)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["VEC_ENV_KINDS", "TrainConfig", "budget_timesteps"]

#: The training vector envs (a recipe's ``vec_env.kind``, ``TrainConfig.vec_env``, ``tolman train --vec-env``):
#: ``shared`` (a few worker processes, each stepping a block of envs, observations in shared memory; the default),
#: ``subproc`` (SB3's one process per env) and ``dummy`` (in-process; tests, debugging and one-core trials).
VEC_ENV_KINDS: tuple[str, ...] = ("shared", "subproc", "dummy")


def budget_timesteps(steps: int, rollout: int) -> int:
    """The ``num_timesteps`` a run of budget ``steps`` ends at, resumed or not: the first rollout boundary >= ``steps``
    (``rollout = n_steps * n_envs``)."""
    return -(-int(steps) // int(rollout)) * int(rollout)


@dataclass
class TrainConfig:
    """Everything that defines a training run (the CLI maps its flags one to one onto these fields)."""

    env_id: str
    """Registered env id, e.g. ``Tolman/CrossMaze-v0``."""
    schedule: str = "sparse"
    """Reward schedule spec (:func:`tolman.schedules.parse_schedule`); C points scale with ``steps``."""
    seed: int = 0
    """Seed of the learner, the env episodes and the RND target."""
    steps: int = 1_000_000
    """Budget in global env steps (summed over envs), as asked; the run stops at the first rollout (update) boundary
    >= it, ``ceil(steps / rollout) * rollout`` with ``rollout = n_steps * n_envs``, resumed or not: ``24_000`` trains
    24,576 steps in rollouts of 1,024. The manifest keeps ``steps`` and the ``num_timesteps`` trained."""
    out: Path | None = None
    """RUN_DIR; default ``runs/{env}__{schedule}__{seed}`` (CleanRL's naming, ``/`` replaced by ``-``)."""
    recipe: str = "default"
    """``default``, ``paper`` or a YAML path."""
    n_envs: int | None = None
    """Parallel envs; default: the recipe's ``n_envs``, else the CPU count."""
    checkpoint_every: int | None = None
    """Checkpoint period in global steps; default ``steps // 10`` (at least one rollout)."""
    eval_every: int | None = None
    """Held-out evaluation period in global steps; default ``steps // 10``; 0 evaluates only at the end."""
    eval_episodes: int | None = None
    """Episodes per evaluation; default from the recipe. A resumed run keeps its own (a different one is refused)."""
    eval_episode_limit: int | None = None
    """The most steps a periodic evaluation episode runs; default 5,000
    (:data:`~tolman.agents.train.evaluation.DEFAULT_EPISODE_LIMIT`), capped at the env's limit. The tight limit
    (500) as the cap makes an evaluation at most ``episodes × 500`` steps, so a run can be evaluated often for its
    time-to-learn (``success_tight`` is the same either way; ``success_rate`` becomes success within the cap). A
    resumed run keeps its own (a different one is refused)."""
    resume: bool = False
    """Continue RUN_DIR from its newest valid checkpoint."""
    device: str = "cpu"
    """Torch device of the learner: ``cpu``, ``cuda`` or ``auto``."""
    ent_before: float | None = None
    """Entropy coefficient before the first switch T1 (the paper's ablation: 0.1, 0.01 or 0.001)."""
    ent_after: float | None = None
    """Entropy coefficient from T1 on (the paper uses 0.01)."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Extra env kwargs on top of the recipe's (e.g. a small frame for smoke tests)."""
    vec_env: str | None = None
    """One of :data:`VEC_ENV_KINDS`; default: the recipe's ``vec_env.kind`` (``shared`` in the built-in recipes). The
    kind changes speed only: env ``i`` gets the same seed and actions in each, so a seeded run's files are the same
    (tested)."""
    start_method: str | None = None
    """multiprocessing start method for ``shared`` and ``subproc``; default forkserver on Linux, else spawn."""
    torch_threads: int | None = None
    """Intra-op threads of the learner while the env workers step (rollouts); default: the recipe's
    ``threads.rollout`` (1). On a small CPU, intra-op threads spin against the env workers: measured on 2 cores,
    RecurrentPPO fell from 105 to 9 steps/s going from 1 to 2 threads. Updates use the recipe's
    ``threads.update`` (see :class:`~tolman.agents.train.threads.ThreadSwitch`)."""
    progress: bool | None = None
    """Progress bar: True, False, or None for "only on a terminal"."""
    potential: str | None = None
    """``module:function`` of a potential ``(obs, info) -> float``: train an env that does not shape its own rewards
    (any Gymnasium id) inside :class:`tolman.wrappers.RewardSchedule`, which applies the schedule with exactly
    potential-based shaping at the recipe's ``gamma``; None: the env shapes its own (the tolman envs)."""
    success: str | None = None
    """``module:function`` of a success predicate ``(obs, reward, terminated, truncated, info) -> bool`` for
    ``info["is_success"]`` under ``potential`` (e.g. ``tolman.testbeds:terminated_with_reward``); None: the env's
    own ``info["is_success"]``, else never."""
