"""How much of a room run's training success survives the unseen walls.

Training success is ``rollout/success_rate`` in ``progress.csv`` (SB3's share of successes over the last 100
training episodes, on RoomSeen's walls, the same stochastic policy the evaluation uses), averaged over the run's
last ``--rows`` logged rollouts; held-out success is the final row of ``eval.csv`` (40 episodes on RoomUnseen's
walls). The gap is held-out minus training, per run and as a mean per schedule.

    python scripts/transfer_gap.py results/tuning-maze/runs-K-room-auxr-n64 \
        results/tuning-maze/runs-K-room-auxr-n64-more

prints one Markdown row per run, then per schedule the runs, the mean of each figure and of the gap, with the
gap's standard error over runs.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections import defaultdict
from pathlib import Path

from tolman.agents.rundir.results import find_run_dirs, read_run


def training_success(run_dir: Path, rows: int) -> float | None:
    """The mean ``rollout/success_rate`` of the last ``rows`` rollouts that logged one (None: none did)."""
    with open(run_dir / "progress.csv", newline="") as f:
        values = [float(r["rollout/success_rate"]) for r in csv.DictReader(f) if r.get("rollout/success_rate")]
    return sum(values[-rows:]) / len(values[-rows:]) if values else None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="+", help="RUN_DIRs or folders of them")
    parser.add_argument("--rows", type=int, default=5, help="logged rollouts averaged (default 5)")
    args = parser.parse_args(argv)
    if args.rows < 1:
        print("transfer_gap: --rows must be at least 1", file=sys.stderr)
        return 2
    runs = find_run_dirs([Path(p) for p in args.paths])
    if not runs:
        print("transfer_gap: no RUN_DIR (a folder with manifest.json) under the paths given", file=sys.stderr)
        return 2
    gaps: dict[str, list[tuple[float, float]]] = defaultdict(list)
    print("| run | training success (RoomSeen) | held-out success (RoomUnseen) | gap |")
    print("|---|---|---|---|")
    for run_dir in runs:
        run = read_run(run_dir)
        train, held_out = training_success(run_dir, args.rows), run.final.get("success_rate")
        if train is None or held_out is None:
            continue
        schedule = run.manifest.get("schedule")
        gaps[str(schedule.get("spec") if isinstance(schedule, dict) else schedule)].append((train, held_out))
        print(f"| {run_dir.name} | {train:.3f} | {held_out:.3f} | {held_out - train:+.3f} |")
    for schedule, pairs in sorted(gaps.items()):
        n = len(pairs)
        diffs = [h - t for t, h in pairs]
        mean = sum(diffs) / n
        se = math.sqrt(sum((d - mean) ** 2 for d in diffs) / (n - 1) / n) if n > 1 else float("nan")
        print(f"{schedule}: {n} runs, training {sum(t for t, _ in pairs) / n:.3f}, held-out "
              f"{sum(h for _, h in pairs) / n:.3f}, gap {mean:+.3f} (SE {se:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
