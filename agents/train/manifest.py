"""``manifest.json``: the schema of a run's manifest (:func:`initial_manifest`) and its provenance fields
(package versions, git SHA, hardware)."""

from __future__ import annotations

import datetime as dt
import platform
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

if TYPE_CHECKING:
    from tolman.agents.train.config import TrainConfig
    from tolman.agents.train.envs import EvalSplit
    from tolman.agents.train.evaluation import EvalProtocol
    from tolman.agents.train.recipes import Recipe
    from tolman.agents.train.resume import ResumePoint
    from tolman.schedules import Schedule

__all__ = ["MANIFEST_FORMAT", "SWITCH_RULE", "eval_env_record", "hardware_info", "initial_manifest", "now_iso",
           "package_versions"]

#: Version of the manifest schema below; bump it when a key changes meaning.
MANIFEST_FORMAT = 1

#: When an env's reward mode changes (RewardScheduleCallback): the paper's code switches at the first reset after
#: T, and so do we, also under 20,000-step episodes, so PBRS's policy invariance holds for every episode.
SWITCH_RULE = "episode_boundary: each env switches at its first episode boundary at or after T_k"

_PACKAGES = (
    "tolman", "gymnasium", "pybullet", "stable-baselines3", "sb3-contrib", "torch", "numpy", "opencv-python-headless",
)


def now_iso() -> str:
    return dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")


def package_versions() -> dict[str, str | None]:
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def hardware_info(device: str) -> dict[str, Any]:
    from tolman.agents.train.envs import cpu_count

    gpu = None
    if torch.cuda.is_available():
        gpu = torch.cuda.get_device_name(0)
    return {
        "cpu": _cpu_model(),
        "cpu_count": cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "gpu": gpu,
        "device": device,
        "platform": platform.platform(),
    }


