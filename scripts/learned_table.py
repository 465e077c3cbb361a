"""Issue 23's table: which runs learned, per seed, from their eval.csv files.

"Learned" is the issue's measure: ``success_tight`` (success within the tight limit, 500 steps in the cross maze)
on the trained goals at the final evaluation at least 0.75. "First" is the step of the first evaluation at that
level (steps-to-learn); a run that never got there is censored at its last evaluation, so the median over runs is
the survival median ("> budget" when half the runs or more never learned). Per-goal figures show how a run that
did not learn failed: a run on one arm has 1.0 on one trained goal and 0 on the other.

    python scripts/learned_table.py results/tuning-maze/runs-H results/tuning-maze/runs-I
    python scripts/learned_table.py results/tuning-maze/runs-J-playroom --goal all --metric episode_length \
        --at-most 3568

prints a Markdown table, one row per run, then one summary line per (recipe, schedule) and one over all runs.
``--at-most`` makes the threshold an upper bound (a lower-is-better metric such as the playroom's mean episode
length); ``--goal`` picks the eval.csv goal group (``train``, the cross maze's trained goals, by default).
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
from collections import defaultdict
from pathlib import Path


def run_dirs(paths: list[str]) -> list[Path]:
    """Every folder with an eval.csv among ``paths`` and their direct subfolders, sorted."""
    found: list[Path] = []
    for raw in paths:
        path = Path(raw)
        if (path / "eval.csv").is_file():
            found.append(path)
        elif path.is_dir():
            found.extend(sorted(p for p in path.iterdir() if (p / "eval.csv").is_file()))
        else:
            sys.exit(f"learned_table: {raw} is neither a run folder nor a folder of runs")
    return found


def summarise(run_dir: Path, metric: str, threshold: float, goal: str = "train",
              at_most: bool = False) -> dict[str, object]:
    """One run's row: final per-goal figures, first step at the threshold on the goal group, learned or not."""
    rows = list(csv.DictReader((run_dir / "eval.csv").open()))
    manifest = json.loads((run_dir / "manifest.json").read_text())
    def met(value: str) -> bool:
        return float(value) <= threshold if at_most else float(value) >= threshold

    trained = sorted((r for r in rows if r["goal"] == goal), key=lambda r: int(r["step"]))
    if not trained:
        sys.exit(f"learned_table: {run_dir} has no {goal!r} goal rows")
    final_step = trained[-1]["step"]
    held_out = str(manifest["env"]["kwargs"].get("held_out_goal", ""))
    per_goal = {r["goal"]: float(r[metric]) for r in rows
                if r["step"] == final_step and r["goal"].isdigit() and r["goal"] != held_out}
    first = next((int(r["step"]) for r in trained if met(r[metric])), None)
    recipe = Path(str(manifest["recipe"].get("name", ""))).stem
    return {"run": run_dir.name, "recipe": recipe, "schedule": manifest["config"]["schedule"],
            "seed": manifest["config"]["seed"], "held_out": held_out,
            "final": float(trained[-1][metric]), "per_goal": per_goal,
            "first": first, "last_step": int(final_step), "learned": met(trained[-1][metric]),
            "status": manifest.get("status", "")}


def survival_median(rows: list[dict[str, object]]) -> str:
    """Median first step with never-learned runs counted as later than any step ("> budget" if it falls there)."""
    times = sorted((r["first"] if r["first"] is not None else float("inf")) for r in rows)  # type: ignore[misc]
    median = statistics.median_low(times) if len(times) % 2 else statistics.median(times)
    return "> budget" if median == float("inf") else f"{median:,.0f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", help="run folders or folders of runs (a sweep's --export)")
    parser.add_argument("--metric", default="success_tight", help="eval.csv column (default: success_tight)")
    parser.add_argument("--threshold", type=float, default=0.75, help="learned at or above (default: 0.75)")
    parser.add_argument("--at-most", type=float, default=None, metavar="X",
                        help="learned at or below X instead (a lower-is-better metric)")
    parser.add_argument("--goal", default="train", help="eval.csv goal group (default: train)")
    args = parser.parse_args()
    at_most = args.at_most is not None
    threshold = args.at_most if at_most else args.threshold
    cmp = "≤" if at_most else "≥"
    rows = [summarise(d, args.metric, threshold, args.goal, at_most) for d in run_dirs(args.dirs)]
    print(f"| recipe | schedule | held out | seed | final {args.metric} ({args.goal}) | per trained goal | first {cmp} "
          f"{threshold:g} | learned |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        goals = ", ".join(f"{g}: {v:.3f}" for g, v in sorted(r["per_goal"].items())) or "–"  # type: ignore[attr-defined]
        first = f"{r['first']:,}" if r["first"] is not None else "never"
        status = "" if r["status"] == "complete" else f" ({r['status']}; last evaluation {r['last_step']:,})"
        value = float(r["final"])  # type: ignore[arg-type]
        final = f"{value:,.0f}" if abs(value) >= 10 else f"{value:.3f}"
        print(f"| {r['recipe']} | {r['schedule']} | {r['held_out'] or '–'} | {r['seed']} | {final}{status} | "
              f"{goals} | {first} | {'**yes**' if r['learned'] else 'no'} |")
    groups: dict[tuple[object, object], list[dict[str, object]]] = defaultdict(list)
    for r in rows:
        groups[(r["recipe"], r["schedule"])].append(r)
    print()
    for (recipe, schedule), members in sorted(groups.items(), key=lambda kv: str(kv[0])):
        learned = sum(bool(r["learned"]) for r in members)
        print(f"- {recipe} {schedule}: learned {learned} of {len(members)}; median first {cmp} {threshold:g}: "
              f"{survival_median(members)}")
    print(f"- all: learned {sum(bool(r['learned']) for r in rows)} of {len(rows)}; median first {cmp} "
          f"{threshold:g}: {survival_median(rows)}")


if __name__ == "__main__":
    main()
