"""``train()``: one RecurrentPPO run of one env under one reward schedule, into a self-describing RUN_DIR.

RUN_DIR layout::

    manifest.json             what ran (env, kwargs, schedule with resolved steps, recipe, seed, versions, git,
                              hardware), its status, the actual step of every reward switch, measured steps/s
    checkpoints/step_<N>.zip  periodic and final checkpoints (see :mod:`tolman.agents.checkpoints`)
    eval.csv                  held-out evaluations: step, split, goal, success_rate, episode_length, return,
                              n_episodes
    progress.csv              SB3's training log (losses, unshaped rollout return and success, schedule stage)

Every file is written atomically. ``resume=True`` continues from the newest valid checkpoint at the same
schedule position (the stage comes from ``num_timesteps``); a complete run is never re-run. SIGTERM/SIGINT
stop at the next env step, write a checkpoint and mark the run ``interrupted`` (resumable).
"""

from __future__ import annotations

import importlib.util
import math
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from tolman.agents.callbacks import AtomicCSVWriter, EveryStepsCallback, ProgressCallback, StopFlagCallback, evaluate
from tolman.agents.checkpoints import Checkpoint, find_valid_checkpoint, list_checkpoints, save_checkpoint
from tolman.agents.envs import (
    EvalSplit,
    check_env_id,
    cpu_count,
    eval_split_for,
    learner_env_kwargs,
    make_vec_env,
)
from tolman.agents.manifest import git_info, hardware_info, now_iso, package_versions
from tolman.agents.recipes import Recipe, load_recipe
from tolman.agents.rnd import RNDCallback, RNDRewardWrapper
from tolman.agents.runfiles import atomic_write_csv, atomic_write_json, read_csv
from tolman.agents.schedule_callback import RewardScheduleCallback
from tolman.agents.transition_points import schedule_for_env
from tolman.schedules import Schedule

__all__ = ["EVAL_COLUMNS", "TrainConfig", "TrainResult", "default_run_dir", "train"]

EVAL_COLUMNS = ("step", "split", "goal", "success_rate", "episode_length", "return", "n_episodes")
_IDENTITY = ("env_id", "schedule", "seed", "steps", "recipe")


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
    """Budget in global env steps (summed over envs); the run stops at the first update boundary >= it."""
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
    """Episodes per evaluation; default from the recipe."""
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
    vec_env: str = "subproc"
    """``subproc`` (one process per env) or ``dummy`` (in-process; tests and debugging)."""
    start_method: str | None = None
    """multiprocessing start method for ``subproc``; default forkserver on Linux, else spawn."""
    torch_threads: int | None = None
    """Intra-op threads of the learner; default 1. On a small shared CPU, intra-op threads spin against the env
    workers: measured on 2 cores, RecurrentPPO fell from 105 to 9 steps/s going from 1 to 2 threads."""
    progress: bool | None = None
    """Progress bar: True, False, or None for "only on a terminal"."""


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


def _positive(name: str, value: Any, *, allow_zero: bool = False) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < (0 if allow_zero else 1):
        raise ValueError(f"{name} must be {'a non-negative' if allow_zero else 'a positive'} int, got {value!r}")


def _validate(cfg: TrainConfig) -> None:
    if isinstance(cfg.steps, bool) or not isinstance(cfg.steps, int) or cfg.steps <= 0:
        raise ValueError(f"steps must be a positive number of env steps, got {cfg.steps!r}")
    if isinstance(cfg.seed, bool) or not isinstance(cfg.seed, int) or cfg.seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {cfg.seed!r}")
    _positive("n_envs", cfg.n_envs)
    _positive("checkpoint_every", cfg.checkpoint_every)
    _positive("eval_every", cfg.eval_every, allow_zero=True)
    _positive("eval_episodes", cfg.eval_episodes)
    _positive("torch_threads", cfg.torch_threads)
    for name in ("ent_before", "ent_after"):
        value = getattr(cfg, name)
        if value is not None and not (isinstance(value, int | float) and value >= 0 and math.isfinite(value)):
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    if cfg.device not in ("cpu", "cuda", "auto") and not str(cfg.device).startswith("cuda:"):
        raise ValueError(f"device must be cpu, cuda or auto, got {cfg.device!r}")
    if str(cfg.device).startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"device {cfg.device!r} requested but torch sees no CUDA device")
    if cfg.vec_env not in ("subproc", "dummy"):
        raise ValueError(f"vec_env must be 'subproc' or 'dummy', got {cfg.vec_env!r}")


