"""The paper's maze results, as data, so a leaderboard can set its own numbers beside them.

The rows are the ``Perf.`` rows of the mazes in the paper's "sharpness" table (``table:sharpness``: mean over at
least six trials at 10M frames, the ``\\stdv`` spread as printed). The paper evaluates the cross maze on all three
goals, so a row matches our runs judged on the goal group ``all`` (``tolman leaderboard --goal all``), and "Perf."
is read as success in percent: the paper's text describes the evaluation but does not define the figure. The
ViZDoom-like rooms have no row (the paper shows them only in a figure), and the table's sharpness values belong to
other tasks (LunarLander, CartPole, UR5).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from tolman.agents.leaderboard.tables import schedule_order
from tolman.registry import variant_kwargs

__all__ = ["COMPARISON_COLUMNS", "PAPER_BUDGET", "PAPER_ROWS", "PaperRow", "comparison", "paper_row"]

#: The budget behind every row (table "hyperparams": 10M frames, C1-C3 at 1M / 2M / 3M).
PAPER_BUDGET = "10M frames, at least 6 trials"

_COLUMNS = ("s2d-c1", "s2d-c2", "s2d-c3", "sparse", "dense", "d2s-c1", "d2s-c2", "d2s-c3")


@dataclass(frozen=True)
class PaperRow:
    """One task's row.

    :ivar task: the paper's name for it.
    :ivar env: the env id that reproduces it.
    :ivar kwargs: the env variant (``held_out_goal``), defaults included.
    :ivar split: the ``runs.csv`` split the figures compare with (evaluation split / goal group).
    :ivar perf: schedule -> (mean, spread), success in percent.
    """

    task: str
    env: str
    kwargs: Mapping[str, Any]
    split: str
    perf: Mapping[str, tuple[float, float]] = field(default_factory=dict)


def _row(task: str, env: str, kwargs: Mapping[str, Any], values: str) -> PaperRow:
    """``values``: the table's cells in its column order, ``mean±spread``."""
    cells = [tuple(float(x) for x in cell.split("±")) for cell in values.split()]
    if len(cells) != len(_COLUMNS):
        raise ValueError(f"{task}: {len(cells)} cells for {len(_COLUMNS)} columns")
    perf = {schedule: (mean, spread) for schedule, (mean, spread) in zip(_COLUMNS, cells, strict=True)}
    return PaperRow(task, env, dict(kwargs), "eval/all", perf)


#: In the table's column order: S2D C1-C3, Only Sparse, Only Dense, D2S C1-C3.
PAPER_ROWS: tuple[PaperRow, ...] = (
    _row("Cross Maze 0", "Tolman/CrossMaze-v0", {"held_out_goal": 0},
         "75.19±0.06 81.90±0.06 75.49±0.06 64.94±0.03 67.32±0.08 60.57±0.03 62.88±0.03 63.96±0.03"),
    _row("Cross Maze 1", "Tolman/CrossMaze-v0", {"held_out_goal": 1},
         "69.65±0.07 77.16±0.05 75.39±0.06 57.82±0.03 69.46±0.07 55.66±0.04 57.31±0.05 51.95±0.05"),
    _row("Cross Maze 2", "Tolman/CrossMaze-v0", {"held_out_goal": 2},
         "63.60±0.05 62.86±0.03 57.60±0.06 57.26±0.03 57.54±0.07 55.15±0.05 57.25±0.04 54.47±0.04"),
    _row("Playroom", "Tolman/Playroom-v0", {},
         "22.95±0.03 21.94±0.02 25.78±0.03 17.50±0.02 18.91±0.02 16.06±0.01 17.22±0.01 17.59±0.01"),
)


def paper_row(env: str, kwargs: str | Mapping[str, Any], split: str) -> PaperRow | None:
    """The paper's row for a leaderboard section (``runs.csv``'s env, kwargs JSON and split), or None.

    The env's default variant kwargs count as given (a cross maze run without ``held_out_goal`` holds out goal
    2); a run whose kwargs differ in anything else (a texture seed, say) matches no row.
    """
    given = json.loads(kwargs) if isinstance(kwargs, str) and kwargs else dict(kwargs or {})
    rows = [row for row in PAPER_ROWS if row.env == env and row.split == split]
    for row in rows:  # a paper row names a Tolman id, so both sides resolve against its defaults
        if variant_kwargs(env, given) == variant_kwargs(env, row.kwargs):
            return row
    return None


#: Columns of ``paper.csv``: the paper's figure and ours (IQM and its 95 % CI of success_rate), both in percent;
#: last, where the runs have one, the IQM [95 % CI] of their large final evaluation (``final_eval_success``,
#: ``tolman probe final-eval``: success within its cap, the tight limit by default) over ``final_eval_n_runs``.
COMPARISON_COLUMNS = ("task", "env", "kwargs", "split", "recipe", "schedule", "paper_perf", "paper_spread", "steps",
                      "n_runs", "iqm", "ci_low", "ci_high", "final_eval_n_runs", "final_eval_iqm",
                      "final_eval_ci_low", "final_eval_ci_high")


def comparison(board_rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per (leaderboard section with a paper row, schedule of either): the paper's Perf. and our final
    ``success_rate`` IQM [95 % CI] times 100; a side the other lacks is left empty."""
    ours: dict[tuple[str, str, str, str], dict[str, Mapping[str, Any]]] = {}
    final: dict[tuple[str, str, str, str, str], Mapping[str, Any]] = {}
    for row in board_rows:
        key = (str(row["env"]), str(row["kwargs"]), str(row["split"]), str(row["recipe"]))
        if row.get("metric") == "success_rate":
            ours.setdefault(key, {})[str(row["schedule"])] = row
        elif row.get("metric") == "final_eval_success":
            final[(*key, str(row["schedule"]))] = row
    out: list[dict[str, Any]] = []
    for (env, kwargs, split, recipe), by_schedule in sorted(ours.items()):
        paper = paper_row(env, kwargs, split)
        if paper is None or not set(paper.perf) & set(by_schedule):  # e.g. a `tolman evaluate` section: no schedule
            continue
        for schedule in sorted(set(paper.perf) | set(by_schedule), key=schedule_order):
            mine = by_schedule.get(schedule, {})
            large = final.get((env, kwargs, split, recipe, schedule), {})
            mean, spread = paper.perf.get(schedule, ("", ""))
            out.append({"task": paper.task, "env": env, "kwargs": kwargs, "split": split, "recipe": recipe,
                        "schedule": schedule, "paper_perf": mean, "paper_spread": spread,
                        "steps": mine.get("steps", ""), "n_runs": mine.get("n_runs", ""),
                        **{k: _percent(mine.get(k)) for k in ("iqm", "ci_low", "ci_high")},
                        "final_eval_n_runs": large.get("n_runs", ""),
                        **{f"final_eval_{k}": _percent(large.get(k)) for k in ("iqm", "ci_low", "ci_high")}})
    return out


def _percent(value: Any) -> float | str:
    return "" if value in (None, "") else round(100 * float(value), 2)