def eval_env_record(split: EvalSplit, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The manifest's ``eval_env``: where a run with training ``env_kwargs`` is evaluated (trained and
    ``tolman evaluate`` runs alike)."""
    return {"id": split.env_id, "kwargs": {**env_kwargs, **split.kwargs}, "split": split.split,
            "eval_on_training_env": split.split == "train"}


def _shared_workers(recipe: Recipe, n_envs: int) -> int:
    """The blocks of envs a ``shared`` vector env of ``n_envs`` envs steps at once (``auto``: one per CPU), one
    process each (the trainer's own for the first, with ``in_process``)."""
    from tolman.agents.train.envs import cpu_count
    from tolman.agents.train.vec_env import split_envs

    return len(split_envs(n_envs, recipe.vec_env_workers() or cpu_count()))


def initial_manifest(
    cfg: TrainConfig,
    *,
    identity: dict[str, Any],
    env_id: str,
    env_kwargs: dict[str, Any],
    max_episode_steps: int | None,
    eval_split: EvalSplit,
    evaluation: EvalProtocol,
    schedule: Schedule,
    recipe: Recipe,
    n_envs: int,
    device: str,
    point: ResumePoint,
    session: dict[str, Any],
    reward_wrapper: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The manifest a session writes before it starts training; the trainer then only updates its live fields.

    Schema (``format`` 1):

    * ``format``, ``run_name`` (the RUN_DIR's name), ``created_at`` (the first session's start, kept on resume);
    * ``config``: the run's identity (:data:`tolman.agents.train.resume.IDENTITY`: ``env_id`` as the user gave it, which
      may be ``module:Id``, ``schedule``, ``seed``, ``steps``, ``recipe``); a resume must match it;
    * ``env``: ``id`` (the registered id) and ``kwargs``, the final kwargs every training env was built with;
    * ``reward_wrapper``: None for an env that shapes its own rewards (the tolman envs), else the
      :class:`tolman.wrappers.RewardSchedule` every training and eval env was built in (``--potential``):
      ``{"class", "potential", "gamma", "success"}``, the functions as ``module:function`` names;
    * ``eval_env``: ``id``, ``kwargs``, ``split`` (the label in eval.csv) and ``eval_on_training_env`` (true when
      the env has no held-out split and is evaluated on its training env, which the trainer warns about);
    * ``env.max_episode_steps``: the episode limit the training envs ran with (registered, or the
      ``max_episode_steps`` kwarg); ``evaluation``: the evaluation protocol
      (:meth:`tolman.agents.train.evaluation.EvalProtocol.to_dict`: episodes, episode and tight limits, step budget);
    * ``schedule``: the ``spec`` as given plus :meth:`Schedule.to_dict` (stages, resolved ``switch_steps``, ...),
      ``stage_modes_by_step``: ``[[0, mode0], [T1, mode1], ...]``, and ``switch_rule`` (:data:`SWITCH_RULE`);
    * ``ent_before``, ``ent_after``, ``seed``, ``n_envs``, ``vec_env`` (the kind) and ``vec_env_workers`` (for
      ``shared``: its blocks of envs, each stepped by one process);
    * the budget: ``steps`` as asked (also ``config.steps``), ``rollout`` (``n_steps * n_envs``, the env steps
      between updates; the first rollouts' under a recipe's ``rollout_switch``) and ``budget_timesteps``, the step
      the run ends at, ``ceil(steps / rollout) * rollout`` (on the shorter rollouts' grid once a ``rollout_switch``
      lands before ``steps``: :meth:`Recipe.budget_timesteps`), resumed or not; the live ``num_timesteps``
      (below) is the step trained so far, ``budget_timesteps`` once complete;
    * ``recipe``: the resolved recipe (:meth:`Recipe.to_dict`);
    * ``versions``, ``git``, ``hardware``: provenance (:func:`package_versions`,
      :func:`~tolman.agents.rundir.git_state.git_info`, :func:`hardware_info`);
    * live fields, updated during the run: ``status`` (``running`` | ``interrupted`` | ``failed`` | ``complete``),
      ``resumable``, ``num_timesteps``, ``stage_switches`` (``[{"stage", "mode", "step", "env"}]``: the step at
      which each env began its first episode in that stage), ``steps_per_s``, ``checkpoints`` (file names),
      ``rollout_switched_at`` (the step a recipe's ``rollout_switch`` landed at; None before it or without one),
      ``sessions`` (``[{"started_at", "updated_at", "start_step", "end_step", "steps_per_s", "git",
      "versions"}]``, one per session; ``updated_at`` is its last manifest write, so a session's wall time is
      ``updated_at - started_at`` even when it was killed; a resumed run may span code versions, and each
      session's are kept; the top-level ``versions`` and ``git`` are the latest session's),
      ``updated_at``; and, where they apply, ``error`` (status ``failed``), ``interrupted_by`` (the signal),
      ``finished_at``.
    """
    ckpt = point.ckpt
    return {
        "format": MANIFEST_FORMAT,
        "run_name": point.run_dir.name,
        "config": dict(identity),
        "env": {"id": env_id, "kwargs": env_kwargs, "max_episode_steps": max_episode_steps},
        "reward_wrapper": reward_wrapper,
        "eval_env": eval_env_record(eval_split, env_kwargs),
        "evaluation": evaluation.to_dict(),
        "schedule": {"spec": cfg.schedule, **schedule.to_dict(), "switch_rule": SWITCH_RULE,
                     "stage_modes_by_step": [[0, schedule.stages[0]],
                                             *[[t, m] for t, m in zip(schedule.switch_steps, schedule.stages[1:],
                                                                      strict=True)]]},
        "ent_before": cfg.ent_before,
        "ent_after": cfg.ent_after,
        "seed": cfg.seed,
        "steps": cfg.steps,
        "rollout": recipe.n_steps * n_envs,
        "budget_timesteps": recipe.budget_timesteps(cfg.steps, n_envs),
        "num_timesteps": point.start,
        "n_envs": n_envs,
        "vec_env": cfg.vec_env,
        "vec_env_workers": _shared_workers(recipe, n_envs) if cfg.vec_env == "shared" else None,
        "recipe": recipe.to_dict(),
        "versions": session["versions"],
        "git": session["git"],
        "hardware": hardware_info(device),
        "status": "running",
        "resumable": True,
        "stage_switches": list(ckpt.state.get("stage_switches", [])) if ckpt else [],
        "rollout_switched_at": (point.old or {}).get("rollout_switched_at"),
        "steps_per_s": None,
        "checkpoints": point.checkpoints(),
        "sessions": [*(point.old or {}).get("sessions", []), session],
        "created_at": (point.old or {}).get("created_at", now_iso()),
    }