# ---------------------------------------------------------------------------------------------- run state


class _Run:
    """The mutable state of one training session: manifest, eval table, envs, model."""

    def __init__(self, cfg: TrainConfig, recipe: Recipe, schedule: Schedule, run_dir: Path) -> None:
        self.cfg = cfg
        self.recipe = recipe
        self.schedule = schedule
        self.run_dir = run_dir
        self.manifest: dict[str, Any] = {}
        self.eval_rows: list[dict[str, Any]] = []
        self.eval_venv: VecEnv | None = None
        self.eval_split: EvalSplit = eval_split_for(cfg.env_id)
        self.model: Any = None
        self.schedule_cb: RewardScheduleCallback | None = None
        self.progress_cb: ProgressCallback | None = None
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
        if self.progress_cb is not None and self.progress_cb.model is not None:
            rate = self.progress_cb.steps_per_s
            if math.isfinite(rate):
                self.session["steps_per_s"] = round(rate, 2)
                self.session["end_step"] = int(self.model.num_timesteps)
                self.manifest["steps_per_s"] = round(rate, 2)
        self.manifest["updated_at"] = now_iso()
        atomic_write_json(self.run_dir / "manifest.json", self.manifest)

    # ----------------------------------------------------------------- checkpoints
    def checkpoint(self, model: Any) -> None:
        if self.last_checkpoint_step == model.num_timesteps:
            return
        with self._paused():
            self._checkpoint(model)

    @contextmanager
    def _paused(self) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            if self.progress_cb is not None:
                self.progress_cb.paused_s += time.perf_counter() - t0

    def _checkpoint(self, model: Any) -> None:
        state = {
            "stage_switches": list(self.schedule_cb.stage_switches) if self.schedule_cb else [],
            "steps": self.cfg.steps,
            "schedule": self.schedule.to_dict(),
        }
        vecnormalize = model.get_vec_normalize_env()
        path = save_checkpoint(
            model, self.run_dir, state, rnd_state=self.rnd.state_dict() if self.rnd else None,
            vecnormalize=vecnormalize,
        )
        self.last_checkpoint_step = int(model.num_timesteps)
        checkpoints = [c for c in self.manifest.get("checkpoints", []) if c != path.name]
        self.write_manifest(checkpoints=[*checkpoints, path.name])

    # ----------------------------------------------------------------- evaluation
    def evaluate(self, model: Any) -> None:
        step = int(model.num_timesteps)
        if any(int(r["step"]) == step for r in self.eval_rows):
            return
        with self._paused():
            self._evaluate(model, step)

    def _evaluate(self, model: Any, step: int) -> None:
        split = self.eval_split
        if self.eval_venv is None:
            kwargs = {**self.manifest["env"]["kwargs"], **split.kwargs, "reward": "sparse"}
            n = min(4, self.eval_episodes)
            self.eval_venv = make_vec_env(split.env_id, kwargs, n, vec_env="dummy", monitor=False)
        episodes = self.eval_episodes
        if split.per_goal:
            # CrossMaze's eval split cycles goals 0, 1, 2 per env: whole cycles give every goal equal episodes.
            per_env = 3 * math.ceil(episodes / (3 * self.eval_venv.num_envs))
            episodes = per_env * self.eval_venv.num_envs
        results = evaluate(
            model, self.eval_venv, episodes, deterministic=bool(self.recipe.eval["deterministic"]),
            seed=self.cfg.seed + 1_000_003,
        )
        self.eval_rows.extend(_eval_rows(step, split, results, self._held_out_goal()))
        atomic_write_csv(self.run_dir / "eval.csv", self.eval_rows, EVAL_COLUMNS)

    def _held_out_goal(self) -> int | None:
        if not self.eval_split.per_goal or self.eval_venv is None:
            return None
        try:
            return int(self.eval_venv.get_attr("held_out_goal", indices=[0])[0])
        except (AttributeError, TypeError, ValueError):
            return None

    @property
    def eval_episodes(self) -> int:
        return int(self.cfg.eval_episodes or self.recipe.eval["episodes"])

    def close(self) -> None:
        if self.eval_venv is not None:
            self.eval_venv.close()
            self.eval_venv = None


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


