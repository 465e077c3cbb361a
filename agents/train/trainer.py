"""``train()``: one RecurrentPPO (or PPO) run of one env under one reward schedule, into a self-describing RUN_DIR.

RUN_DIR layout::

    manifest.json             what ran (env, kwargs, schedule with resolved steps, recipe, seed, versions, git,
                              hardware), its status, the actual step of every reward switch, measured steps/s
    checkpoints/step_<N>.zip  periodic and final checkpoints (see :mod:`tolman.agents.rundir.checkpoints`)
    eval.csv                  held-out evaluations: step, split, goal, success_rate, episode_length, return,
                              n_episodes
    progress.csv              SB3's training log (losses, unshaped rollout return and success, schedule stage)
    .lock                     one writer per RUN_DIR (:mod:`tolman.agents.rundir.lock`)

Every file is written atomically. ``resume=True`` continues from the newest valid checkpoint at the same
schedule position (the stage comes from ``num_timesteps``); a complete run is never re-run, and files without a
manifest are never trained over, and a RUN_DIR never takes another run's configuration, complete or not
(:mod:`tolman.agents.train.resume`). SIGTERM/SIGINT let the rollout in progress and its update finish, then write a
checkpoint at that rollout boundary and mark the run ``interrupted`` (resumable; a second signal stops at once); a
dead env worker marks it ``failed`` (:mod:`tolman.agents.train.vec_env_guard`).

**Budget.** ``steps`` is rounded up to whole rollouts (``n_steps * n_envs`` env steps): a run trains
``ceil(steps / rollout) * rollout`` steps, resumed or not. Every checkpoint is on that rollout grid (periodic ones at
rollout starts, a stop's at the boundary after its update, the final one at the end), so a resumed run stops at
exactly the step an uninterrupted one does. The manifest records both ``steps`` (as asked) and ``num_timesteps`` (as
trained).

:func:`train` is an outline of named steps: the resume point (:func:`~tolman.agents.train.resume.resume_point`), the
initial manifest (:func:`~tolman.agents.train.manifest.initial_manifest`, which documents the schema), the vec-env
wrapper stack (:func:`build_vec_env_stack`, the place to add a wrapper), the callbacks, and learning under the
signal handlers. Held-out evaluation is :class:`~tolman.agents.train.evaluation.HeldOutEvaluator`.

**Any Gymnasium env.** With ``potential`` (``--potential MODULE:FN``) every training and evaluation env is built
inside :class:`tolman.wrappers.RewardSchedule` at the recipe's ``gamma`` (:class:`~tolman.wrappers.RewardWrapperSpec`,
recorded as the manifest's ``reward_wrapper``), so an env that does not shape its own rewards runs every schedule;
its C1–C3 come from :data:`tolman.testbeds.TESTBED_BUDGETS` or the default fractions of ``--steps``, and an env
without a tolman spec and with flat ``Box`` observations takes the recipe's ``vector`` section. A bad potential
(no such module or function, a wrong signature, a non-float Φ at the first reset) is a one-line ``ValueError``
before any file or worker exists.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from tolman.agents.learners.action_floor import check_action_floor
from tolman.agents.learners.action_prior import apply_action_prior, check_action_prior
from tolman.agents.learners.augment import Augment, ColourJitter
from tolman.agents.learners.entropy_floor import check_entropy_floor, install_entropy_floor
from tolman.agents.learners.prior_kl import check_prior_kl, install_prior_kl
from tolman.agents.learners.rnd import RNDCallback, RNDRewardWrapper
from tolman.agents.rundir.checkpoints import Checkpoint, save_checkpoint
from tolman.agents.rundir.files import atomic_write_json
from tolman.agents.rundir.git_state import git_info
from tolman.agents.rundir.lock import run_dir_lock
from tolman.agents.train.callbacks import (
    AtomicCSVWriter,
    EveryStepsCallback,
    ProgressCallback,
    StopAtRolloutBoundary,
    StopRequested,
    TrainingDiagnostics,
)
from tolman.agents.train.config import VEC_ENV_KINDS, TrainConfig, budget_timesteps
from tolman.agents.train.envs import (
    build_env,
    check_env_id,
    cpu_count,
    learner_env_kwargs,
    make_vec_env,
    spec_less_observation_space,
)
from tolman.agents.train.evaluation import EVAL_COLUMNS, HeldOutEvaluator, run_protocol_version
from tolman.agents.train.manifest import initial_manifest, now_iso, package_versions
from tolman.agents.train.recipes import Recipe, load_recipe
from tolman.agents.train.resume import ResumePoint, resume_point, run_identity
from tolman.agents.train.schedule_callback import RewardScheduleCallback
from tolman.agents.train.signals import stop_on_signals
from tolman.agents.train.threads import ThreadSwitch
from tolman.agents.train.transition_points import schedule_for_env
from tolman.agents.train.vec_env_guard import EnvWorkerDied, worker_failure
from tolman.registry import env_constructor
from tolman.schedules import Schedule
from tolman.validation import positive_int
from tolman.wrappers import RewardWrapperSpec

# EVAL_COLUMNS is re-exported: eval.csv's columns are defined in tolman.agents.train.evaluation.
__all__ = [
    "EVAL_COLUMNS", "TrainConfig", "TrainResult", "budget_timesteps", "build_vec_env_stack", "check_env_builds",
    "default_run_dir", "train",
]


@dataclass
class TrainResult:
    """What :func:`train` returns."""

    run_dir: Path
    status: str
    num_timesteps: int
    steps_per_s: float | None
    manifest: dict[str, Any]


def default_run_dir(env_id: str, schedule: str, seed: int) -> Path:
    return Path("runs") / f"{env_id.replace('/', '-')}__{schedule}__{seed}"


def _validate(cfg: TrainConfig) -> None:
    positive_int("steps", cfg.steps)
    positive_int("seed", cfg.seed, allow_zero=True)
    for name, allow_zero in (("n_envs", False), ("checkpoint_every", False), ("eval_every", True),
                             ("eval_episodes", False), ("eval_episode_limit", False), ("torch_threads", False)):
        if getattr(cfg, name) is not None:  # None: the default
            positive_int(name, getattr(cfg, name), allow_zero=allow_zero)
    for name in ("ent_before", "ent_after"):
        value = getattr(cfg, name)
        if value is not None and not (isinstance(value, int | float) and value >= 0 and math.isfinite(value)):
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    if cfg.device not in ("cpu", "cuda", "auto") and not str(cfg.device).startswith("cuda:"):
        raise ValueError(f"device must be cpu, cuda or auto, got {cfg.device!r}")
    if str(cfg.device).startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"device {cfg.device!r} requested but torch sees no CUDA device")
    if cfg.vec_env is not None and cfg.vec_env not in VEC_ENV_KINDS:
        raise ValueError(f"vec_env must be one of {', '.join(VEC_ENV_KINDS)}, got {cfg.vec_env!r}")


# ---------------------------------------------------------------------------------------------- run state


class _Run:
    """The mutable state of one training session: manifest, checkpoints, evaluator, model."""

    def __init__(self, cfg: TrainConfig, schedule: Schedule, run_dir: Path, evaluator: HeldOutEvaluator,
                 wrapper: RewardWrapperSpec | None = None) -> None:
        self.cfg = cfg
        self.schedule = schedule
        self.wrapper = wrapper
        self.run_dir = run_dir
        self.evaluator = evaluator
        self.manifest: dict[str, Any] = {}
        self.model: Any = None
        self.schedule_cb: RewardScheduleCallback | None = None
        self.threads_cb: ThreadSwitch | None = None
        self.progress_cb: ProgressCallback | None = None
        self.diagnostics_cb: TrainingDiagnostics | None = None
        self.rnd: RNDRewardWrapper | None = None
        self.last_checkpoint_step: int | None = None
        self.session: dict[str, Any] = {}

    # ----------------------------------------------------------------- manifest
    def write_manifest(self, **updates: Any) -> None:
        self.manifest.update(updates)
        if self.model is not None:
            self.manifest["num_timesteps"] = int(self.model.num_timesteps)
        if self.schedule_cb is not None:
            self.manifest["stage_switches"] = list(self.schedule_cb.stage_switches)
        if getattr(self.model, "rollout_switch", None) is not None:  # SequencePPO under a recipe's rollout_switch
            self.manifest["rollout_switched_at"] = self.model.rollout_switched_at
        if self.progress_cb is not None and getattr(self.progress_cb, "model", None) is not None:
            rate = self.progress_cb.steps_per_s
            if math.isfinite(rate):
                self.session["steps_per_s"] = round(rate, 2)
                self.session["end_step"] = int(self.model.num_timesteps)
                self.manifest["steps_per_s"] = round(rate, 2)
        if self.threads_cb is not None:
            self.manifest["threads"] = self.threads_cb.used
        self.manifest["updated_at"] = now_iso()
        if self.session:  # a session's wall time is updated_at - started_at, whatever stopped it
            self.session["updated_at"] = self.manifest["updated_at"]
        atomic_write_json(self.run_dir / "manifest.json", self.manifest)

    # ----------------------------------------------------------------- checkpoints and evaluation
    def checkpoint(self, model: Any) -> None:
        if self.last_checkpoint_step == model.num_timesteps:
            return
        with self._paused():
            state = {
                "stage_switches": list(self.schedule_cb.stage_switches) if self.schedule_cb else [],
                "diagnostics": self.diagnostics_cb.state() if self.diagnostics_cb else {},
                "steps": self.cfg.steps,
                "schedule": self.schedule.to_dict(),
            }
            path = save_checkpoint(
                model, self.run_dir, state, rnd_state=self.rnd.state_dict() if self.rnd else None,
                vecnormalize=model.get_vec_normalize_env(),
            )
            self.last_checkpoint_step = int(model.num_timesteps)
            checkpoints = [c for c in self.manifest.get("checkpoints", []) if c != path.name]
            self.write_manifest(checkpoints=[*checkpoints, path.name])

    def evaluate(self, model: Any) -> None:
        with self._paused():
            self.evaluator.evaluate(model)

    @contextmanager
    def _paused(self) -> Iterator[None]:
        """Time spent here is not training time: steps/s leaves it out."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            if self.progress_cb is not None:
                self.progress_cb.paused_s += time.perf_counter() - t0

    def result(self, status: str) -> TrainResult:
        return TrainResult(
            run_dir=self.run_dir,
            status=status,
            num_timesteps=int(self.model.num_timesteps),
            steps_per_s=self.manifest.get("steps_per_s"),
            manifest=dict(self.manifest),
        )


