"""Issue 23's room diagnosis: does a room policy tell the target from the other object?

A policy that walks into whichever object it meets first succeeds in about half the episodes it touches something
in, so the rooms' success is capped near 0.5 until the policy uses its goal input. This script reads that from
committed ``eval.csv`` files, including those written before ``terminated_rate`` (which gives the touch share
directly); whether a checkpoint acts on its goal is ``tolman probe goal-use`` (the same episodes with the true and a
shifted goal).

* ``table RUN_DIR...``: from each run's final held-out evaluation (``eval.csv``, committed), the shares of episodes
  that touched the target (success), the wrong object and nothing (timeout), and the touch accuracy
  target / (target + wrong) with its exact (Clopper–Pearson) 95 % interval. The wrong share is recovered from the
  unshaped mean return, exactly for the room's rewards (+10 target, -1 wrong, -0.1 at the timeout, -0.01 per
  step): ``R = 10.1 s - 0.9 w - 0.1 - 0.01 L``.

    python scripts/room_touches.py table results/tuning-maze/runs-K-room/*
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from tolman.agents.leaderboard.tables import clopper_pearson

TARGET, WRONG, TIMEOUT, LIVING = 10.0, -1.0, -0.1, 0.01


def touches(success: float, mean_return: float, mean_length: float) -> tuple[float, float]:
    """(wrong share, timeout share) of an evaluation, from its success share, mean unshaped return and length."""
    wrong = ((TARGET - TIMEOUT) * success + TIMEOUT - LIVING * mean_length - mean_return) / (-WRONG + TIMEOUT)
    return wrong, 1.0 - success - wrong


def table(run_dirs: list[Path]) -> None:
    print("| run | held-out success | wrong object | timeout | touch accuracy [95 % CI] |")
    print("|---|---|---|---|---|")
    pooled: dict[str, list[int]] = {}
    for run_dir in run_dirs:
        rows = [r for r in csv.DictReader(open(run_dir / "eval.csv")) if r["goal"] == "all"]
        if not rows:
            sys.exit(f"room_touches: {run_dir} has no 'all' evaluations")
        last = rows[-1]
        n = int(last["n_episodes"])
        success = float(last["success_rate"])
        wrong, timeout = touches(success, float(last["return"]), float(last["episode_length"]))
        hits, touched = round(success * n), round((success + wrong) * n)
        low, high = clopper_pearson(hits / touched, touched)
        print(f"| {run_dir.parent.name}/{run_dir.name} | {success:.3f} | {wrong:.3f} | {timeout:.3f} | "
              f"{hits / touched:.2f} [{low:.2f}, {high:.2f}] of {touched} |")
        group = pooled.setdefault(run_dir.parent.name, [0, 0])
        group[0] += hits
        group[1] += touched
    for name, (hits, touched) in pooled.items():
        low, high = clopper_pearson(hits / touched, touched)
        print(f"| {name}, pooled | | | | {hits / touched:.2f} [{low:.2f}, {high:.2f}] of {touched} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("table", help="touch shares and accuracy from run directories' eval.csv")
    t.add_argument("run_dirs", nargs="+", type=Path)
    args = parser.parse_args()
    table(args.run_dirs)


if __name__ == "__main__":
    main()
