"""Time-to-learn (issue #26): per run, the environment steps to its first evaluation that meets a threshold,
censored at its budget; Kaplan–Meier curves per schedule and a log-rank test per contrast (scipy ≥ 1.11's
``scipy.stats.ecdf`` on ``CensoredData`` and ``scipy.stats.logrank``).

* **Threshold.** ``METRIC>=X`` (or ``METRIC<=X`` for a lower-is-better metric), by default ``success_tight>=0.75``:
  success within the tight episode limit on at least three quarters of the evaluation episodes. It is judged on
  the goal group the leaderboard was built for (curves.csv's rows: ``--goal``; for the cross maze's trained
  goals, ``--goal train``).
* **Event and censoring.** A complete run's ``time`` is the ``step`` of its first evaluation that meets the
  threshold (``event`` 1). A run whose evaluations never meet it is *censored* at its budget (``steps``, ``event``
  0), or at its last evaluation where that came later (the trainer stops at the first rollout boundary at or past
  ``steps``, so a 250k run's last evaluation is at 250,880): it stays in the analysis as "not learned within the
  budget", never dropped. A run none of whose
  evaluations has a value of the metric (an older eval.csv without the column) is left out, as is every run that
  is not complete and every run with a budget of 0 (``tolman evaluate`` of an external policy: nothing trained).
* **Kaplan–Meier.** Per (cell, schedule): the fraction of runs not yet learned after ``t`` steps; ``median`` is
  the first step where it is at or below 0.5 (empty when it never is: fewer than half learned).
* **Log-rank.** Per cell and contrast (:mod:`tolman.agents.leaderboard.paired`'s contrasts), two-sided, with
  Holm's correction over the primary contrasts (one family: the whole table).
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["LOGRANK_COLUMNS", "TTL_COLUMNS", "Learned", "km_curve", "km_median", "logrank_rows", "parse_learned",
           "plot_km", "time_to_learn"]

TTL_COLUMNS = ("run", "env", "kwargs", "split", "recipe", "schedule", "seed", "steps", "criterion", "time", "event",
               "n_evals")
LOGRANK_COLUMNS = ("env", "kwargs", "split", "recipe", "steps", "criterion", "method", "baseline", "primary",
                   "n_method", "n_baseline", "events_method", "events_baseline", "median_method", "median_baseline",
                   "statistic", "p_value", "p_holm", "holm_m")


@dataclass(frozen=True)
class Learned:
    """The threshold that counts a run as learned: ``metric op threshold``."""

    metric: str
    op: str
    threshold: float

    def __str__(self) -> str:
        return f"{self.metric}{self.op}{self.threshold:g}"

    def met(self, value: float) -> bool:
        return value >= self.threshold if self.op == ">=" else value <= self.threshold


def parse_learned(text: str, flag: str = "--learned") -> Learned:
    """``"success_tight>=0.75"`` -> ``Learned("success_tight", ">=", 0.75)``.

    :raises ValueError: not ``METRIC>=X`` / ``METRIC<=X``, or a metric curves.csv does not have.
    """
    from tolman.agents.rundir.results import EVAL_METRICS

    match = re.fullmatch(r"\s*([a-z_]+)\s*(>=|<=)\s*([-+0-9.eE]+)\s*", text or "")
    if not match:
        raise ValueError(f"{flag}: {text!r} is not METRIC>=X or METRIC<=X (e.g. success_tight>=0.75)")
    metric, op, value = match.groups()
    if metric not in EVAL_METRICS:
        raise ValueError(f"{flag}: {metric!r} is not an evaluation metric; use one of {', '.join(EVAL_METRICS)}")
    try:
        threshold = float(value)
    except ValueError:
        raise ValueError(f"{flag}: {value!r} is not a number") from None
    return Learned(metric, op, threshold)


def time_to_learn(curve_rows: Iterable[Mapping[str, Any]], learned: Learned) -> list[dict[str, Any]]:
    """One row per complete run of curves.csv (:data:`TTL_COLUMNS`): its first step that meets ``learned``
    (``event`` 1), else its budget or its last evaluation, whichever is later (``event`` 0, censored)."""
    from tolman.agents.rundir.results import to_float

    by_run: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    for row in curve_rows:
        if row.get("status") == "complete":
            by_run[str(row["run"])].append(row)
    out = []
    for run, rows in sorted(by_run.items()):
        evals = sorted(((int(float(r["step"])), to_float(r.get(learned.metric))) for r in rows), key=lambda e: e[0])
        evals = [(s, v) for s, v in evals if v is not None]
        if not evals:
            continue
        head = rows[0]
        budget = to_float(head.get("steps"))
        if not budget:  # an external policy's evaluation (steps 0): no training, nothing to learn
            continue
        first = next((s for s, v in evals if learned.met(v)), None)
        out.append({"run": run, **{k: head.get(k) for k in ("env", "kwargs", "split", "recipe", "schedule", "seed")},
                    "steps": head.get("steps"), "criterion": str(learned),
                    "time": first if first is not None else int(max(budget or 0, evals[-1][0])),
                    "event": int(first is not None), "n_evals": len(evals)})
    return out


def _data(rows: Sequence[Mapping[str, Any]]) -> Any:
    from scipy import stats

    times = np.array([float(r["time"]) for r in rows])
    events = np.array([int(r["event"]) == 1 for r in rows])
    return stats.CensoredData(uncensored=times[events], right=times[~events])


def km_curve(rows: Sequence[Mapping[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
    """Kaplan–Meier ``(times, fraction not yet learned)`` (``scipy.stats.ecdf(...).sf``), starting at ``(0, 1)``;
    without any event, ``([0], [1])``."""
    from scipy import stats

    if not any(int(r["event"]) == 1 for r in rows):
        return np.array([0.0]), np.array([1.0])
    sf = stats.ecdf(_data(rows)).sf
    return np.concatenate([[0.0], sf.quantiles]), np.concatenate([[1.0], sf.probabilities])


def km_median(rows: Sequence[Mapping[str, Any]]) -> float | None:
    """The first step at which the Kaplan–Meier fraction not yet learned is at or below 0.5; None if never."""
    times, surv = km_curve(rows)
    hit = np.nonzero(surv <= 0.5 + 1e-12)[0]
    return float(times[hit[0]]) if len(hit) else None


def _cells(ttl_rows: Iterable[Mapping[str, Any]]) -> dict[tuple[str, str, str, str], dict[str, list[Any]]]:
    from tolman.agents.leaderboard.tables import cell_key

    cells: dict[tuple[str, str, str, str], dict[str, list[Any]]] = defaultdict(lambda: defaultdict(list))
    for row in ttl_rows:
        cells[cell_key(row)][str(row["schedule"])].append(row)
    return cells


def logrank_rows(ttl_rows: Sequence[Mapping[str, Any]], contrasts: Sequence[tuple[str, str]] = (),
                 primary: Sequence[tuple[str, str]] = (),
                 s2d: Mapping[str, bool] | None = None) -> list[dict[str, Any]]:
    """The log-rank table (:data:`LOGRANK_COLUMNS`): per cell and contrast whose two schedules both have runs in
    ``ttl_rows``; ``p_value`` empty where neither schedule learned (no event: nothing to compare), such rows are
    left out of Holm's family. ``s2d``: as :func:`~tolman.agents.leaderboard.paired.resolve_contrasts`."""
    from scipy import stats

    from tolman.agents.leaderboard.paired import add_holm, resolve_contrasts, sig
    from tolman.agents.leaderboard.tables import schedule_order

    cells = _cells(ttl_rows)
    schedules = sorted({str(r["schedule"]) for r in ttl_rows}, key=schedule_order)
    resolved = resolve_contrasts(contrasts, primary, schedules, s2d)
    out: list[dict[str, Any]] = []
    for key, by_schedule in sorted(cells.items()):
        for contrast in resolved:
            x, y = by_schedule.get(contrast.method), by_schedule.get(contrast.baseline)
            if not x or not y:
                continue
            ex, ey = (sum(int(r["event"]) for r in rows) for rows in (x, y))
            statistic = p_value = None
            if ex + ey:
                with np.errstate(invalid="ignore"):  # zero variance is handled below, not warned about
                    result = stats.logrank(_data(x), _data(y), alternative="two-sided")
                statistic, p_value = sig(float(result.statistic)), sig(float(result.pvalue))
                if math.isnan(float(result.statistic)):
                    # Zero variance: at every event time all runs at risk learned, so observed = expected in
                    # both arms (e.g. one run each, learning at the same evaluation): no evidence, p = 1.
                    statistic, p_value = 0.0, 1.0
            steps = {str(r["steps"]) for r in (*x, *y)}
            out.append({"env": key[0], "kwargs": key[1], "split": key[2], "recipe": key[3],
                        "steps": steps.pop() if len(steps) == 1 else "mixed", "criterion": x[0]["criterion"],
                        "method": contrast.method, "baseline": contrast.baseline, "primary": contrast.primary,
                        "n_method": len(x), "n_baseline": len(y), "events_method": ex, "events_baseline": ey,
                        "median_method": km_median(x), "median_baseline": km_median(y), "statistic": statistic,
                        "p_value": p_value, "metric": "time_to_learn"})
    add_holm(out)
    for row in out:
        row.pop("metric")
    return out