# ---------------------------------------------------------------------------------------------- steps of train()


def _device(requested: str) -> str:
    if requested == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    return requested


def _check_same_evaluation(old: dict[str, Any], evaluator: HeldOutEvaluator, run_dir: Path) -> None:
    """A resumed run's evaluations stay one protocol: the episodes and episode limit its manifest records (a
    request that names none gets them), so eval.csv never mixes evaluations of two sizes or caps.

    :raises ValueError: ``--eval-episodes`` or ``--eval-episode-limit`` asks for others, naming both.
    """
    for key, flag in (("episodes", "--eval-episodes"), ("episode_limit", "--eval-episode-limit")):
        had, wants = old.get(key), getattr(evaluator.protocol, key)
        if had is not None and int(had) != int(wants):
            raise ValueError(f"{flag}: {run_dir} was evaluated with {key} {had}, and a resumed run keeps its "
                             f"evaluation protocol; this request gives {wants}. Drop the flag, or train into a new "
                             "RUN_DIR")


def _begin_session(
    cfg: TrainConfig, env_id: str, env_kwargs: dict[str, Any], recipe: Recipe, schedule: Schedule,
    point: ResumePoint, device: str, wrapper: RewardWrapperSpec | None = None,
) -> _Run:
    """The session's run state, with the initial manifest written (status ``running``)."""
    # The held-out split, the run's episode limit, its held-out goal and the evaluation seed, resolved once
    # (HeldOutEvaluator.for_run, which `tolman evaluate` uses too); the manifest records the same values. A
    # resumed run keeps its protocol version, so that its eval.csv stays one protocol.
    old_eval = (point.old or {}).get("evaluation") or {}
    evaluator = HeldOutEvaluator.for_run(
        env_id, env_kwargs, episodes=int(cfg.eval_episodes or old_eval.get("episodes") or recipe.eval["episodes"]),
        deterministic=bool(recipe.eval["deterministic"]), run_seed=cfg.seed, csv_path=point.run_dir / "eval.csv",
        rows=point.eval_rows(), wrapper=wrapper, version=run_protocol_version(point.old),
        episode_limit=cfg.eval_episode_limit or old_eval.get("episode_limit"),
    )
    _check_same_evaluation(old_eval, evaluator, point.run_dir)
    run = _Run(cfg, schedule, point.run_dir, evaluator, wrapper)
    run.session = {"started_at": now_iso(), "start_step": point.start, "end_step": point.start, "steps_per_s": None,
                   "git": git_info(), "versions": package_versions()}
    n_envs = int(point.old["n_envs"]) if point.old is not None else int(cfg.n_envs or recipe.n_envs or cpu_count())
    run.manifest = initial_manifest(
        cfg, identity=run_identity(cfg), env_id=env_id, env_kwargs=env_kwargs,
        max_episode_steps=evaluator.max_episode_steps,
        eval_split=evaluator.split, evaluation=evaluator.protocol, schedule=schedule, recipe=recipe, n_envs=n_envs,
        device=device, point=point, session=run.session,
        reward_wrapper=wrapper.to_dict() if wrapper is not None else None,
    )
    run.write_manifest()
    return run


