"""``tolman evaluate``: argument parsing only; the work is :func:`tolman.agents.evaluate.runner.evaluate_agent`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from tolman.validation import json_object

__all__ = ["add_evaluate_parser", "main", "run_evaluate"]


def add_evaluate_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``evaluate`` to the ``tolman`` subcommands; sets ``func``."""
    parser = subparsers.add_parser(
        "evaluate",
        help="evaluate an agent you bring on the trainer's held-out protocol, into a RUN_DIR the leaderboard reads",
        description="Run the held-out evaluation tolman train runs (the spec's split, per-goal seeded episodes, "
                    "episode and tight limits) on a policy of your own, an SB3 model or a series of them, and "
                    "write RUN_DIR/manifest.json and eval.csv for tolman leaderboard.",
    )
    parser.add_argument("--env", required=True, help="env id, e.g. Tolman/CrossMaze-v0")
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument("--policy", metavar="SPEC",
                       help="random, package.module:factory, path/to/file.py:factory (an object with reset(seed) "
                            "and act(obs, info)), or an SB3 / sb3-contrib model .zip")
    which.add_argument("--checkpoints", metavar="GLOB",
                       help="SB3 model zips to evaluate as a learning curve, e.g. 'ckpts/step_*.zip'; steps from "
                            "step_<N> in the names or a steps.json {file: step} beside them")
    parser.add_argument("--out", type=Path, required=True, help="RUN_DIR to write (new, or an earlier tolman "
                                                                "evaluate run of the same arguments)")
    parser.add_argument("--episodes", type=int, default=12,
                        help="episodes per evaluation, rounded up as the trainer rounds them (default: 12, the "
                             "maze recipes')")
    parser.add_argument("--seed", type=int, default=0, help="run seed; the episodes are a trained run's of this "
                                                            "seed (default: 0)")
    parser.add_argument("--env-kwargs", type=str, default=None,
                        help='env kwargs as JSON, e.g. \'{"held_out_goal": 2}\'')
    parser.add_argument("--steps", type=str, default=None,
                        help="training steps behind the agent (default: 0 for a policy, a model's num_timesteps, a "
                             "series' last step)")
    parser.add_argument("--schedule", default="external",
                        help="the schedule the agent was trained under: external (default) or external:NAME, or a "
                             "tolman spec such as s2d-c1 (needs --steps)")
    parser.add_argument("--label", default=None,
                        help="the agent's name; its leaderboard recipe is external:LABEL (default: random, the "
                             "factory's label attribute or name, or the model's algorithm)")
    parser.add_argument("--deterministic", action="store_true", help="greedy actions of a model (default: sampled)")
    parser.add_argument("--progress", action="store_true", help="a line per evaluated step on stderr")
    parser.set_defaults(func=run_evaluate)
    return parser


def _env_kwargs(text: str | None) -> dict[str, Any]:
    return json_object("--env-kwargs", text)


def run_evaluate(args: argparse.Namespace) -> int:
    """Evaluate; bad input (a bad ``--policy`` included) raises ``ValueError`` (exit 2)."""
    from tolman.agents.evaluate.runner import describe, evaluate_agent
    from tolman.schedules import parse_steps

    steps = None
    if args.steps is not None:
        try:
            steps = parse_steps(args.steps)
        except ValueError as exc:
            raise ValueError(f"--steps: {exc}") from None
    result = evaluate_agent(
        args.env, args.out, policy=args.policy, checkpoints=args.checkpoints, episodes=args.episodes,
        seed=args.seed, env_kwargs=_env_kwargs(args.env_kwargs), steps=steps, schedule=args.schedule,
        label=args.label, deterministic=args.deterministic, progress=args.progress,
    )
    print(describe(result))
    print(f"complete: {result.run_dir} ({result.manifest['config']['recipe']}, {len(result.steps)} evaluation"
          f"{'s' if len(result.steps) != 1 else ''})")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m tolman.agents.evaluate.cli`` = ``tolman evaluate`` (works before the subcommand is registered)."""
    parser = argparse.ArgumentParser(prog="tolman")
    add_evaluate_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["evaluate", *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:
        print(f"tolman: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
