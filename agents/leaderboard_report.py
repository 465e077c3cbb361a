"""The leaderboard for people: a Markdown rendering of ``leaderboard.csv`` and ``improvement.csv``, learning
curves (IQM and 95 % CI over runs of each schedule, transition points marked) and performance profiles."""

from __future__ import annotations

import io
import json
import re
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tolman.agents.leaderboard import METRICS, schedule_order
from tolman.agents.leaderboard_stats import DEFAULT_REPS, iqm_estimates, performance_profiles
from tolman.agents.run_results import to_float
from tolman.agents.runfiles import atomic_write_bytes

__all__ = ["markdown", "plot_curves", "plot_profiles", "section_title", "slug"]

#: Metrics shown in the Markdown table, in order (others stay in the CSV).
_TABLE_METRICS = ("success_rate", "success_tight", "success_auc", "episode_length", "episode_length_median",
                  "sharpness")
#: Metrics with a probability-of-improvement table in the Markdown (the rest are in improvement.csv).
_POI_METRICS = ("success_rate", "success_tight", "episode_length")
#: Learning-curve panels: the metric and its y-axis label.
_CURVE_PANELS = (("success_rate", "held-out success (full limit)"), ("success_tight", "held-out success (tight limit)"),
                 ("episode_length", "held-out episode length"))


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
             note: str = "") -> str:
    """Per (env, kwargs, split, recipe): one table of IQM [95 % CI] per schedule and metric, then the probability
    of improvement of each S2D variant over each other schedule."""
    lines = ["# Leaderboard", "", "IQM over complete runs with its 95 % stratified-bootstrap CI (rliable); *n* is the "
             "number of complete runs, *+k* incomplete runs left out. Success is the final held-out evaluation's; "
             "`success_auc` is the mean held-out success over training; lengths are in steps (lower is better).", ""]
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
        for metric in _POI_METRICS:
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
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------------------- plots


def _colors(schedules: Sequence[str]) -> dict[str, Any]:
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    fixed = {"sparse": "0.45", "dense": "black", "rnd": cmap(4), "s2d-c1": cmap(0), "s2d-c2": cmap(9),
             "s2d-c3": cmap(2), "d2s-c1": cmap(1), "d2s-c2": cmap(3), "d2s-c3": cmap(6)}
    others = iter(cmap(i) for i in (5, 7, 8) * 10)
    return {s: fixed[s] if s in fixed else next(others) for s in schedules}


def _save(fig: Any, path: Path) -> None:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())