def build_vec_env_stack(
    run: _Run, env_id: str, env_kwargs: dict[str, Any], recipe: Recipe, point: ResumePoint,
) -> VecEnv:
    """The training VecEnv, innermost first: the envs (each in an UnshapedMonitor) → RND bonus → colour jitter →
    VecNormalize.

    This is the place to add a wrapper. The envs are built in the mode the schedule is in at the resume step
    (RewardScheduleCallback's first-episode contract); wrapper state (RND, VecNormalize statistics) is restored
    from the checkpoint.
    """
    cfg, schedule, ckpt = run.cfg, run.schedule, point.ckpt
    if schedule.intrinsic not in (None, "rnd"):
        raise ValueError(f"schedule {cfg.schedule!r} asks for unknown intrinsic reward {schedule.intrinsic!r}")
    venv = make_vec_env(env_id, {**env_kwargs, "reward": schedule.mode_at(point.start)},
                        int(run.manifest["n_envs"]), vec_env=str(cfg.vec_env), workers=recipe.vec_env_workers(),
                        in_process=bool(recipe.vec_env["in_process"]),
                        start_method=cfg.start_method, wrapper=run.wrapper)
    try:
        if schedule.intrinsic == "rnd":
            run.rnd = RNDRewardWrapper(venv, seed=cfg.seed, **dict(recipe.rnd))
            if ckpt is not None and ckpt.rnd_state is not None:
                run.rnd.load_state_dict(ckpt.rnd_state)
            venv = run.rnd
        if recipe.augment is not None:  # above RND, whose novelty bonus is computed on the clean frames
            venv = ColourJitter(venv, Augment.parse(recipe.augment), seed=cfg.seed, start=point.start)
        if recipe.normalize is not None:
            # Below the model, above RND and the Monitors: the learner sees normalised rewards, the logs do not.
            if ckpt is not None and ckpt.vecnormalize is not None:
                ckpt.vecnormalize.set_venv(venv)
                venv = ckpt.vecnormalize
            else:
                venv = VecNormalize(venv, gamma=recipe.gamma, **recipe.normalize)
    except BaseException:
        venv.close()
        raise
    return venv


