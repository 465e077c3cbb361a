"""Paired contrasts by seed (issue #26): two schedules of one cell compared run against run where they share a
seed, beside the unpaired figure over the same runs, with Holm's correction over the primary contrasts.

* **Pairing rule.** A cell is ``(env, kwargs, split, recipe)`` (:func:`~tolman.agents.leaderboard.tables.cell_key`);
  within it, a contrast ``method:baseline`` pairs the complete run of ``method`` and the complete run of
  ``baseline`` that have the same ``seed``. Seeds that only one schedule has, or runs without a value of the
  metric, are left out (``n_pairs`` counts what is left; ``seeds`` lists them). Two complete runs of one schedule
  and seed in one cell are an error (a pair would be a guess).
* **Difference.** ``diff = mean over pairs of (method − baseline)`` in the metric's own units, with a 95 %
  percentile bootstrap over seeds (pairs resampled with replacement; a numpy Generator seeded by
  ``(seed, n_pairs)``, so a row's CI depends on its own pairs alone).
* **Paired probability of improvement** ``= mean over pairs of 1[a better than b] + 0.5 · 1[a = b]`` ("better":
  higher, or shorter for episode lengths), with its bootstrap over the same seed resamples. The **unpaired**
  probability of improvement (rliable's, every method run against every baseline run) is computed over the same
  paired runs, with its CI from :func:`~tolman.agents.leaderboard.stats.poi_estimates`.
* **Test.** ``p_value``: the two-sided exact sign-flip permutation test of the mean difference
  (``scipy.stats.permutation_test``, ``permutation_type="samples"``: every one of the ``2^n`` sign patterns when
  ``n_pairs <= 16``); with 5 pairs the smallest p-value it can give is ``2/32 = 0.0625``.
* **Multiple comparisons.** ``p_holm``: Holm's step-down correction (``statsmodels``' ``multipletests``, method
  ``holm``; statsmodels comes with arch) over the rows whose contrast is declared primary, one family per metric
  (all cells together); ``holm_m`` is that family's size. Rows of contrasts that are not primary leave both empty.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tolman.agents.leaderboard.stats import DEFAULT_REPS, poi_estimates

__all__ = ["PAIRED_COLUMNS", "Contrast", "add_holm", "holm", "paired_bootstrap", "paired_rows", "parse_contrasts",
           "resolve_contrasts", "sig", "sign_flip_p"]

PAIRED_COLUMNS = ("env", "kwargs", "split", "recipe", "steps", "metric", "method", "baseline", "primary", "n_pairs",
                  "seeds", "diff", "diff_ci_low", "diff_ci_high", "paired_poi", "paired_poi_ci_low",
                  "paired_poi_ci_high", "unpaired_poi", "unpaired_poi_ci_low", "unpaired_poi_ci_high", "p_value",
                  "p_holm", "holm_m")
_CONFIDENCE = 0.95
_EXACT_PAIRS = 16  # up to 2^16 sign patterns: exact; beyond, a Monte-Carlo permutation test


@dataclass(frozen=True)
class Contrast:
    """``method`` against ``baseline`` (schedule specs as runs.csv's ``schedule`` column spells them)."""

    method: str
    baseline: str
    primary: bool = False

    @property
    def name(self) -> str:
        return f"{self.method}:{self.baseline}"


def parse_contrasts(text: str | None, flag: str = "--contrasts") -> list[tuple[str, str]]:
    """``"s2d-c2:dense,s2d-c2:sparse"`` -> ``[("s2d-c2", "dense"), ("s2d-c2", "sparse")]``; None or "" -> ``[]``.

    :raises ValueError: an item without exactly one ``:``, an empty side, or a schedule against itself.
    """
    out: list[tuple[str, str]] = []
    for item in (text or "").split(","):
        item = item.strip()
        if not item:
            continue
        parts = [p.strip() for p in item.split(":")]
        if len(parts) != 2 or not all(parts):
            raise ValueError(f"{flag}: {item!r} is not METHOD:BASELINE (e.g. s2d-c2:dense)")
        if parts[0] == parts[1]:
            raise ValueError(f"{flag}: {item!r} compares a schedule with itself")
        if (parts[0], parts[1]) not in out:
            out.append((parts[0], parts[1]))
    return out


def resolve_contrasts(contrasts: Sequence[tuple[str, str]], primary: Sequence[tuple[str, str]],
                      schedules: Iterable[str] = (), s2d: Mapping[str, bool] | None = None) -> list[Contrast]:
    """The contrasts to report: ``contrasts`` and ``primary`` (primary ones are reported whether or not listed in
    ``contrasts``); when both are empty, every S2D schedule against every other schedule of ``schedules``
    (``s2d[schedule]``: whether its runs are S2D), as improvement.csv has them, none primary."""
    if not contrasts and not primary:
        flags = s2d or {}
        names = sorted(set(schedules))
        return [Contrast(m, b) for m in names if flags.get(m) for b in names if not flags.get(b)]
    wanted = list(contrasts) + [c for c in primary if c not in contrasts]
    return [Contrast(m, b, (m, b) in primary) for m, b in wanted]


def sig(value: float) -> float:
    """A p-value or test statistic to 6 significant digits (a fixed 6 decimals would turn 1e-9 into 0)."""
    return float(f"{value:.6g}")


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm-adjusted p-values (statsmodels' ``multipletests(..., method="holm")``), in the given order."""
    if not p_values:
        return []
    from statsmodels.stats.multitest import multipletests

    return [float(p) for p in multipletests(np.asarray(p_values, dtype=float), method="holm")[1]]


def _pairs(method_rows: Sequence[Mapping[str, Any]], baseline_rows: Sequence[Mapping[str, Any]], metric: str,
           where: str) -> list[tuple[str, float, float]]:
    from tolman.agents.rundir.results import to_float

    def by_seed(rows: Sequence[Mapping[str, Any]]) -> dict[str, float]:
        out: dict[str, float] = {}
        seen: set[str] = set()
        for row in rows:
            seed = str(row.get("seed"))
            if seed in seen:
                raise ValueError(f"{where}: two complete runs of schedule {row.get('schedule')!r} with seed {seed}; "
                                 "paired contrasts need one run per schedule and seed")
            seen.add(seed)
            value = to_float(row.get(metric))
            if value is not None:
                out[seed] = value
        return out

    a, b = by_seed(method_rows), by_seed(baseline_rows)
    common = sorted(set(a) & set(b), key=lambda s: (len(s), s))
    return [(s, a[s], b[s]) for s in common]


def sign_flip_p(diffs: np.ndarray, seed: int = 0) -> float:
    """The two-sided sign-flip permutation p-value of the mean of paired ``diffs``: exact up to 16 pairs, else 9,999
    draws seeded by ``(seed, n)``; 1.0 for one pair or all-zero differences."""
    from scipy import stats

    if not np.any(diffs != 0):
        return 1.0
    if len(diffs) == 1:  # its two sign patterns are equally extreme: exactly 1 (scipy refuses one observation)
        return 1.0
    if len(diffs) <= _EXACT_PAIRS:  # every sign pattern: no random draw
        extra: dict[str, Any] = {"n_resamples": np.inf}
    else:  # scipy >= 1.15 spells the generator rng=
        extra = {"n_resamples": 9999, "rng": np.random.default_rng([seed, len(diffs)])}
    result = stats.permutation_test((diffs,), np.mean, permutation_type="samples", alternative="two-sided",
                                    **extra)
    return float(result.pvalue)


def paired_bootstrap(diffs: np.ndarray, wins: np.ndarray, reps: int, seed: int) -> tuple[float, float, float, float]:
    """95 % percentile intervals of the mean of ``diffs`` and of ``wins`` over ``reps`` resamples of the pairs, from
    a Generator seeded by ``(seed, n)``: ``(diff_low, diff_high, wins_low, wins_high)``."""
    rng = np.random.default_rng([seed, len(diffs)])
    idx = rng.integers(0, len(diffs), size=(reps, len(diffs)))
    alpha = (1 - _CONFIDENCE) / 2
    d = np.quantile(diffs[idx].mean(axis=1), [alpha, 1 - alpha])
    w = np.quantile(wins[idx].mean(axis=1), [alpha, 1 - alpha])
    return float(d[0]), float(d[1]), float(w[0]), float(w[1])


def paired_rows(runs: Iterable[Mapping[str, Any]], contrasts: Sequence[tuple[str, str]] = (),
                primary: Sequence[tuple[str, str]] = (), *, reps: int = DEFAULT_REPS,
                seed: int = 0) -> list[dict[str, Any]]:
    """paired.csv's rows (:data:`PAIRED_COLUMNS`) from runs.csv's rows: one per cell, directional metric and
    contrast whose two schedules both have complete runs in the cell sharing at least one seed.

    :raises ValueError: a primary or listed contrast names a schedule no complete run has, or two complete runs of
        one schedule and seed in one cell.
    """
    from tolman.agents.leaderboard.tables import METRICS, cell_key, is_s2d, schedule_order

    complete = [r for r in runs if r.get("status") == "complete"]
    cells: dict[tuple[str, str, str, str], dict[str, list[Mapping[str, Any]]]] = defaultdict(lambda: defaultdict(list))
    for row in complete:
        cells[cell_key(row)][str(row["schedule"])].append(row)
    schedules = {str(r["schedule"]) for r in complete}
    for name in {s for c in (*contrasts, *primary) for s in c} - schedules:
        raise ValueError(f"--contrasts/--primary: no complete run has schedule {name!r} (they have "
                         f"{', '.join(sorted(schedules, key=schedule_order))})")
    s2d = {s: all(is_s2d(r) for c in cells.values() for r in c.get(s, ())) for s in schedules}
    resolved = resolve_contrasts(contrasts, primary, sorted(schedules, key=schedule_order), s2d)
    wanted: list[dict[str, Any]] = []
    unpaired: list[tuple[list[float], list[float]]] = []
    for key, by_schedule in sorted(cells.items()):
        env, kwargs, split, recipe = key
        for metric, direction in METRICS.items():
            if direction == 0:
                continue
            for contrast in resolved:
                if contrast.method not in by_schedule or contrast.baseline not in by_schedule:
                    continue
                where = f"{env} {kwargs} {split} (recipe {recipe})"
                pairs = _pairs(by_schedule[contrast.method], by_schedule[contrast.baseline], metric, where)
                if not pairs:
                    continue
                a = np.array([p[1] for p in pairs])
                b = np.array([p[2] for p in pairs])
                diffs = a - b
                wins = (direction * diffs > 0) + 0.5 * (diffs == 0)
                d_low, d_high, w_low, w_high = paired_bootstrap(diffs, wins.astype(float), reps, seed)
                steps = {str(r["steps"]) for s in (contrast.method, contrast.baseline) for r in by_schedule[s]}
                wanted.append({"env": env, "kwargs": kwargs, "split": split, "recipe": recipe,
                               "steps": steps.pop() if len(steps) == 1 else "mixed", "metric": metric,
                               "method": contrast.method, "baseline": contrast.baseline,
                               "primary": contrast.primary, "n_pairs": len(pairs),
                               "seeds": ";".join(p[0] for p in pairs), "diff": round(float(diffs.mean()), 6),
                               "diff_ci_low": round(d_low, 6), "diff_ci_high": round(d_high, 6),
                               "paired_poi": round(float(wins.mean()), 6), "paired_poi_ci_low": round(w_low, 6),
                               "paired_poi_ci_high": round(w_high, 6),
                               "p_value": sig(sign_flip_p(diffs, seed))})
                unpaired.append((list(direction * a), list(direction * b)))
    for row, est in zip(wanted, poi_estimates(unpaired, reps=reps, seed=seed + 1), strict=True):
        row.update(unpaired_poi=round(est.value, 6), unpaired_poi_ci_low=round(est.low, 6),
                   unpaired_poi_ci_high=round(est.high, 6))
    add_holm(wanted)
    return wanted


def add_holm(rows: list[dict[str, Any]]) -> None:
    """Fill ``p_holm`` and ``holm_m`` of the primary rows, one Holm family per ``metric`` (in place)."""
    families: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for row in rows:
        row.setdefault("p_holm", None)
        row.setdefault("holm_m", None)
        if row["primary"] and row.get("p_value") is not None:
            families[str(row["metric"])].append(row)
    for members in families.values():
        for row, adjusted in zip(members, holm([r["p_value"] for r in members]), strict=True):
            row["p_holm"] = sig(adjusted)
            row["holm_m"] = len(members)
