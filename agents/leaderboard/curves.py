"""Learning curves of finished (or running) RUN_DIRs: load, aggregate over seeds, plot, tabulate.

Each :data:`METRICS` entry has up to two curves per run, both on the **unshaped** task reward, so runs under
different schedules compare:

* ``train``: SB3's rollout statistic from ``progress.csv`` (the last 100 training episodes), where the training
  log has one (``rollout/success_rate``, ``rollout/ep_len_mean``, ``rollout/ep_rew_mean``);
* ``eval``: the metric's column of the held-out split in ``eval.csv`` (one goal group, ``all`` by default;
  :mod:`tolman.agents.train.evaluation` says how each is computed).

Runs are grouped by one manifest field (``recipe``, ``schedule``, ``env`` ...); each group is drawn as its
mean over runs with the per-run curves thin behind it, so a reader sees the spread rather than a bare mean.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tolman.agents.leaderboard.latent import ERRORS_KEY
from tolman.agents.rundir.files import atomic_write_csv, read_csv, save_figure

__all__ = ["GROUP_KEYS", "METRICS", "Metric", "RunCurves", "add_curves_parser", "load_run", "plot_curves",
           "summarise_curves", "write_summary_csv"]

#: ``--group-by`` choices -> how to read the label from a manifest.
GROUP_KEYS = {
    "recipe": lambda m: str(m["config"]["recipe"]),
    "schedule": lambda m: str(m["config"]["schedule"]),
    "env": lambda m: str(m["env"]["id"]),
    "seed": lambda m: str(m["seed"]),
    "run": lambda m: str(m["run_name"]),
}


@dataclass(frozen=True)
class Metric:
    """One quantity ``tolman curves`` can draw.

    :ivar train_column: its ``progress.csv`` column (None: the training log has no such series).
    :ivar eval_column: its ``eval.csv`` column (None: a training diagnostic, with no held-out series).
    :ivar label: the y-axis label.
    :ivar rate: a fraction in [0, 1] (fixed y-range).
    """

    train_column: str | None
    eval_column: str | None
    label: str
    rate: bool


#: ``--metric`` choices.
METRICS: dict[str, Metric] = {
    "success_rate": Metric("rollout/success_rate", "success_rate", "success rate", True),
    "success_tight": Metric(None, "success_tight", "success within the tight limit", True),
    "episode_length": Metric("rollout/ep_len_mean", "episode_length", "mean episode length (steps)", False),
    "episode_length_median": Metric(None, "episode_length_median", "median episode length (steps)", False),
    "return": Metric("rollout/ep_rew_mean", "return", "unshaped return", False),
    # In the object rooms: the share of evaluation episodes that touched an object (either one).
    "terminated_rate": Metric(None, "terminated_rate", "share of episodes the env terminated", True),
    # Diagnostics that tell a reward-starved run from a learning one (TrainingDiagnostics, SB3's logger).
    "goal_arrivals": Metric("diagnostics/goal_arrivals", None, "training goal arrivals so far", False),
    "shaping_nonzero": Metric("diagnostics/shaping_nonzero", None, "fraction of steps with non-zero shaping", True),
    "explained_variance": Metric("train/explained_variance", None, "explained variance of the critic", False),
    # SB3 logs -entropy: a starved run's drift back to a uniform walk shows as a fall to -ln 3 = -1.099 (3 actions).
    "entropy_loss": Metric("train/entropy_loss", None, "entropy loss (minus the policy's entropy)", False),
    # The auxiliary outcome head's accuracy on each rollout's balanced sample before it trains on it (outcome_aux).
    "outcome_aux_accuracy": Metric("train/outcome_aux_accuracy", None, "outcome head accuracy (new rollout)", True),
    # The latent maze's errors per trial (its episode_metrics), per training episode.
    "blind_alley_entries": Metric(ERRORS_KEY, None, "blind-alley entries per episode", False),
}

_SOURCES = ("train", "eval")


@dataclass(frozen=True)
class RunCurves:
    """One run's curves: ``curves[(metric, source)] = (steps, values)`` for each loaded metric and source
    (``train``, ``eval``); ``train`` / ``eval`` are those of the first metric."""

    run_dir: Path
    label: str
    env_id: str
    seed: int
    curves: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]]
    metrics: tuple[str, ...] = ("success_rate",)

    @property
    def train(self) -> tuple[np.ndarray, np.ndarray]:
        return self.curve(self.metrics[0], "train")

    @property
    def eval(self) -> tuple[np.ndarray, np.ndarray]:
        return self.curve(self.metrics[0], "eval")

    def curve(self, metric: str, source: str) -> tuple[np.ndarray, np.ndarray]:
        """``(steps, values)``; empty arrays where the run has no such series."""
        return self.curves.get((metric, source), (np.array([]), np.array([])))


def _floats(rows: list[dict[str, str]], step_key: str, value_key: str) -> tuple[np.ndarray, np.ndarray]:
    pairs = [(float(r[step_key]), float(r[value_key])) for r in rows if r.get(step_key) and r.get(value_key)]
    pairs.sort()
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def _check_metrics(metrics: Sequence[str]) -> tuple[str, ...]:
    metrics = tuple(metrics)
    unknown = [m for m in metrics if m not in METRICS]
    if not metrics or unknown:
        raise ValueError(f"--metric must be among {', '.join(METRICS)}, got {', '.join(unknown) or 'none'}")
    return tuple(dict.fromkeys(metrics))


def load_run(run_dir: Path, group_by: str = "recipe", goal: str = "all",
             metrics: Sequence[str] = ("success_rate",)) -> RunCurves:
    """Read ``manifest.json``, ``progress.csv`` and ``eval.csv`` of ``run_dir`` (the ``metrics`` curves)."""
    run_dir = Path(run_dir)
    if group_by not in GROUP_KEYS:
        raise ValueError(f"group_by must be one of {sorted(GROUP_KEYS)}, got {group_by!r}")
    metrics = _check_metrics(metrics)
    manifest_path = run_dir / "manifest.json"
    if not manifest_path.is_file():
        raise ValueError(f"run_dirs: {run_dir} has no manifest.json (not a tolman train RUN_DIR)")
    try:
        manifest = json.loads(manifest_path.read_text())
        if not isinstance(manifest, dict):
            raise ValueError(f"it holds a JSON {type(manifest).__name__}, not an object")
        env_id, seed = str(manifest["env"]["id"]), int(manifest["seed"])
        label = GROUP_KEYS[group_by](manifest)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"run_dirs: cannot read {manifest_path} ({type(exc).__name__}: {reason})") from None
    progress = read_csv(run_dir / "progress.csv")
    all_evals = read_csv(run_dir / "eval.csv")
    evals = [r for r in all_evals if r.get("goal") == goal]
    if all_evals and not evals:  # as `tolman leaderboard --goal` refuses it: not a silently missing eval panel
        groups = ", ".join(dict.fromkeys(str(r.get("goal")) for r in all_evals))
        raise ValueError(f"--goal: {run_dir / 'eval.csv'} has no goal group {goal!r}; it has {groups}")
    curves: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}
    for name in metrics:
        metric = METRICS[name]
        if metric.train_column is not None:
            curves[(name, "train")] = _floats(progress, "time/total_timesteps", metric.train_column)
        if metric.eval_column is not None:
            curves[(name, "eval")] = _floats(evals, "step", metric.eval_column)  # empty for an eval.csv without it
    return RunCurves(run_dir, label, env_id, seed, curves, metrics)


def _groups(runs: Sequence[RunCurves]) -> dict[str, list[RunCurves]]:
    groups: dict[str, list[RunCurves]] = {}
    for run in runs:
        groups.setdefault(run.label, []).append(run)
    return groups


def _on_grid(curves: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Curves resampled (linear interpolation) onto the steps of the first, up to where all of them reach.

    Never extrapolates: a step past the shortest run's last point is left out rather than padded.
    """
    curves = [c for c in curves if len(c[0])]
    if not curves:
        return np.array([]), np.empty((0, 0))
    end = min(c[0][-1] for c in curves)
    grid = np.unique(np.concatenate([c[0] for c in curves]))
    grid = grid[(grid <= end) & (grid >= max(c[0][0] for c in curves))]
    return grid, np.stack([np.interp(grid, s, v) for s, v in curves])


