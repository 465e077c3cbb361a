"""The leaderboard's statistics, after rliable (Agarwal et al. 2021, ``rliable==1.2.0``): interquartile means with
95 % percentile-bootstrap confidence intervals, probabilities of improvement and performance profiles.

Point estimates are rliable's own functions (``metrics.aggregate_iqm``, ``metrics.probability_of_improvement``,
``library.run_score_deviation``). Intervals are percentile bootstraps of arch, the library rliable's bootstraps are
built on, with what rliable's ``StratifiedBootstrap`` draws for one task: the runs of a cell resampled with
replacement (``IndependentSamplesBootstrap`` for two samples, each resampled on its own, as rliable's
``StratifiedIndependentBootstrap``). Cells with the same number of runs are bootstrapped together as the columns of
one matrix whose *rows* are resampled, with vectorised statistics that equal rliable's column by column (tested).

Why rows and not rliable's per-column draws: every cell of ``n`` runs then sees the same resampling indices, drawn
from a generator seeded by ``(seed, n)`` alone, so a cell's CI is a function of its own runs. With rliable's
per-column draws a cell's CI moved whenever an unrelated cell joined the leaderboard. Why batched at all: arch's
bootstrap loop costs about 0.2 ms per replication whatever the matrix, so one call per cell would take minutes at
500 runs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["DEFAULT_REPS", "Estimate", "iqm", "iqm_estimates", "performance_profiles", "poi_estimates",
           "probability_of_improvement"]

#: Bootstrap replications (rliable's default for performance profiles; its interval default is 50,000).
DEFAULT_REPS = 2000
_CONFIDENCE = 0.95


@dataclass(frozen=True)
class Estimate:
    """A point estimate and its 95 % bootstrap interval."""

    value: float
    low: float
    high: float


def _generator(seed: int, *sizes: int) -> np.random.Generator:
    # Seeded by the sample sizes alone, not by which other cells share the call: see the module docstring.
    return np.random.default_rng([seed, *sizes])


def _row_bootstrap(samples: Sequence[np.ndarray], statistic: Callable[..., np.ndarray], reps: int,
                   seed: int) -> tuple[np.ndarray, np.ndarray]:
    """95 % percentile CI of ``statistic`` over row resamples of each ``runs × cells`` matrix in ``samples`` (one:
    ``IIDBootstrap``; two, resampled independently: ``IndependentSamplesBootstrap``)."""
    from arch.bootstrap import IIDBootstrap, IndependentSamplesBootstrap

    rng = _generator(seed, *(len(s) for s in samples))
    kind = IIDBootstrap if len(samples) == 1 else IndependentSamplesBootstrap
    ci = kind(*samples, seed=rng).conf_int(statistic, reps=reps, size=_CONFIDENCE, method="percentile")
    return ci[0], ci[1]


def iqm(values: Sequence[float]) -> float:
    """rliable's interquartile mean (the 25 % trimmed mean) of one sample."""
    from rliable import metrics

    return float(metrics.aggregate_iqm(np.asarray(values, dtype=float).reshape(-1, 1)))


def _column_iqm(matrix: np.ndarray) -> np.ndarray:
    """``metrics.aggregate_iqm`` of each column: scipy's ``trim_mean(col, 0.25)``, i.e. the mean of the sorted
    column without its ``int(0.25 n)`` lowest and highest values; written out because scipy's argument handling
    costs ten times the arithmetic at these sizes."""
    n = matrix.shape[0]
    cut = int(0.25 * n)
    return np.sort(matrix, axis=0)[cut:n - cut].mean(axis=0)


def _by_length(samples: Sequence[np.ndarray]) -> dict[int, list[int]]:
    groups: dict[int, list[int]] = {}
    for i, sample in enumerate(samples):
        groups.setdefault(len(sample), []).append(i)
    return groups


