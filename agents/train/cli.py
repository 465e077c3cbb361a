"""``tolman train``: argument parsing only; the work is :func:`tolman.agents.train.trainer.train`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from tolman.agents.train.config import VEC_ENV_KINDS
from tolman.schedules import parse_steps
from tolman.validation import json_object

__all__ = ["add_train_parser", "run_train"]

#: Exit codes after a signal stop, as a shell reports a process killed by that signal (128 + signal number).
_SIGNAL_EXIT = {"SIGINT": 130, "SIGTERM": 143}


def add_train_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``train`` to the ``tolman`` subcommands; sets ``func``."""
    parser = subparsers.add_parser(
        "train",
        help="train RecurrentPPO (or PPO) on a maze or any Gymnasium env under a reward schedule",
        description="Train (or resume) one run: one env, one reward schedule, one seed, into RUN_DIR.",
    )
    parser.add_argument("--env", required=True, help="env id, e.g. Tolman/CrossMaze-v0")
    parser.add_argument("--schedule", default="sparse",
                        help="sparse, dense, rnd, s2d-c1..3, d2s-c1..3, s2d@T, d2s@T or MODE>MODE@T1>... "
                             "(default: sparse)")
    parser.add_argument("--seed", type=int, default=0, help="seed (default: 0)")
    parser.add_argument("--steps", type=str, required=True,
                        help="budget in global env steps: 100000, 250k, 1M; rounded up to whole rollouts "
                             "(n_steps x n_envs), resumed or not")
    parser.add_argument("--out", type=Path, default=None,
                        help="RUN_DIR (default: runs/{env}__{schedule}__{seed})")
    parser.add_argument("--recipe", default="default", help="default, paper or a YAML path (default: default)")
    parser.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: recipe, else CPU count)")
    parser.add_argument("--checkpoint-every", type=str, default=None,
                        help="checkpoint period in env steps (default: steps/10)")
    parser.add_argument("--eval-every", type=str, default=None,
                        help="held-out evaluation period in env steps; 0 = only at the end (default: steps/10)")
    parser.add_argument("--eval-episodes", type=int, default=None, help="episodes per evaluation (default: recipe)")
    parser.add_argument("--eval-episode-limit", type=int, default=None,
                        help="the most steps an evaluation episode runs (default 5000; 500, the tight limit, makes "
                             "frequent evaluations cheap)")
    parser.add_argument("--resume", action="store_true", help="continue RUN_DIR from its newest valid checkpoint")
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda", "auto"), help="learner device")
    parser.add_argument("--ent-before", type=float, default=None, help="entropy coefficient before T1")
    parser.add_argument("--ent-after", type=float, default=None, help="entropy coefficient from T1 on")
    parser.add_argument("--env-kwargs", type=str, default=None,
                        help='extra env kwargs as JSON, e.g. \'{"obs_width": 32, "obs_height": 18}\'')
    parser.add_argument("--vec-env", default=None, choices=VEC_ENV_KINDS,
                        help="vector env of the training envs (default: the recipe's vec_env.kind, 'shared': a worker "
                             "process per CPU, each stepping a block of envs; 'subproc': SB3's one process per env; "
                             "'dummy': in-process)")
    parser.add_argument("--potential", default=None, metavar="MODULE:FN",
                        help="potential (obs, info) -> float for an env that does not shape its own rewards (any "
                             "Gymnasium id): the schedule is applied by tolman.wrappers.RewardSchedule, e.g. "
                             "tolman.testbeds:lunar_pad_distance")
    parser.add_argument("--success", default=None, metavar="MODULE:FN",
                        help="with --potential: success predicate (obs, reward, terminated, truncated, info) -> bool "
                             "for info['is_success'], e.g. tolman.testbeds:terminated_with_reward (default: the "
                             "env's own is_success)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run_train)
    return parser


def _steps(name: str, text: str, *, allow_zero: bool = False) -> int:
    """A step count flag: ``250k``, ``1M``...; every error names the flag."""
    try:
        value = parse_steps(text)
    except ValueError as exc:
        raise ValueError(f"{name}: {exc}") from None
    if value == 0 and not allow_zero:
        raise ValueError(f"{name} must be > 0 steps, got {text!r}")
    return value


def _optional_steps(name: str, text: str | None, *, allow_zero: bool = False) -> int | None:
    return None if text is None else _steps(name, text, allow_zero=allow_zero)


def run_train(args: argparse.Namespace) -> int:
    """Build a :class:`TrainConfig` from ``args`` and train; bad input raises ``ValueError`` (exit 2)."""
    from tolman.agents.train import TrainConfig, train
    from tolman.agents.train.vec_env_guard import EnvWorkerDied

    steps = _steps("--steps", args.steps)
    env_kwargs = json_object("--env-kwargs", args.env_kwargs)
    config = TrainConfig(
        env_id=args.env,
        schedule=args.schedule,
        seed=args.seed,
        steps=steps,
        out=args.out,
        recipe=args.recipe,
        n_envs=args.n_envs,
        checkpoint_every=_optional_steps("--checkpoint-every", args.checkpoint_every),
        eval_every=_optional_steps("--eval-every", args.eval_every, allow_zero=True),
        eval_episodes=args.eval_episodes,
        eval_episode_limit=args.eval_episode_limit,
        resume=args.resume,
        device=args.device,
        ent_before=args.ent_before,
        ent_after=args.ent_after,
        env_kwargs=env_kwargs,
        vec_env=args.vec_env,
        progress=False if args.no_progress else None,
        potential=args.potential,
        success=args.success,
    )
    try:
        result = train(config)
    except EnvWorkerDied as exc:  # not bad input (exit 2), and not a bug to show a traceback for
        print(f"tolman: error: {exc}", file=sys.stderr)
        return 1
    print(f"{result.status}: {result.run_dir} at step {result.num_timesteps}"
          + (f" ({result.steps_per_s} steps/s)" if result.steps_per_s else ""))
    if result.status == "interrupted":
        return _SIGNAL_EXIT.get(str(result.manifest.get("interrupted_by")), 1)
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m tolman.agents.train.cli`` = ``tolman train`` (works even where other subcommands are absent)."""
    parser = argparse.ArgumentParser(prog="tolman")
    add_train_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["train", *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:
        print(f"tolman: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
