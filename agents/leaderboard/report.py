"""The leaderboard for people: a Markdown rendering of ``leaderboard.csv`` and ``improvement.csv``, learning
curves (IQM and 95 % CI over runs of each schedule, transition points marked) and performance profiles."""

from __future__ import annotations

import json
import re
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tolman.agents.leaderboard.axis_format import steps_label
from tolman.agents.leaderboard.paper_table import PAPER_BUDGET, comparison
from tolman.agents.leaderboard.stats import DEFAULT_REPS, iqm_estimates, performance_profiles
from tolman.agents.leaderboard.tables import METRICS, schedule_order
from tolman.agents.rundir.files import save_figure
from tolman.agents.rundir.results import to_float

__all__ = ["markdown", "plot_curves", "plot_profiles", "section_title", "slug"]

#: Metrics shown in the Markdown table, in order (others stay in the CSV).
_TABLE_METRICS = ("success_rate", "success_tight", "success_auc", "episode_length", "episode_length_median",
                  "sharpness", "map_choice_rate", "errors_after_onset", "errors_final")
#: Metrics with a probability-of-improvement table in the Markdown (all are in improvement.csv): success within
#: the tight limit where eval.csv has it (success within the 5,000-step evaluation cap saturates in the mazes), and
#: episode length.
_POI_METRICS = ("success_tight", "episode_length")
#: Learning-curve panels: the metric and its y-axis label.
# The split and goal group (held-out by default, another with --goal) are in each figure's title.
_CURVE_PANELS = (("success_rate", "success (full limit)"), ("success_tight", "success (tight limit)"),
                 ("episode_length", "episode length"))


def _kwargs_text(kwargs: str) -> str:
    try:
        parsed = json.loads(kwargs) if kwargs else {}
    except ValueError:
        return kwargs
    return ", ".join(f"{k}={v}" for k, v in sorted(parsed.items()))


def section_title(env: str, kwargs: str, split: str, recipe: str) -> str:
    """``Tolman/CrossMaze-v0 (held_out_goal=2) · eval/held_out · recipe default``."""
    extra = _kwargs_text(kwargs)
    return f"{env}{f' ({extra})' if extra else ''} · {split} · recipe {recipe}"


def slug(env: str, kwargs: str, split: str, recipe: str) -> str:
    """A file name for one section's plots."""
    text = "__".join([env.rpartition(":")[2], _kwargs_text(kwargs).replace(", ", ",") or "default", split,
                      Path(recipe).stem])
    return re.sub(r"[^A-Za-z0-9._=,+-]", "-", text)