def iqm_estimates(samples: Sequence[Sequence[float]], *, reps: int = DEFAULT_REPS, seed: int = 0) -> list[Estimate]:
    """IQM and 95 % stratified-bootstrap CI of each sample (each a cell's runs).

    :raises ValueError: an empty sample.
    """
    arrays = [np.asarray(s, dtype=float) for s in samples]
    if any(len(a) == 0 for a in arrays):
        raise ValueError("iqm_estimates: every sample needs at least one run")
    out: list[Estimate | None] = [None] * len(arrays)
    for _, members in sorted(_by_length(arrays).items()):
        matrix = np.stack([arrays[i] for i in members], axis=1)  # runs x cells
        low, high = _row_bootstrap([matrix], _column_iqm, reps, seed)
        for j, i in enumerate(members):
            out[i] = Estimate(iqm(arrays[i]), float(low[j]), float(high[j]))
    return [e for e in out if e is not None]


def probability_of_improvement(x: Sequence[float], y: Sequence[float]) -> float:
    """rliable's P(X > Y) of one task: the Mann-Whitney U statistic over ``len(x) · len(y)`` (ties count half)."""
    from rliable import metrics

    return float(metrics.probability_of_improvement(np.asarray(x, float).reshape(-1, 1),
                                                    np.asarray(y, float).reshape(-1, 1)))


def _column_poi(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    # U / (n m) per column: x (n, k) against y (m, k).
    greater = (x[:, None, :] > y[None, :, :]).mean(axis=(0, 1))
    ties = (x[:, None, :] == y[None, :, :]).mean(axis=(0, 1))
    return greater + 0.5 * ties


def poi_estimates(pairs: Sequence[tuple[Sequence[float], Sequence[float]]], *, reps: int = DEFAULT_REPS,
                  seed: int = 0) -> list[Estimate]:
    """P(X > Y) and its 95 % CI (X and Y resampled independently) of each ``(x, y)`` pair."""
    xs = [np.asarray(x, dtype=float) for x, _ in pairs]
    ys = [np.asarray(y, dtype=float) for _, y in pairs]
    if any(len(a) == 0 for a in xs + ys):
        raise ValueError("poi_estimates: every sample needs at least one run")
    groups: dict[tuple[int, int], list[int]] = {}
    for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
        groups.setdefault((len(x), len(y)), []).append(i)
    out: list[Estimate | None] = [None] * len(pairs)
    for _, members in sorted(groups.items()):
        x = np.stack([xs[i] for i in members], axis=1)
        y = np.stack([ys[i] for i in members], axis=1)
        low, high = _row_bootstrap([x, y], _column_poi, reps, seed)
        for j, i in enumerate(members):
            out[i] = Estimate(probability_of_improvement(xs[i], ys[i]), float(low[j]), float(high[j]))
    return [e for e in out if e is not None]


def performance_profiles(samples: dict[str, Sequence[float]], taus: np.ndarray, *, reps: int = DEFAULT_REPS,
                         seed: int = 0) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """rliable's score distributions (fraction of runs with score > τ) with 95 % CIs: ``(profiles, cis)`` as
    :func:`rliable.library.create_performance_profile` returns them (``cis[k]`` is ``[lower, upper]``)."""
    from rliable import library

    taus = np.asarray(taus, dtype=float)
    arrays = {k: np.asarray(v, dtype=float) for k, v in samples.items()}
    names = list(arrays)
    profiles = {k: np.array([library.run_score_deviation(arrays[k], t) for t in taus]) for k in names}
    cis: dict[str, np.ndarray] = {}

    def stacked_profile(matrix: np.ndarray) -> np.ndarray:  # runs x methods -> (methods * taus,)
        return (matrix[:, :, None] > taus[None, None, :]).mean(axis=0).ravel()

    for _, members in sorted(_by_length([arrays[k] for k in names]).items()):
        matrix = np.stack([arrays[names[i]] for i in members], axis=1)
        low, high = (b.reshape(len(members), len(taus)) for b in _row_bootstrap([matrix], stacked_profile, reps, seed))
        for j, i in enumerate(members):
            cis[names[i]] = np.stack([low[j], high[j]])
    return profiles, cis