def _panels(runs: Sequence[RunCurves]) -> list[tuple[str, str]]:
    """``(metric, source)`` pairs some run has data for, in metric order, training first."""
    metrics = runs[0].metrics if runs else ()
    return [(m, src) for m in metrics for src in _SOURCES if any(len(r.curve(m, src)[0]) for r in runs)]


def summarise_curves(runs: Sequence[RunCurves]) -> list[dict[str, object]]:
    """Rows ``label, metric, source, step, mean, min, max, n_runs`` of each group's curves on a common step grid."""
    rows: list[dict[str, object]] = []
    for label, members in _groups(runs).items():
        for metric, source in _panels(members):
            grid, values = _on_grid([r.curve(metric, source) for r in members])
            for i, step in enumerate(grid):
                column = values[:, i]
                rows.append({"label": label, "metric": metric, "source": source, "step": int(step),
                             "mean": round(float(column.mean()), 4), "min": round(float(column.min()), 4),
                             "max": round(float(column.max()), 4), "n_runs": len(column)})
    return rows


def _legend_labels(labels: Sequence[str]) -> dict[str, str]:
    """Group labels as the legend shows them: a recipe given as a YAML path by its file name, where those names
    stay distinct (the folders only make the legend unreadable); otherwise as they are."""
    short = {label: Path(label).stem if label.endswith((".yaml", ".yml")) else label for label in labels}
    return short if len(set(short.values())) == len(short) else {label: label for label in labels}


