"""The ``tolman`` command line. Each subcommand lives in its own module and only parses arguments.

Bad input ends with a one-line ``tolman: error: ...`` message and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

#: (module, function) pairs that add one subcommand each: ``add(subparsers)`` sets ``func`` on its parser.
SUBCOMMANDS: tuple[tuple[str, str], ...] = (
    ("tolman.bench", "add_bench_parser"),
    ("tolman.gallery", "add_gallery_parser"),
    ("tolman.agents.train.cli", "add_train_parser"),
    ("tolman.agents.evaluate.cli", "add_evaluate_parser"),
    ("tolman.agents.leaderboard.curves", "add_curves_parser"),
    ("tolman.probes.cli", "add_probe_parser"),
    ("tolman.agents.sweep.cli", "add_sweep_parser"),
    ("tolman.agents.leaderboard.cli", "add_leaderboard_parser"),
    ("tolman.agents.leaderboard.power", "add_power_parser"),
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tolman", description="tolman: headless 3D Tolman mazes, reward schedules and recurrent-PPO training."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for module, func in SUBCOMMANDS:
        getattr(importlib.import_module(module), func)(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:  # every subcommand's bad input (RunDirLocked, a subclass, too)
        print(f"tolman: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tolman: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