def plot_km(ttl_rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """One PNG: a panel per cell, a Kaplan–Meier step curve per schedule (fraction of runs not yet learned),
    censored runs marked ``+`` at their budget."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tolman.agents.leaderboard.report import section_title
    from tolman.agents.leaderboard.tables import schedule_order
    from tolman.agents.rundir.files import save_figure

    cells = sorted(_cells(ttl_rows).items())
    if not cells:
        raise ValueError("--km-plot: no complete run has an evaluation of the time-to-learn metric")
    fig, axes = plt.subplots(len(cells), 1, figsize=(6.4, 3.6 * len(cells)), squeeze=False)
    criterion = ttl_rows[0]["criterion"]
    for ax, (key, by_schedule) in zip(axes[:, 0], cells, strict=True):
        for i, schedule in enumerate(sorted(by_schedule, key=schedule_order)):
            rows = by_schedule[schedule]
            times, surv = km_curve(rows)
            end = max(float(r["time"]) for r in rows)
            color = plt.get_cmap("tab10")(i % 10)
            ax.step(np.append(times, end), np.append(surv, surv[-1]), where="post", color=color,
                    label=f"{schedule} ({sum(int(r['event']) for r in rows)}/{len(rows)} learned)")
            censored = [float(r["time"]) for r in rows if int(r["event"]) == 0]
            if censored:
                at = surv[np.searchsorted(times, censored, side="right") - 1]  # the step curve's value there
                ax.plot(censored, at, "+", color=color, markersize=9)
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel("environment steps")
        ax.set_ylabel("fraction not yet learned")
        ax.set_title(section_title(*key), fontsize=8)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(f"Kaplan–Meier time to {criterion} (+: censored at the budget)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, Path(path), dpi=100)
    plt.close(fig)
    return Path(path)