def _eval_rows(step: int, split: EvalSplit, results: list[dict[str, Any]], held_out: int | None) -> list[dict]:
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


# ---------------------------------------------------------------------------------------------- signals


@contextmanager
def _stop_on_signals() -> Iterator[dict[str, str | None]]:
    """Turn the first SIGTERM/SIGINT into a stop request; a second one interrupts at once."""
    flag: dict[str, str | None] = {"signal": None}
    if threading.current_thread() is not threading.main_thread():
        yield flag  # signal handlers can only be installed from the main thread
        return

    def handler(signum: int, frame: Any) -> None:
        if flag["signal"] is not None:
            raise KeyboardInterrupt
        flag["signal"] = signal.Signals(signum).name
        print(f"\ntolman: {flag['signal']} received; checkpointing at the next env step", file=sys.stderr,
              flush=True)

    previous = {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield flag
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


# ---------------------------------------------------------------------------------------------- train


def _read_manifest(path: Path) -> dict[str, Any] | None:
    import json

    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot read {path}: {exc}") from None


def _check_same_run(old: dict[str, Any], identity: dict[str, Any], run_dir: Path) -> None:
    for key in _IDENTITY:
        if old.get("config", {}).get(key) != identity[key]:
            raise ValueError(
                f"{run_dir} holds a run with {key}={old.get('config', {}).get(key)!r}, not {identity[key]!r}; "
                "resume it with the same arguments or choose another --out"
            )


def _build_model(run: _Run, venv: VecEnv, ckpt: Checkpoint | None, device: str) -> Any:
    recipe, cfg = run.recipe, run.cfg
    if ckpt is None:
        return RecurrentPPO(
            recipe.policy, venv, seed=cfg.seed, device=device, verbose=0,
            policy_kwargs=recipe.resolved_policy_kwargs(), **recipe.learner_kwargs(venv.num_envs),
        )
    model = RecurrentPPO.load(ckpt.path, env=venv, device=device)
    # The saved _last_obs belongs to the old processes' episodes; None makes learn() reset the new envs
    # (in the mode the schedule is in at this step) and zero the LSTM state.
    model._last_obs = None
    # Fresh episodes after a resume, not a replay of the ones the run already saw.
    model.set_random_seed(cfg.seed + ckpt.step)
    return model


def train(config: TrainConfig, *, callbacks: Sequence[BaseCallback] = ()) -> TrainResult:
    """Train (or resume) the run ``config`` describes; see the module docstring for what RUN_DIR holds.

    :param callbacks: extra SB3 callbacks, run after the trainer's own (which include the reward schedule).

    :raises ValueError: bad configuration (unknown env / schedule / recipe, negative steps, a RUN_DIR that
        holds a different run, or an existing run without ``resume``), before any env is started.
    """
    cfg = config
    _validate(cfg)
    check_env_id(cfg.env_id)
    recipe = load_recipe(cfg.recipe, cfg.env_id)
    schedule = schedule_for_env(cfg.schedule, cfg.env_id, cfg.steps)
    run_dir = Path(cfg.out) if cfg.out is not None else default_run_dir(cfg.env_id, cfg.schedule, cfg.seed)
    identity = {"env_id": cfg.env_id, "schedule": cfg.schedule, "seed": cfg.seed, "steps": cfg.steps,
                "recipe": cfg.recipe}

    old = _read_manifest(run_dir / "manifest.json")
    if old is not None:
        if old.get("status") == "complete":
            print(f"tolman: {run_dir} is already complete at step {old.get('num_timesteps')}; not re-running",
                  file=sys.stderr)
            return TrainResult(run_dir, "complete", int(old.get("num_timesteps", 0)), old.get("steps_per_s"), old)
        if not cfg.resume:
            raise ValueError(
                f"{run_dir} already holds a run (status {old.get('status')!r}); pass --resume to continue it "
                "or choose another --out"
            )
        _check_same_run(old, identity, run_dir)
        if cfg.n_envs is not None and cfg.n_envs != old.get("n_envs"):
            raise ValueError(f"{run_dir} was trained with n_envs={old.get('n_envs')}; resume needs the same")
    elif run_dir.exists() and any(run_dir.iterdir()) and not cfg.resume:
        raise ValueError(f"{run_dir} exists and is not empty but has no manifest.json; choose another --out")

    ckpt = find_valid_checkpoint(run_dir) if old is not None else None
    if old is not None and ckpt is None:
        print(f"tolman: warning: no valid checkpoint in {run_dir}; restarting from step 0", file=sys.stderr)
    start = ckpt.step if ckpt else 0
    for step, path in list_checkpoints(run_dir) if old is not None else ():
        if step > start:  # newer than the newest valid one, so unreadable: keep it for inspection, out of the way
            path.rename(path.with_name(path.name + ".corrupt"))
    n_envs = int(old["n_envs"]) if old is not None else int(cfg.n_envs or recipe.n_envs or cpu_count())
    torch.set_num_threads(cfg.torch_threads or 1)
    device = "cuda" if cfg.device == "auto" and torch.cuda.is_available() else cfg.device
    device = "cpu" if device == "auto" else device

    env_kwargs = learner_env_kwargs(cfg.env_id, recipe.gamma, recipe.env_kwargs, cfg.env_kwargs)
    run_dir.mkdir(parents=True, exist_ok=True)
    run = _Run(cfg, recipe, schedule, run_dir)
    # Timelines are rewound to the checkpoint: rows after it belong to a future that did not happen.
    run.eval_rows = [r for r in read_csv(run_dir / "eval.csv") if int(r["step"]) <= start] if old else []
    progress_rows = [r for r in read_csv(run_dir / "progress.csv")
                     if int(float(r.get("time/total_timesteps") or 0)) <= start] if old else []

    sessions = list(old.get("sessions", [])) if old else []
    run.session = {"started_at": now_iso(), "start_step": start, "end_step": start, "steps_per_s": None}
    sessions.append(run.session)
    split = run.eval_split
    run.manifest = {
        "format": 1,
        "run_name": run_dir.name,
        "config": identity,
        "env": {"id": cfg.env_id, "kwargs": env_kwargs},
        "eval_env": {"id": split.env_id, "kwargs": {**env_kwargs, **split.kwargs}, "split": split.split},
        "schedule": {"spec": cfg.schedule, **schedule.to_dict(),
                     "stage_modes_by_step": [[0, schedule.stages[0]],
                                             *[[t, m] for t, m in zip(schedule.switch_steps, schedule.stages[1:],
                                                                      strict=True)]]},
        "ent_before": cfg.ent_before,
        "ent_after": cfg.ent_after,
        "seed": cfg.seed,
        "steps": cfg.steps,
        "num_timesteps": start,
        "n_envs": n_envs,
        "vec_env": cfg.vec_env,
        "recipe": recipe.to_dict(),
        "versions": package_versions(),
        "git": git_info(),
        "hardware": hardware_info(device),
        "status": "running",
        "resumable": True,
        "stage_switches": list(ckpt.state.get("stage_switches", [])) if ckpt else [],
        "steps_per_s": None,
        "checkpoints": [c for c in (old or {}).get("checkpoints", []) if ckpt and
                        int(c.removeprefix("step_").removesuffix(".zip")) <= start],
        "sessions": sessions,
        "created_at": (old or {}).get("created_at", now_iso()),
    }
    run.write_manifest()

    venv: VecEnv | None = None
    try:
        venv = make_vec_env(cfg.env_id, {**env_kwargs, "reward": schedule.mode_at(start)}, n_envs,
                            vec_env=cfg.vec_env, start_method=cfg.start_method)
        if schedule.intrinsic == "rnd":
            rnd_settings = {k: v for k, v in recipe.rnd.items()}
            run.rnd = RNDRewardWrapper(venv, seed=cfg.seed, **rnd_settings)
            if ckpt is not None and ckpt.rnd_state is not None:
                run.rnd.load_state_dict(ckpt.rnd_state)
            venv = run.rnd
        elif schedule.intrinsic is not None:
            raise ValueError(f"schedule {cfg.schedule!r} asks for unknown intrinsic reward {schedule.intrinsic!r}")
        if recipe.normalize is not None:
            # Below the model, above RND and the Monitors: the learner sees normalised rewards, the logs do not.
            if ckpt is not None and ckpt.vecnormalize is not None:
                ckpt.vecnormalize.set_venv(venv)
                venv = ckpt.vecnormalize
            else:
                venv = VecNormalize(venv, gamma=recipe.gamma, **recipe.normalize)
        model = _build_model(run, venv, ckpt, device)
        run.model = model
        if ckpt is not None:
            run.last_checkpoint_step = ckpt.step
        writer = AtomicCSVWriter(run_dir / "progress.csv", progress_rows)
        formats: list[Any] = [writer]
        if importlib.util.find_spec("tensorboard") is not None:  # optional dependency
            from stable_baselines3.common.logger import TensorBoardOutputFormat

            formats.append(TensorBoardOutputFormat(str(run_dir / "tensorboard")))
        model.set_logger(Logger(folder=str(run_dir), output_formats=formats))

        run.schedule_cb = RewardScheduleCallback(
            schedule, stage_switches=run.manifest["stage_switches"], ent_before=cfg.ent_before,
            ent_after=cfg.ent_after,
        )
        run.progress_cb = ProgressCallback(
            cfg.steps, lambda n: f"{schedule.stage_at(n)}:{schedule.mode_at(n)}", enabled=cfg.progress
        )
        rollout = recipe.n_steps * n_envs
        checkpoint_every = cfg.checkpoint_every or max(rollout, cfg.steps // 10)
        eval_every = cfg.steps // 10 if cfg.eval_every is None else cfg.eval_every
        hooks: list[BaseCallback] = [run.schedule_cb]
        if run.rnd is not None:
            hooks.append(RNDCallback(run.rnd))
        hooks.append(EveryStepsCallback(checkpoint_every, run.checkpoint))
        if eval_every > 0:
            fresh_eval = not any(int(r["step"]) == start for r in run.eval_rows)
            hooks.append(EveryStepsCallback(max(eval_every, 1), run.evaluate, at_start=fresh_eval))
        hooks.append(run.progress_cb)
        hooks.extend(callbacks)

        with _stop_on_signals() as stop:
            hooks.append(StopFlagCallback(lambda: stop["signal"] is not None))
            remaining = max(cfg.steps - model.num_timesteps, 0)
            if remaining > 0:
                model.learn(
                    total_timesteps=remaining, callback=CallbackList(hooks),
                    reset_num_timesteps=ckpt is None, log_interval=max(1, min(2048, cfg.steps // 20) // rollout),
                    progress_bar=False,
                )
            if stop["signal"] is not None:
                run.checkpoint(model)
                run.write_manifest(status="interrupted", resumable=True, interrupted_by=stop["signal"])
                print(f"tolman: stopped by {stop['signal']} at step {model.num_timesteps}; checkpoint written, "
                      f"continue with --resume", file=sys.stderr)
                return _result(run, "interrupted")
        run.evaluate(model)
        run.checkpoint(model)
        run.write_manifest(status="complete", resumable=False, finished_at=now_iso())
        return _result(run, "complete")
    except BaseException as exc:
        # Anything that ends the run here (a bug, an env crash, a second Ctrl-C) leaves a manifest that says so;
        # earlier checkpoints stay valid, so the run can still be resumed.
        run.write_manifest(status="failed", resumable=True, error=f"{type(exc).__name__}: {exc}"[:2000])
        raise
    finally:
        run.close()
        if venv is not None:
            venv.close()


def _result(run: _Run, status: str) -> TrainResult:
    return TrainResult(
        run_dir=run.run_dir,
        status=status,
        num_timesteps=int(run.model.num_timesteps),
        steps_per_s=run.manifest.get("steps_per_s"),
        manifest=dict(run.manifest),
    )


def config_dict(cfg: TrainConfig) -> dict[str, Any]:
    """JSON-ready form of a config (Paths as strings)."""
    data = asdict(cfg)
    data["out"] = str(cfg.out) if cfg.out is not None else None
    return data