def _build_model(run: _Run, venv: VecEnv, recipe: Recipe, ckpt: Checkpoint | None, device: str) -> Any:
    cfg = run.cfg
    algo = recipe.algo_class()  # RecurrentPPO, SequencePPO when the recipe sets minibatch, or PPO
    if ckpt is None:
        model = algo(
            recipe.learner_policy(), venv, seed=cfg.seed, device=device, verbose=0,
            policy_kwargs=recipe.resolved_policy_kwargs(), **recipe.learner_kwargs(venv.num_envs),
        )
        if recipe.action_prior is not None:  # a fresh start only: a checkpoint carries its trained head
            apply_action_prior(model.policy, recipe.action_prior)
    else:
        model = algo.load(ckpt.path, env=venv, device=device)  # keeps minibatch and its order seed
        # The saved _last_obs belongs to the old processes' episodes; None makes learn() reset the new envs
        # (in the mode the schedule is in at this step) and zero the LSTM state.
        model._last_obs = None
        # Fresh episodes after a resume, not a replay of the ones the run already saw.
        model.set_random_seed(cfg.seed + ckpt.step)
        run.last_checkpoint_step = ckpt.step
    if recipe.entropy_floor is not None:  # a live-policy patch, not saved: installed on fresh and resumed models
        install_entropy_floor(model.policy, recipe.entropy_floor)
    if recipe.prior_kl is not None:  # the same kind of patch, on top of the floor
        install_prior_kl(model.policy, recipe.prior_kl, float(model.ent_coef), recipe.action_prior)
    run.model = model
    return model