def _grid(curves: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Curves on the first run's steps up to where every run reaches (interpolated, never extrapolated)."""
    end = min(s[-1] for s, _ in curves)
    start = max(s[0] for s, _ in curves)
    grid = np.unique(np.concatenate([s for s, _ in curves]))
    grid = grid[(grid >= start) & (grid <= end)]
    return grid, np.stack([np.interp(grid, s, v) for s, v in curves])


def plot_curves(curve_rows: Sequence[Mapping[str, Any]], out_dir: Path, *, reps: int = DEFAULT_REPS,
                seed: int = 0) -> list[Path]:
    """One PNG per (env, kwargs, split, recipe): IQM over complete runs with its 95 % CI band for each schedule
    and metric panel, and the schedules' transition points as dotted lines in their colour."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import plot_utils

    written = []
    complete = [r for r in curve_rows if r.get("status") == "complete"]
    for key, rows in sorted(_sections(complete).items()):
        panels = [(m, label) for m, label in _CURVE_PANELS if any(to_float(r.get(m)) is not None for r in rows)]
        if not panels:
            continue
        by_schedule: dict[str, dict[str, list[Mapping[str, Any]]]] = defaultdict(lambda: defaultdict(list))
        switches: dict[str, set[int]] = defaultdict(set)
        for row in rows:
            by_schedule[str(row["schedule"])][str(row["run"])].append(row)
            switches[str(row["schedule"])].update(int(t) for t in str(row.get("switch_steps") or "").split(";") if t)
        schedules = sorted(by_schedule, key=schedule_order)
        colors = _colors(schedules)
        fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.2), squeeze=False)
        for ax, (metric, label) in zip(axes[0], panels, strict=True):
            drawn = []
            for schedule in schedules:
                curves = []
                for run_rows in by_schedule[schedule].values():
                    pairs = sorted((float(r["step"]), to_float(r.get(metric))) for r in run_rows)
                    pairs = [(s, v) for s, v in pairs if v is not None]
                    if pairs:
                        curves.append((np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])))
                if not curves:
                    continue
                grid, values = _grid(curves)
                if not len(grid):
                    continue
                ests = iqm_estimates([values[:, j] for j in range(len(grid))], reps=reps, seed=seed)
                name = f"{schedule} (n={len(curves)})"
                # One call per schedule: each has its own evaluation steps.
                plot_utils.plot_sample_efficiency_curve(
                    grid, {name: np.array([e.value for e in ests])},
                    {name: np.array([[e.low for e in ests], [e.high for e in ests]])}, algorithms=[name],
                    colors={name: colors[schedule]}, xlabel="env steps", ylabel=label, ax=ax, labelsize="medium",
                    ticklabelsize="small", marker="o", linewidth=2)
                for t in sorted(switches[schedule]):
                    ax.axvline(t, color=colors[schedule], linestyle=":", linewidth=1.3)
                drawn.append(name)
            if drawn:
                ax.legend(fontsize=7, loc="best")
        fig.suptitle(f"{section_title(*key)}: IQM and 95 % CI over runs; dotted: transition points", fontsize=9)
        fig.tight_layout()
        path = Path(out_dir) / f"curves_{slug(*key)}.png"
        _save(fig, path)
        written.append(path)
    return written


def plot_profiles(run_rows: Sequence[Mapping[str, Any]], out_dir: Path, *, reps: int = DEFAULT_REPS,
                  seed: int = 0) -> list[Path]:
    """One PNG per (env, kwargs, split, recipe): rliable performance profiles (fraction of runs whose final
    held-out success exceeds τ) with 95 % CIs, one panel per success metric."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import plot_utils

    taus = np.linspace(0.0, 1.0, 101)
    written = []
    complete = [r for r in run_rows if r.get("status") == "complete"]
    for key, rows in sorted(_sections(complete).items()):
        metrics = [m for m in ("success_rate", "success_tight") if any(to_float(r.get(m)) is not None for r in rows)]
        if not metrics:
            continue
        fig, axes = plt.subplots(1, len(metrics), figsize=(5.2 * len(metrics), 4.2), squeeze=False)
        for ax, metric in zip(axes[0], metrics, strict=True):
            samples: dict[str, list[float]] = defaultdict(list)
            for row in rows:
                value = to_float(row.get(metric))
                if value is not None:
                    samples[str(row["schedule"])].append(value)
            ordered = {f"{s} (n={len(samples[s])})": samples[s] for s in sorted(samples, key=schedule_order)}
            profiles, cis = performance_profiles(ordered, taus, reps=reps, seed=seed)
            colors = _colors(sorted(samples, key=schedule_order))
            plot_utils.plot_performance_profiles(
                profiles, taus, performance_profile_cis=cis, ax=ax,
                colors={k: colors[k.rsplit(" (", 1)[0]] for k in ordered}, xlabel=f"final held-out {metric} (τ)",
                ylabel="fraction of runs > τ", labelsize="medium", ticklabelsize="small", legend=False)
            ax.legend(fontsize=7, loc="best")
        fig.suptitle(f"{section_title(*key)}: performance profiles, 95 % CI", fontsize=9)
        fig.tight_layout()
        path = Path(out_dir) / f"profile_{slug(*key)}.png"
        _save(fig, path)
        written.append(path)
    return written