def _cell(row: Mapping[str, Any]) -> str:
    if row.get("iqm") in (None, ""):
        return "–"
    value, low, high = (float(row[k]) for k in ("iqm", "ci_low", "ci_high"))
    digits = 0 if abs(value) >= 100 else 1 if abs(value) >= 10 else 3
    return f"{value:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def _sections(rows: Sequence[Mapping[str, Any]]) -> dict[tuple[str, str, str, str], list[Mapping[str, Any]]]:
    out: dict[tuple[str, str, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for row in rows:
        out[(str(row["env"]), str(row["kwargs"]), str(row["split"]), str(row["recipe"]))].append(row)
    return out


def markdown(board_rows: Sequence[Mapping[str, Any]], poi_rows: Sequence[Mapping[str, Any]],
             note: str = "", runs: Sequence[Mapping[str, Any]] = ()) -> str:
    """Per (env, kwargs, split, recipe): one table of IQM [95 % CI] per schedule and metric, then the probability
    of improvement of each S2D variant over each other schedule; last, the ``runs`` that are copies of another
    (:mod:`tolman.agents.leaderboard.copies`), if any."""
    lines = ["# Leaderboard", "",
             "IQM over complete runs with its 95 % stratified-bootstrap CI (rliable's statistics; a cell's CI depends "
             "only on its own runs); *n* is the number of complete runs, *+k* incomplete runs left out. Metrics are "
             "the final evaluation's on the split and goal group of each section's title (the held-out goal where an "
             "env has one, unless `--goal` picks another); `success_auc` is the mean success over training; lengths "
             "are in steps (lower is better).",
             ""]
    if note:
        lines += [note, ""]
    poi_by = _sections(poi_rows)
    for key, rows in sorted(_sections(board_rows).items()):
        metrics = [m for m in _TABLE_METRICS if any(r["metric"] == m and r.get("iqm") not in (None, "") for r in rows)]
        steps = sorted({str(r["steps"]) for r in rows if str(r.get("steps", ""))})
        lines += [f"## {section_title(*key)}", "", f"Budget: {', '.join(steps) or '?'} env steps.", "",
                  "| schedule | n | " + " | ".join(metrics) + " |", "|---|---|" + "---|" * len(metrics)]
        by_schedule: dict[str, dict[str, Mapping[str, Any]]] = defaultdict(dict)
        for row in rows:
            by_schedule[str(row["schedule"])][str(row["metric"])] = row
        for schedule in sorted(by_schedule, key=schedule_order):
            cells = by_schedule[schedule]
            any_row = next(iter(cells.values()))
            n = max(int(r["n_runs"]) for r in cells.values())
            incomplete = int(any_row.get("n_incomplete") or 0)
            count = f"{n}" + (f" (+{incomplete})" if incomplete else "")
            lines.append(f"| {schedule} | {count} | " + " | ".join(_cell(cells[m]) if m in cells else "–"
                                                                   for m in metrics) + " |")
        lines.append("")
        lines += _paper_lines(comparison(rows))
        for metric in _POI_METRICS:
            pairs = [r for r in poi_by.get(key, []) if r["metric"] == metric]
            if not pairs and metric == "success_tight":  # an eval.csv from before the tight limit
                metric = "success_rate"
                pairs = [r for r in poi_by.get(key, []) if r["metric"] == metric]
            if not pairs:
                continue
            baselines = sorted({str(r["baseline"]) for r in pairs}, key=schedule_order)
            better = "is shorter" if METRICS[metric] < 0 else "is higher"
            lines += [f"P(a run of the row's schedule beats one of the column's: its {metric} {better}), "
                      "[95 % CI]:", "", "| S2D | " + " | ".join(baselines) + " |", "|---|" + "---|" * len(baselines)]
            for method in sorted({str(r["method"]) for r in pairs}, key=schedule_order):
                found = {str(r["baseline"]): r for r in pairs if r["method"] == method}
                lines.append(f"| {method} | " + " | ".join(
                    f"{float(found[b]['probability']):.2f} [{float(found[b]['ci_low']):.2f}, "
                    f"{float(found[b]['ci_high']):.2f}]" if b in found else "–" for b in baselines) + " |")
            lines.append("")
    return "\n".join(lines + _copy_lines(runs))


def _copy_lines(runs: Sequence[Mapping[str, Any]]) -> list[str]:
    """The flagged runs: an identical eval.csv, or an S2D run that matched Only Sparse well past its switch."""
    def unchanged_past_switch(row: Mapping[str, Any]) -> bool:
        # Against the step the first env actually switched (episode boundaries: up to an episode after T), so
        # the evaluation right after T, which no switch can have reached yet, does not count.
        until = to_float(row.get("same_as_sparse_until"))
        switched = to_float(str(row.get("switched_at") or "").split(";")[0].split("-")[0])
        return until is not None and switched is not None and until > switched

    flagged = [r for r in runs if r.get("identical_to") or unchanged_past_switch(r)]
    if not flagged:
        return []
    lines = ["## Runs that are copies", "",
             "A run whose `eval.csv` is byte-identical to another's is not an independent sample (for runs that fail "
             "every episode this may also be two policies that fail alike; `progress.csv` tells them apart). An S2D "
             "run's *same as Only Sparse until* is its last evaluation that still matched the same seed's Only "
             "Sparse run, shown where it comes after the first env actually switched: the switch changed nothing "
             "before that step.", "",
             "| run | schedule | seed | first switch | identical to | same as Only Sparse until |",
             "|---|---|---|---|---|---|"]
    for row in sorted(flagged, key=lambda r: (str(r["env"]), str(r["kwargs"]), int(r["seed"]), schedule_order(
            str(r["schedule"])))):
        first = str(row.get("switched_at") or "").split(";")[0].split("-")[0] or "–"
        twin = Path(str(row["identical_to"])).name if row.get("identical_to") else "–"
        lines.append(f"| {Path(str(row['run_dir'])).name} | {row['schedule']} | {row['seed']} | {first} | {twin} | "
                     f"{row['same_as_sparse_until'] if unchanged_past_switch(row) else '–'} |")
    return [*lines, ""]


def _paper_lines(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The section's schedules beside the paper's row, success in percent (empty where the section has none)."""
    if not rows:
        return []
    steps = sorted({str(r["steps"]) for r in rows if str(r.get("steps", ""))})

    def ours(row: Mapping[str, Any], prefix: str = "") -> str:
        if row.get(f"{prefix}iqm") in (None, ""):
            return "–"
        return (f"{float(row[f'{prefix}iqm']):.1f} [{float(row[f'{prefix}ci_low']):.1f}, "
                f"{float(row[f'{prefix}ci_high']):.1f}]")

    large = any(row.get("final_eval_iqm") not in (None, "") for row in rows)  # a column only where runs have one
    lines = [f"Against the paper's {rows[0]['task']} row (table \"sharpness\", {PAPER_BUDGET}; ours at "
             f"{', '.join(steps) or '?'} env steps), success in %"
             + (" (final evaluation: `tolman probe final-eval`, within its cap)" if large else "") + ":", "",
             "| schedule | paper | ours: IQM [95 % CI] | n |"
             + (" final evaluation: IQM [95 % CI] | n |" if large else ""),
             "|---|---|---|---|" + ("---|---|" if large else "")]
    for row in rows:
        paper = "–" if row["paper_perf"] in (None, "") else f"{float(row['paper_perf']):.2f} ± {row['paper_spread']}"
        line = f"| {row['schedule']} | {paper} | {ours(row)} | {row.get('n_runs') or 0} |"
        if large:
            line += f" {ours(row, 'final_eval_')} | {row.get('final_eval_n_runs') or 0} |"
        lines.append(line)
    return [*lines, ""]


# ------------------------------------------------------------------------------------------------------- plots


def _colors(schedules: Sequence[str]) -> dict[str, Any]:
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    fixed = {"sparse": "0.45", "dense": "black", "rnd": cmap(4), "s2d-c1": cmap(0), "s2d-c2": cmap(9),
             "s2d-c3": cmap(2), "d2s-c1": cmap(1), "d2s-c2": cmap(3), "d2s-c3": cmap(6)}
    others = iter(cmap(i) for i in (5, 7, 8) * 10)
    return {s: fixed[s] if s in fixed else next(others) for s in schedules}


def _layout(fig: Any) -> None:
    # Fixed margins: tight_layout measures every text extent, most of a figure's cost at leaderboard sizes.
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.16, top=0.88, wspace=0.32)


def _save(fig: Any, path: Path) -> None:
    save_figure(fig, path, dpi=100)


def _grid(curves: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Curves on the first run's steps up to where every run reaches (interpolated, never extrapolated)."""
    end = min(s[-1] for s, _ in curves)
    start = max(s[0] for s, _ in curves)
    grid = np.unique(np.concatenate([s for s, _ in curves]))
    grid = grid[(grid >= start) & (grid <= end)]
    return grid, np.stack([np.interp(grid, s, v) for s, v in curves])


def _run_curves(rows: Sequence[Mapping[str, Any]], metric: str) -> list[tuple[np.ndarray, np.ndarray]]:
    by_run: dict[str, list[tuple[float, float]]] = defaultdict(list)
    for row in rows:
        value = to_float(row.get(metric))
        if value is not None:
            by_run[str(row["run"])].append((float(row["step"]), value))
    return [(np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs]))
            for pairs in (sorted(v) for v in by_run.values())]


def plot_curves(curve_rows: Sequence[Mapping[str, Any]], out_dir: Path, *, reps: int = DEFAULT_REPS,
                seed: int = 0) -> list[Path]:
    """One PNG per (env, kwargs, split, recipe): IQM over complete runs with its 95 % CI band for each schedule
    and metric panel, and the schedules' transition points as dotted lines in their colour.

    Every point of every curve is estimated first, in one stacked bootstrap (:func:`iqm_estimates`), then drawn.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter
    from rliable import plot_utils

    complete = [r for r in curve_rows if r.get("status") == "complete"]
    # (section, metric, schedule) -> (grid, n runs, index of its first column in `columns`)
    planned: dict[tuple[tuple[str, str, str, str], str, str], tuple[np.ndarray, int, int]] = {}
    columns: list[np.ndarray] = []
    switches: dict[tuple[tuple[str, str, str, str], str], set[int]] = defaultdict(set)
    sections = sorted(_sections(complete).items())
    for key, rows in sections:
        by_schedule: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
        for row in rows:
            by_schedule[str(row["schedule"])].append(row)
            switches[(key, str(row["schedule"]))].update(
                int(t) for t in str(row.get("switch_steps") or "").split(";") if t)
        for metric, _ in _CURVE_PANELS:
            for schedule, schedule_rows in by_schedule.items():
                curves = _run_curves(schedule_rows, metric)
                if not curves:
                    continue
                grid, values = _grid(curves)
                if len(grid):
                    planned[(key, metric, schedule)] = (grid, len(curves), len(columns))
                    columns.extend(values[:, j] for j in range(len(grid)))
    estimates = iqm_estimates(columns, reps=reps, seed=seed) if columns else []
    written = []
    for key, _ in sections:
        panels = [(m, label) for m, label in _CURVE_PANELS if any(k[:2] == (key, m) for k in planned)]
        if not panels:
            continue
        schedules = sorted({k[2] for k in planned if k[0] == key}, key=schedule_order)
        colors = _colors(schedules)
        fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.2), squeeze=False)
        for ax, (metric, label) in zip(axes[0], panels, strict=True):
            # One rliable call per set of schedules evaluated at the same steps (usually all of them).
            by_grid: dict[tuple[float, ...], list[str]] = defaultdict(list)
            for schedule in schedules:
                if (key, metric, schedule) in planned:
                    by_grid[tuple(planned[(key, metric, schedule)][0])].append(schedule)
            for grid_key, members in by_grid.items():
                points, intervals, names = {}, {}, {}
                for schedule in members:
                    grid, n, first = planned[(key, metric, schedule)]
                    ests = estimates[first:first + len(grid)]
                    names[schedule] = f"{schedule} (n={n})"
                    points[names[schedule]] = np.array([e.value for e in ests])
                    intervals[names[schedule]] = np.array([[e.low for e in ests], [e.high for e in ests]])
                plot_utils.plot_sample_efficiency_curve(
                    np.array(grid_key), points, intervals, algorithms=list(points),
                    colors={names[s]: colors[s] for s in members}, xlabel="env steps", ylabel=label, ax=ax,
                    labelsize="medium", ticklabelsize="small", marker="" if len(grid_key) > 12 else ".", linewidth=2)
            ax.xaxis.set_major_formatter(FuncFormatter(steps_label))
            for schedule in (s for s in schedules if (key, metric, s) in planned):
                for t in sorted(switches[(key, schedule)]):
                    ax.axvline(t, color=colors[schedule], linestyle=":", linewidth=1.3)
        axes[0][0].legend(fontsize=7, loc="best")  # one legend: every panel has the same schedules
        fig.suptitle(f"{section_title(*key)}: IQM and 95 % CI over runs; dotted: transition points", fontsize=9)
        _layout(fig)
        path = Path(out_dir) / f"curves_{slug(*key)}.png"
        _save(fig, path)
        written.append(path)
    return written


def plot_profiles(run_rows: Sequence[Mapping[str, Any]], out_dir: Path, *, reps: int = DEFAULT_REPS,
                  seed: int = 0) -> list[Path]:
    """One PNG per (env, kwargs, split, recipe): rliable performance profiles (fraction of runs whose final
    success on the section's split and goal group exceeds τ) with 95 % CIs, one panel per success metric (all
    estimated in one bootstrap)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import plot_utils

    taus = np.linspace(0.0, 1.0, 51)
    complete = [r for r in run_rows if r.get("status") == "complete"]
    samples: dict[tuple[tuple[str, str, str, str], str, str], list[float]] = defaultdict(list)
    sections = sorted(_sections(complete).items())
    for key, rows in sections:
        for metric in ("success_rate", "success_tight"):
            for row in rows:
                value = to_float(row.get(metric))
                if value is not None:
                    samples[(key, metric, str(row["schedule"]))].append(value)
    labels = {k: "\x1f".join([*k[0], k[1], k[2]]) for k in samples}  # flat keys for one stacked call
    profiles, cis = performance_profiles({labels[k]: v for k, v in samples.items()}, taus, reps=reps, seed=seed)
    written = []
    for key, _ in sections:
        metrics = [m for m in ("success_rate", "success_tight") if any(k[:2] == (key, m) for k in samples)]
        if not metrics:
            continue
        fig, axes = plt.subplots(1, len(metrics), figsize=(5.2 * len(metrics), 4.2), squeeze=False)
        for ax, metric in zip(axes[0], metrics, strict=True):
            schedules = sorted((k[2] for k in samples if k[:2] == (key, metric)), key=schedule_order)
            colors = _colors(schedules)
            names = {s: f"{s} (n={len(samples[(key, metric, s)])})" for s in schedules}
            plot_utils.plot_performance_profiles(
                {names[s]: profiles[labels[(key, metric, s)]] for s in schedules}, taus,
                performance_profile_cis={names[s]: cis[labels[(key, metric, s)]] for s in schedules}, ax=ax,
                colors={names[s]: colors[s] for s in schedules}, xlabel=f"final {metric} (τ)",
                ylabel="fraction of runs > τ", labelsize="medium", ticklabelsize="small", legend=False)
        axes[0][0].legend(fontsize=7, loc="best")
        fig.suptitle(f"{section_title(*key)}: performance profiles, 95 % CI", fontsize=9)
        _layout(fig)
        path = Path(out_dir) / f"profile_{slug(*key)}.png"
        _save(fig, path)
        written.append(path)
    return written