def _attach_logger(model: Any, run_dir: Path, progress_rows: list[dict[str, Any]]) -> None:
    """progress.csv (continued from the resume point) and, when tensorboard is installed, its event files."""
    formats: list[Any] = [AtomicCSVWriter(run_dir / "progress.csv", progress_rows)]
    if importlib.util.find_spec("tensorboard") is not None:  # optional dependency
        from stable_baselines3.common.logger import TensorBoardOutputFormat

        formats.append(TensorBoardOutputFormat(str(run_dir / "tensorboard")))
    model.set_logger(Logger(folder=str(run_dir), output_formats=formats))


def _callbacks(run: _Run, recipe: Recipe, point: ResumePoint, extra: Sequence[BaseCallback]) -> list[BaseCallback]:
    """The trainer's hooks, in order: thread switch, reward schedule, RND, checkpoints, evaluation, progress, then
    ``extra``."""
    cfg, schedule = run.cfg, run.schedule
    run.schedule_cb = RewardScheduleCallback(
        schedule, stage_switches=run.manifest["stage_switches"], ent_before=cfg.ent_before, ent_after=cfg.ent_after,
    )
    run.progress_cb = ProgressCallback(
        cfg.steps, lambda n: f"{schedule.stage_at(n)}:{schedule.mode_at(n)}", enabled=cfg.progress
    )
    rollout = recipe.n_steps * int(run.manifest["n_envs"])
    checkpoint_every = cfg.checkpoint_every or max(rollout, cfg.steps // 10)
    eval_every = cfg.steps // 10 if cfg.eval_every is None else cfg.eval_every
    threads = recipe.torch_threads()
    if cfg.torch_threads is not None:  # the option keeps meaning "threads while the envs step"
        threads["rollout_threads"] = cfg.torch_threads
    run.threads_cb = ThreadSwitch(**threads)
    hooks: list[BaseCallback] = [run.threads_cb, run.schedule_cb]
    if run.rnd is not None:
        hooks.append(RNDCallback(run.rnd))
    hooks.append(EveryStepsCallback(checkpoint_every, run.checkpoint))
    if eval_every > 0:
        # The untrained policy is evaluated once, at step 0; a resume continues on the eval_every grid rather than
        # evaluating at its checkpoint step (up to 60k env steps in the mazes per resume), unless the grid point at
        # or before it was never evaluated (a stop lands at a rollout start before that start's evaluation).
        grid = point.start // eval_every * eval_every
        due = not any(int(r["step"]) >= grid for r in run.evaluator.rows)  # the rows eval.csv kept, read once
        hooks.append(EveryStepsCallback(max(eval_every, 1), run.evaluate, at_start=due))
    earlier = (point.ckpt.state.get("diagnostics") or {}).get("goal_arrivals") if point.ckpt else None
    metrics = tuple(getattr(env_constructor(run.manifest["env"]["id"]), "episode_metrics", ()))
    run.diagnostics_cb = TrainingDiagnostics(int(run.manifest["n_envs"]), earlier, metrics)
    hooks.append(run.diagnostics_cb)
    hooks.append(run.progress_cb)
    hooks.extend(extra)
    return hooks


def _learn(run: _Run, hooks: list[BaseCallback], rollout: int, budget: int, resumed: bool,
           stop: dict[str, str | None]) -> TrainResult:
    """Train to the budget (or to a stop signal, at the next rollout boundary), then the final evaluation and
    checkpoint. ``stop`` is the session's stop request (:func:`stop_on_signals`), which may already be set by a
    signal that came while the envs and the model were being built."""
    cfg, model = run.cfg, run.model
    callback = CallbackList([StopAtRolloutBoundary(lambda: stop["signal"] is not None), *hooks])
    # learn(reset_num_timesteps=False) adds num_timesteps back: it runs whole rollouts while num_timesteps <
    # steps, which ends at `budget` (Recipe.budget_timesteps) because every resume starts on the grid.
    remaining = max(cfg.steps - model.num_timesteps, 0)
    if remaining > 0 and stop["signal"] is None:
        try:
            model.learn(
                total_timesteps=remaining, callback=callback, reset_num_timesteps=not resumed,
                log_interval=max(1, min(2048, cfg.steps // 20) // rollout), progress_bar=False,
            )
        except StopRequested:
            callback.on_training_end()  # what learn() would have done: threads restored, progress bar closed
    if stop["signal"] is not None:
        run.checkpoint(model)
        run.write_manifest(status="interrupted", resumable=True, interrupted_by=stop["signal"])
        print(f"tolman: stopped by {stop['signal']} at step {model.num_timesteps}; checkpoint written, "
              f"continue with --resume", file=sys.stderr)
        return run.result("interrupted")
    if model.num_timesteps != budget:  # only a run resumed from an off-grid checkpoint (written before the fix)
        print(f"tolman: warning: {run.run_dir} ends at step {model.num_timesteps}, not at {budget} (the first "
              f"rollout boundary >= {cfg.steps}): it was resumed from a checkpoint off the rollout grid",
              file=sys.stderr)
    run.evaluate(model)
    run.checkpoint(model)
    run.write_manifest(status="complete", resumable=False, finished_at=now_iso())
    return run.result("complete")


# ---------------------------------------------------------------------------------------------- train


def train(config: TrainConfig, *, callbacks: Sequence[BaseCallback] = ()) -> TrainResult:
    """Train (or resume) the run ``config`` describes; see the module docstring for what RUN_DIR holds.

    :param callbacks: extra SB3 callbacks, run after the trainer's own (which include the reward schedule).

    :raises ValueError: bad configuration (unknown env / schedule / recipe, negative steps, env kwargs the env
        rejects, an ``out`` that is a file, a RUN_DIR that holds a different run, complete or not, a manifest whose
        checkpoints and eval.csv are gone, an existing run without ``resume``), before any env worker is started or
        any file written. Its subclass
        :class:`~tolman.agents.rundir.lock.RunDirLocked`: another process is training the RUN_DIR.
    :raises tolman.agents.train.vec_env_guard.EnvWorkerDied: an env worker died; the run is marked ``failed``.
    """
    cfg = config
    _validate(cfg)
    if cfg.potential is not None:  # first: a bad --potential is refused before anything is built
        RewardWrapperSpec(cfg.potential, 0.99, cfg.success).check()
    elif cfg.success is not None:
        raise ValueError("--success needs --potential (it is part of the RewardSchedule wrapper)")
    env_id = check_env_id(cfg.env_id) or cfg.env_id  # the registered id; cfg.env_id may be "module:Id"
    recipe = load_recipe(cfg.recipe, env_id, observation_space=spec_less_observation_space(env_id, cfg.env_kwargs))
    if cfg.vec_env is None:  # resolved once: the manifest records the kind the run used
        cfg = dataclasses.replace(cfg, vec_env=recipe.vec_env["kind"])
    wrapper = None if cfg.potential is None else RewardWrapperSpec(cfg.potential, recipe.gamma, cfg.success)
    schedule = schedule_for_env(cfg.schedule, env_id, cfg.steps, wrapped=wrapper is not None)
    run_dir = Path(cfg.out) if cfg.out is not None else default_run_dir(cfg.env_id, cfg.schedule, cfg.seed)
    env_kwargs = training_env_kwargs(env_id, recipe, cfg.env_kwargs, wrapper)
    check_env_builds(env_id, {**env_kwargs, "reward": schedule.stages[0]}, wrapper=wrapper,
                     modes=schedule.stages[1:], action_prior=recipe.action_prior,
                     entropy_floor=recipe.entropy_floor, action_floor=recipe.action_floor,
                     prior_kl=recipe.prior_kl)
    recipe.learner_kwargs(cfg.n_envs or recipe.n_envs or cpu_count())  # a minibatch.count that can't fit fails now

    with run_dir_lock(run_dir):  # one writer per RUN_DIR, from the first read of it to the last write
        point = resume_point(run_dir, run_identity(cfg), resume=cfg.resume, n_envs=cfg.n_envs, env_kwargs=env_kwargs)
        if point.complete:
            return _already_complete(point)
        torch.set_num_threads(cfg.torch_threads or int(recipe.torch_threads()["rollout_threads"]))
        device = _device(cfg.device)
        run = _begin_session(cfg, env_id, env_kwargs, recipe, schedule, point, device, wrapper)
        return _run_session(run, env_id, env_kwargs, recipe, point, device, callbacks)


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0] if text else ''}"


def training_env_kwargs(env_id: str, recipe: Recipe, user_kwargs: dict[str, Any],
                        wrapper: RewardWrapperSpec | None) -> dict[str, Any]:
    """The kwargs the training envs are built with: the recipe's, then the user's, then the learner's γ as
    ``shaping_gamma`` (:func:`~tolman.agents.train.envs.learner_env_kwargs`). Under ``wrapper`` (``--potential``)
    the shaping's γ is the wrapper's (the recipe's), never an env kwarg."""
    if wrapper is None:
        return learner_env_kwargs(env_id, recipe.gamma, recipe.env_kwargs, user_kwargs)
    return {**recipe.env_kwargs, **user_kwargs}


def check_env_builds(env_id: str, kwargs: dict[str, Any], *, wrapper: RewardWrapperSpec | None = None,
                     modes: Sequence[str] = (), action_prior: Sequence[float] | None = None,
                     entropy_floor: float | None = None, action_floor: float | None = None,
                     prior_kl: float | None = None) -> None:
    """Build one env with the final ``kwargs`` in this process and close it, before any file or worker exists.

    A kwarg the env rejects would otherwise surface as a ``ConnectionResetError`` from the workers, its real
    error buried in their interleaved tracebacks, with a manifest already written. With ``wrapper``
    (``--potential``) the env is built inside :class:`tolman.wrappers.RewardSchedule` and reset once, so Φ is
    called; every later stage's mode in ``modes`` is passed to ``set_reward`` (a mode the env does not take, such as
    FourObjects' ``goal`` on a maze, fails here, not at the switch). A recipe's ``action_prior`` must fit the
    env's action space, its ``entropy_floor`` must be below the space's largest entropy, and an ``action_floor`` or a
    ``prior_kl`` needs a ``Discrete`` space.

    :raises ValueError: the env's own error (e.g. gym.make's ``TypeError`` for an unknown kwarg), or the
        potential's at the first reset (naming ``--potential``), or a mode ``set_reward`` rejects, or an
        ``action_prior`` of the wrong length, an ``entropy_floor`` that never binds, or an ``action_floor`` or
        ``prior_kl`` on a continuous space, on one line.
    """
    try:
        env = build_env(env_id, kwargs, wrapper)
    except Exception as exc:  # whatever the constructor raises is the answer to "do these kwargs work"
        raise ValueError(f"{env_id} cannot be built with these env kwargs: {_one_line(exc)}") from None
    try:
        if action_prior is not None:
            check_action_prior(env.action_space, action_prior)
        if entropy_floor is not None:
            check_entropy_floor(env.action_space, entropy_floor)
        if action_floor is not None:
            check_action_floor(env.action_space)
        if prior_kl is not None:
            check_prior_kl(env.action_space)
        if wrapper is not None:
            try:
                env.reset(seed=0)
            except Exception as exc:  # the potential's own error, or its non-float return
                raise ValueError(f"--potential {wrapper.potential} fails at the first reset of {env_id}: "
                                 f"{_one_line(exc)}") from None
        for mode in dict.fromkeys(modes):
            try:
                set_reward = env.get_wrapper_attr("set_reward")
            except AttributeError:
                raise ValueError(f"{env_id} has no set_reward, so it cannot switch reward modes; train it with "
                                 "--potential MODULE:FN (tolman.wrappers.RewardSchedule)") from None
            try:
                set_reward(mode)
            except ValueError as exc:
                raise ValueError(f"{env_id} does not take the schedule's stage {mode!r}: {exc}") from None
    finally:
        env.close()


def _already_complete(point: ResumePoint) -> TrainResult:
    old = point.old or {}
    print(f"tolman: {point.run_dir} is already complete at step {old.get('num_timesteps')}; not re-running",
          file=sys.stderr)
    return TrainResult(point.run_dir, "complete", int(old.get("num_timesteps", 0)), old.get("steps_per_s"), old)


def _run_session(
    run: _Run, env_id: str, env_kwargs: dict[str, Any], recipe: Recipe, point: ResumePoint, device: str,
    callbacks: Sequence[BaseCallback],
) -> TrainResult:
    """Envs, model, logger and hooks, then learn; whatever ends the session is recorded in the manifest."""
    venv: VecEnv | None = None
    try:
        # Installed before the envs start: a SIGTERM while they and the model are built (seconds, with torch's
        # imports) is a stop request too, so the run ends `interrupted` with a checkpoint, not `running`.
        with stop_on_signals("checkpointing after this rollout and its update (signal again to stop at once)") as stop:
            venv = build_vec_env_stack(run, env_id, env_kwargs, recipe, point)
            model = _build_model(run, venv, recipe, point.ckpt, device)
            _attach_logger(model, run.run_dir, point.progress_rows())
            hooks = _callbacks(run, recipe, point, callbacks)
            return _learn(run, hooks, rollout=recipe.n_steps * venv.num_envs,
                          budget=recipe.budget_timesteps(run.cfg.steps, venv.num_envs), resumed=point.ckpt is not None,
                          stop=stop)
    except BaseException as exc:
        # Anything that ends the run here (a bug, an env crash, a second Ctrl-C) leaves a manifest that says so;
        # earlier checkpoints stay valid, so the run can still be resumed.
        error = f"{type(exc).__name__}: {exc}"
        dead = worker_failure(venv, exc)  # a dead worker surfaces as a bare EOFError/BrokenPipeError: name it
        if dead is not None:
            error = f"{dead} ({error})"
        run.write_manifest(status="failed", resumable=True, error=error[:2000])
        if dead is not None:
            raise EnvWorkerDied(f"{dead}; {run.run_dir} is marked failed, continue it with --resume") from exc
        raise
    finally:
        run.evaluator.close()
        if venv is not None:
            venv.close()
