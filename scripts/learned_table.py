"""Issue 23's table: which runs learned, per seed, from their eval.csv files.

"Learned" is the issue's measure: ``success_tight`` (success within the tight limit, 500 steps in the cross maze)
on the trained goals at the final evaluation at least 0.75. "First" is the step of the first evaluation at that
level (steps-to-learn); a run that never got there is censored at its last evaluation, so the median over runs is
the Kaplan–Meier median, as in ``tolman leaderboard --survival-csv`` ("> budget" when half the runs or more never
learned). Per-goal figures show how a run that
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
import sys
from collections import defaultdict
from pathlib import Path

from tolman.agents.leaderboard.survival import km_median
from tolman.agents.rundir.results import find_run_dirs, read_run


def summarise(run_dir: Path, metric: str, threshold: float, goal: str = "train",
              at_most: bool = False) -> dict[str, object]:
    """One run's row (read with :func:`~tolman.agents.rundir.results.read_run`): final per-goal figures, first step
    at the threshold on the goal group, learned or not."""
    def met(value: float | None) -> bool:
        return value is not None and (value <= threshold if at_most else value >= threshold)

    run = read_run(run_dir, goal)
    values = run.curve.values.get(metric)
    if not run.curve.steps or values is None:
        sys.exit(f"learned_table: {run_dir} has no {metric!r} evaluations of goal group {goal!r}")
    held_out = str(run.manifest["env"]["kwargs"].get("held_out_goal", ""))
    goals = {str(r) for r in range(3)} - {held_out} if held_out else set()
    per_goal = {g: read_run(run_dir, g).final.get(metric) for g in sorted(goals)}
    first = next((step for step, value in zip(run.curve.steps, values, strict=True) if met(value)), None)
    return {"run": run_dir.name, "recipe": Path(str(run.manifest["recipe"].get("name", ""))).stem,
            "schedule": run.manifest["config"]["schedule"], "seed": run.manifest["config"]["seed"],
            "held_out": held_out, "final": values[-1], "per_goal": per_goal, "first": first,
            "last_step": run.final_step, "learned": met(values[-1]), "status": run.status}


def survival_median(rows: list[dict[str, object]]) -> str:
    """The Kaplan–Meier median of the first step (the leaderboard's ``km_median``: never-learned runs censored at
    their last evaluation); "> budget" when half the runs or more never learned."""
    median = km_median([{"time": r["first"] if r["first"] is not None else r["last_step"],
                         "event": int(r["first"] is not None)} for r in rows])
    return "> budget" if median is None else f"{median:,.0f}"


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
    try:
        dirs = find_run_dirs([Path(d) for d in args.dirs])
    except ValueError as exc:
        sys.exit(f"learned_table: {exc}")
    rows = [summarise(d, args.metric, threshold, args.goal, at_most) for d in dirs]
    print(f"| recipe | schedule | held out | seed | final {args.metric} ({args.goal}) | per trained goal | first {cmp} "
          f"{threshold:g} | learned |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        goals = ", ".join(f"{g}: {v:.3f}" for g, v in sorted(r["per_goal"].items())  # type: ignore[attr-defined]
                          if v is not None) or "–"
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
