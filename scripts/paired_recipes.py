"""Two recipes compared run against run: the same env, schedule and seed under a candidate and a baseline recipe.

A tuning candidate changes the recipe, not the schedule, so ``tolman leaderboard --paired-csv`` (which pairs
schedules within one recipe) does not apply. Here a pair is a complete run of each recipe with the same schedule
and seed; the difference is candidate − baseline in a final evaluation metric (``success_rate`` by default), with
a 95 % percentile bootstrap over seeds (20,000 draws, seeded) and the two-sided sign-flip test: the leaderboard's
own paired statistics (:func:`tolman.agents.leaderboard.paired.paired_bootstrap`, :func:`~.sign_flip_p`).

    python scripts/paired_recipes.py --candidate results/tuning-maze/runs-K-room-auxr-sw50k \
        results/tuning-maze/runs-K-room-auxr-sw50k-more --baseline results/tuning-maze/runs-K-room-auxr-n64 \
        results/tuning-maze/runs-K-room-auxr-n64-more

prints one Markdown row per pair, then one line per schedule: pairs, wins and losses, the mean difference and its
CI, the p-value.
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from tolman.agents.leaderboard.paired import paired_bootstrap, sign_flip_p
from tolman.agents.rundir.results import find_run_dirs, read_run

DRAWS = 20_000


def final_by_pair(paths: list[str], metric: str) -> dict[tuple[str, int], float]:
    """``(schedule, seed) -> metric`` at the final evaluation, complete runs only.

    :raises ValueError: two complete runs with one schedule and seed (a pair would be a guess).
    """
    out: dict[tuple[str, int], float] = {}
    for run_dir in find_run_dirs([Path(p) for p in paths]):
        run = read_run(run_dir)
        value = run.final.get(metric)
        if run.status != "complete" or value is None:
            continue
        schedule = run.manifest.get("schedule")
        key = (str(schedule.get("spec") if isinstance(schedule, dict) else schedule), int(run.manifest["seed"]))
        if key in out:
            raise ValueError(f"two complete runs of schedule {key[0]}, seed {key[1]} under {', '.join(paths)}")
        out[key] = value
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--candidate", nargs="+", required=True, help="RUN_DIRs (or folders) of the candidate")
    parser.add_argument("--baseline", nargs="+", required=True, help="RUN_DIRs (or folders) of the baseline")
    parser.add_argument("--metric", default="success_rate", help="an eval.csv column (default success_rate)")
    args = parser.parse_args(argv)
    try:
        candidate = final_by_pair(args.candidate, args.metric)
        baseline = final_by_pair(args.baseline, args.metric)
    except ValueError as exc:
        print(f"paired_recipes: {exc}", file=sys.stderr)
        return 2
    pairs: dict[str, list[tuple[int, float, float]]] = defaultdict(list)
    for (schedule, seed), value in sorted(candidate.items()):
        if (schedule, seed) in baseline:
            pairs[schedule].append((seed, baseline[(schedule, seed)], value))
    if not pairs:
        print("paired_recipes: no schedule and seed has a complete run under both", file=sys.stderr)
        return 2
    print(f"| schedule | seed | baseline {args.metric} | candidate | difference |")
    print("|---|---|---|---|---|")
    for schedule, rows in pairs.items():
        for seed, base, cand in rows:
            print(f"| {schedule} | {seed} | {base:.3f} | {cand:.3f} | {cand - base:+.3f} |")
    for schedule, rows in pairs.items():
        diffs = np.array([cand - base for _, base, cand in rows])
        low, high, _, _ = paired_bootstrap(diffs, (diffs > 0).astype(float), DRAWS, seed=0)
        p = sign_flip_p(diffs)
        print(f"{schedule}: {len(diffs)} pairs, {int((diffs > 0).sum())} up, {int((diffs < 0).sum())} down, "
              f"mean difference {diffs.mean():+.3f} [{low:+.3f}, {high:+.3f}], sign-flip p {p:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