def plot_curves(runs: Sequence[RunCurves], out: Path, title: str | None = None, goal: str = "all",
                references: Sequence[tuple[str, str | None, str, float]] = ()) -> None:
    """One panel per metric and source (training episodes, held-out evaluation) with one colour per group,
    plus dashed horizontal ``references`` (metric, source or None for both, label, value) such as a random
    policy's; written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    from tolman.agents.leaderboard.axis_format import steps_label

    if not runs:
        raise ValueError("run_dirs: no runs to plot")
    panels = _panels(runs)
    if not panels:
        raise ValueError("run_dirs: no data for the chosen --metric in any run")
    ncols = min(3, len(panels))
    nrows = math.ceil(len(panels) / ncols)
    fig, grid = plt.subplots(nrows, ncols, figsize=(5 * ncols, 3.8 * nrows), squeeze=False)
    axes = list(grid.flat)
    for ax in axes[len(panels):]:
        ax.axis("off")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    groups = _groups(runs)
    shown = _legend_labels(list(groups))
    for (label, members), colour in zip(groups.items(), colours * 10, strict=False):
        label = shown[label]
        for ax, (metric, source) in zip(axes, panels, strict=False):
            for run in members:
                steps, values = run.curve(metric, source)
                ax.plot(steps, values, color=colour, alpha=0.3, linewidth=0.8)
            steps_grid, values = _on_grid([r.curve(metric, source) for r in members])
            if len(steps_grid):
                ax.plot(steps_grid, values.mean(axis=0), color=colour, linewidth=2.2,
                        label=f"{label} (mean of {len(members)})")
    for ax, (metric, source) in zip(axes, panels, strict=False):
        for ref_metric, ref_source, label, value in references:
            if ref_metric == metric and ref_source in (None, source):
                ax.axhline(value, color="0.35", linestyle="--", linewidth=1.2, label=label)
        if source == "eval":
            where = f"held-out eval, goal '{goal}'"
        elif str(METRICS[metric].train_column).startswith("rollout/"):
            where = "training episodes (unshaped), last 100"
        else:  # a learner or trainer diagnostic, logged once per rollout
            where = "training, per rollout"
        ax.set_title(where, fontsize=10)
        ax.set_ylabel(METRICS[metric].label)
        ax.set_xlabel("env steps")
        ax.xaxis.set_major_formatter(FuncFormatter(steps_label))
        ax.grid(alpha=0.3)
        if METRICS[metric].rate:
            ax.set_ylim(-0.02, 1.02)
    axes[len(panels) - 1].legend(loc="best", fontsize=8)
    fig.suptitle(title or ", ".join(sorted({r.env_id for r in runs})))
    fig.tight_layout()
    save_figure(fig, out, dpi=110)


def write_summary_csv(runs: Sequence[RunCurves], path: Path) -> list[dict[str, object]]:
    rows = summarise_curves(runs)
    atomic_write_csv(path, rows, ["label", "metric", "source", "step", "mean", "min", "max", "n_runs"])
    return rows


def _reference(text: str, metrics: Sequence[str]) -> tuple[str, str | None, str, float]:
    """``[METRIC[/SOURCE]:]LABEL=VALUE`` -> ``(metric, source, label, value)``: without ``METRIC:`` the line goes
    on the first metric's panels, without ``/SOURCE`` on both its training and eval panels. A rate metric's value
    must lie in [0, 1]."""
    head, sep, value = text.rpartition("=")
    where, colon, label = head.partition(":")
    metric, slash, source = where.partition("/")
    if colon and metric in METRICS and slash and source not in _SOURCES:
        raise ValueError(f"--reference: SOURCE must be train or eval, got {source!r} in {text!r}")
    if not colon or metric not in METRICS:
        metric, source, label = metrics[0], "", head
    try:
        number = float(value)
    except ValueError:
        number = float("nan")
    in_range = 0.0 <= number <= 1.0 if METRICS[metric].rate else math.isfinite(number)
    if not sep or not label or not in_range:
        raise ValueError(f"--reference must be [METRIC[/SOURCE]:]LABEL=VALUE (a rate in [0, 1] for {metric}), "
                         f"got {text!r}")
    return metric, source or None, label, number


def _run(args: argparse.Namespace) -> int:
    from tolman.validation import output_file

    output_file("--out", args.out, create_parents=True)
    csv_path = output_file("--csv" if args.csv else "--out", args.csv or args.out.with_suffix(".csv"),
                           create_parents=True)
    metrics = _check_metrics(args.metric or ["success_rate"])
    references = [_reference(text, metrics) for text in args.reference]
    runs = [load_run(d, args.group_by, args.goal, metrics) for d in args.run_dirs]
    empty = [str(r.run_dir) for r in runs if not any(len(c[0]) for c in r.curves.values())]
    if empty:
        raise ValueError(f"run_dirs: no {', '.join(metrics)} rows in progress.csv or eval.csv of {', '.join(empty)}")
    plot_curves(runs, args.out, args.title, args.goal, references)
    rows = write_summary_csv(runs, csv_path)
    panels = _panels(runs)
    names = [f"{metric} ({source})" for metric, source in panels]
    width = max(20, *(len(n) for n in names))
    print(f"{'group':>12} {'runs':>5} {'last step':>10} " + " ".join(f"{n:>{width}}" for n in names))
    for label, members in _groups(runs).items():
        last = [next((r for r in reversed(rows) if r["label"] == label and (r["metric"], r["source"]) == panel),
                     None) for panel in panels]
        step = max((int(r["step"]) for r in last if r), default=0)
        cells = [f"{r['mean']:.3f} [{r['min']:.4g}, {r['max']:.4g}]" if r else "-" for r in last]
        print(f"{label:>12} {len(members):>5} {step:>10} " + " ".join(f"{c:>{width}}" for c in cells))
    print(f"wrote {args.out} and {csv_path}")
    return 0


def add_curves_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``curves`` to the ``tolman`` subcommands."""
    parser = subparsers.add_parser(
        "curves", help="plot learning curves of RUN_DIRs, grouped over seeds",
        description="Plot training and held-out curves (unshaped reward) of RUN_DIRs, one colour per group, "
                    "and write the per-group mean/min/max as CSV.",
    )
    parser.add_argument("run_dirs", nargs="+", type=Path, metavar="RUN_DIR")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--group-by", choices=sorted(GROUP_KEYS), default="recipe", help="default: recipe")
    parser.add_argument("--goal", default="all",
                        help="eval.csv goal group: all, train, held_out or a goal index (default: all)")
    parser.add_argument("--title", default=None)
    parser.add_argument("--metric", action="append", choices=list(METRICS), default=None,
                        help="what to draw, repeatable: success_rate (default), success_tight, episode_length, "
                             "episode_length_median, return; one panel per metric and source that has data")
    parser.add_argument("--reference", action="append", default=[], metavar="[METRIC[/SOURCE]:]LABEL=VALUE",
                        help="dashed horizontal line on METRIC's panels (default: the first metric's; SOURCE "
                             "train or eval: only that panel), e.g. 'random policy=0.0625' or "
                             "'episode_length/train:random policy=9563' (repeatable)")
    parser.add_argument("--csv", type=Path, default=None, help="summary CSV (default: OUT with .csv)")
    parser.set_defaults(func=_run)
    return parser
