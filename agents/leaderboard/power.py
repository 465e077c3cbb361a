"""``tolman power``: how many seeds a time-to-learn comparison needs, by simulation from measured runs.

A planned comparison of two schedules is sized before it is run: given the time-to-learn of runs already measured
(``tolman leaderboard --survival-csv``'s table, one row per run), how many seeds per schedule does a two-sided
log-rank test need to detect a given speed-up, and what is the smallest speed-up a given number of seeds detects?

**Model** (nonparametric: no distribution is fitted to the measured times).

* **Baseline arm.** The measured runs of one schedule (``--schedule``) of one env (``--env``): their ``time``,
  ``event`` and ``steps``. One simulated experiment at ``n`` seeds draws ``n`` of them with replacement (a
  bootstrap: the measured runs stand for the population of seeds, spread and censoring included).
* **Method arm.** Independently, ``n`` more draws from the same runs, each *event* time multiplied by the
  ``effect`` (an acceleration factor: 0.5 learns in half the steps, 1.0 is no difference), rounded *up* to the
  evaluation grid (``--eval-every``; learning is only seen at an evaluation), and censored at the run's budget where
  the scaled time passes it (a slow-down, ``effect > 1``). A run censored in the baseline stays censored, at the
  same time, in the method arm: its true time is unknown, so no speed-up is credited to it. This is conservative:
  a real speed-up would turn some of those runs into events and the test would see more of a difference.
* **Shared trajectories** (``--shared-until T``). An S2D run is its seed's Only Sparse run until its switch at
  ``T``: same initialisation, same episodes, same updates. Compared with Only Sparse, the two arms are then one set
  of seeds (the method arm's draws are the baseline arm's), and only what happens after ``T`` can differ: an event
  time ``t <= T`` is the baseline's own, a later one becomes ``T + effect * (t - T)`` (rounded up and censored as
  above). A run that learns before the switch is the same run in both arms, so such a design has less power than
  independent arms of the same times; without ``--shared-until`` the arms are independent.
* **Detection.** ``scipy.stats.logrank``'s two-sided p-value below ``alpha / holm_m`` (``holm_m`` primary tests
  in the family: Holm's first step is Bonferroni's, so a contrast passing it passes Holm's procedure whatever the
  other tests give; conservative for the family) *and* the method arm learned faster: its restricted mean time not
  yet learned (the area under its Kaplan–Meier curve up to the shorter follow-up of the two arms; an arm whose
  last runs all learned is followed for ever, its curve being 0 from then on) is lower than the
  baseline's. A significant difference the wrong way round is not a detection, nor is a simulation in which neither
  arm has an event (nothing to test).
* **Power** is the fraction of ``sims`` simulations that detect, with its Clopper–Pearson 95 % interval
  (``scipy.stats.binomtest(...).proportion_ci(method="exact")``): the Monte-Carlo error of the estimate, not the
  uncertainty from having measured few baseline runs, which it does not include.

**Assumptions**, to state beside any figure this gives: the measured runs are representative of the seeds the
planned experiment will use (same env, recipe, budget and evaluation schedule); the method changes time-to-learn
by a constant factor on every run that learns (an accelerated-failure-time effect), and does not make runs learn
that the baseline never does; runs are independent (two arms of the planned experiment are not paired by seed,
which a paired design could only improve on), except with ``--shared-until``, where each seed's two runs are one
run up to ``T``.

**Speed.** ``sims x len(seeds) x len(effects)`` log-rank tests are run. ``scipy.stats.logrank`` costs about 2 ms a
call, so the simulation computes the same statistic vectorised over simulations (counts of each measured run per
arm times precomputed event and at-risk indicators; the same ties rule and hypergeometric variance as scipy's);
``tests/test_power.py`` checks it against ``scipy.stats.logrank`` on random samples.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import reduce
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["POWER_COLUMNS", "Baseline", "PowerResult", "add_power_parser", "draw_arm", "infer_eval_every",
           "load_baseline", "logrank_pvalues", "parse_effects", "parse_seeds", "plot_power", "power_table",
           "run_power", "scale_times", "simulate_power", "smallest_effects"]

POWER_COLUMNS = ("schedule", "env", "n_seeds", "effect", "power", "power_ci_low", "power_ci_high", "sims", "alpha",
                 "holm_m", "alpha_per_test", "eval_every", "baseline_runs", "baseline_events", "shared_until")
_REQUIRED = ("env", "schedule", "steps", "time", "event")
#: Simulations per vectorised block: bounds memory (a few ``(block, distinct times)`` float arrays) and paces the
#: progress bar. It does not change the results: every draw is made before the blocks are cut.
_BLOCK = 250
#: Below this many simulated experiments the command takes about a second: no progress bar.
_PROGRESS_FROM = 20_000
#: Pooled columns named in the summary when the baseline's runs differ in them: a reader should know what was pooled.
_POOLED = ("kwargs", "split", "recipe", "steps", "criterion")


@dataclass(frozen=True)
class Baseline:
    """The measured runs one arm is drawn from.

    Attributes:
        schedule: the schedule the runs were trained with.
        env: their env id.
        times: time-to-learn per run (env steps to the first evaluation meeting the criterion, or the censoring time).
        events: per run, whether it learned (True) or is censored at ``times`` (False).
        budgets: per run, the last step it was followed to: its ``steps``, or its ``time`` where that is later (the
            trainer stops at the first rollout boundary at or past ``steps``), so ``effect`` 1 reproduces every run.
        pooled: the columns whose values differ between the runs, each with its distinct values (for the summary).
    """

    schedule: str
    env: str
    times: np.ndarray
    events: np.ndarray
    budgets: np.ndarray
    pooled: Mapping[str, tuple[str, ...]]

    @property
    def n_runs(self) -> int:
        return int(self.times.size)

    @property
    def n_events(self) -> int:
        return int(self.events.sum())


@dataclass(frozen=True)
class PowerResult:
    """One cell of the power table: ``detected`` of ``sims`` simulated experiments at ``n_seeds`` and ``effect``."""

    n_seeds: int
    effect: float
    detected: int
    sims: int

    @property
    def power(self) -> float:
        return self.detected / self.sims

    def ci(self) -> tuple[float, float]:
        """The Clopper–Pearson 95 % interval of :attr:`power` (its Monte-Carlo error; the leaderboard's
        :func:`~tolman.agents.leaderboard.tables.clopper_pearson`, to 6 decimals)."""
        from tolman.agents.leaderboard.tables import clopper_pearson

        low, high = clopper_pearson(self.power, self.sims)
        assert low is not None and high is not None  # detected <= sims, sims >= 1: always a whole count
        return low, high


# ---------------------------------------------------------------------------------------------------------------
# Input


def _read_rows(path: Path) -> list[dict[str, str]]:
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"SURVIVAL_CSV: {path} {'is a directory' if path.is_dir() else 'does not exist'}; give the "
                         "time-to-learn CSV of `tolman leaderboard --survival-csv`")
    try:
        with path.open(newline="") as handle:
            reader = csv.DictReader(handle)
            rows = list(reader)
            columns = reader.fieldnames or []
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ValueError(f"SURVIVAL_CSV: cannot read {path}: {getattr(exc, 'strerror', None) or exc}") from None
    missing = [c for c in _REQUIRED if c not in columns]
    if missing:
        raise ValueError(f"SURVIVAL_CSV: {path} has no column {', '.join(missing)}; is it the time-to-learn CSV of "
                         "`tolman leaderboard --survival-csv`?")
    return rows


def _pick(rows: list[dict[str, str]], column: str, wanted: str | None, flag: str, path: Path) -> tuple[str, list]:
    """The rows whose ``column`` is ``wanted``; with ``wanted`` None, all rows if they share one value."""
    values = sorted({r[column] for r in rows})
    if wanted is None:
        if len(values) > 1:
            raise ValueError(f"{flag}: {path} holds several {column}s ({', '.join(values)}); pick the baseline "
                             f"with {flag}")
        return values[0], rows
    picked = [r for r in rows if r[column] == wanted]
    if not picked:
        raise ValueError(f"{flag}: no run of {column} {wanted!r} in {path} (it has {', '.join(values)})")
    return wanted, picked


def _number(row: Mapping[str, str], column: str, line: int, path: Path) -> float:
    try:
        value = float(row[column])
    except (TypeError, ValueError):
        raise ValueError(f"SURVIVAL_CSV: {path} line {line}: {column} {row[column]!r} is not a number") from None
    if not math.isfinite(value) or value < 0:
        raise ValueError(f"SURVIVAL_CSV: {path} line {line}: {column} {row[column]!r} is not a non-negative number")
    return value


def load_baseline(path: Path, schedule: str | None = None, env: str | None = None) -> Baseline:
    """The baseline arm's runs from a time-to-learn CSV (``tolman leaderboard --survival-csv``).

    Args:
        path: the CSV; it needs the columns ``env, schedule, steps, time, event``.
        schedule: the schedule whose runs form the baseline; None when the CSV (after ``env``) holds one schedule.
        env: the env; None when the CSV holds one env.

    Returns:
        The :class:`Baseline`.

    Raises:
        ValueError: naming the argument: the file is absent, unreadable or lacks a column; a value is not a number
            or an event not 0/1; ``schedule`` or ``env`` is needed (several in the file) or matches no run; or no
            baseline run learned (with no event in the baseline no speed-up can show, so power cannot be estimated).
    """
    path = Path(path)
    rows = _read_rows(path)
    if not rows:
        raise ValueError(f"SURVIVAL_CSV: {path} has no runs")
    env_id, rows = _pick(rows, "env", env, "--env", path)
    name, rows = _pick(rows, "schedule", schedule, "--schedule", path)
    times, events, budgets = [], [], []
    for line, row in enumerate(rows, start=2):  # line 1 is the header
        time = _number(row, "time", line, path)
        if time <= 0:
            raise ValueError(f"SURVIVAL_CSV: {path} line {line}: time {row['time']!r} must be positive")
        if str(row["event"]).strip() not in ("0", "1"):
            raise ValueError(f"SURVIVAL_CSV: {path} line {line}: event {row['event']!r} is not 0 or 1")
        times.append(time)
        events.append(str(row["event"]).strip() == "1")
        budgets.append(max(_number(row, "steps", line, path), time))
    baseline = Baseline(name, env_id, np.array(times), np.array(events, dtype=bool), np.array(budgets),
                        {c: tuple(sorted({r[c] for r in rows})) for c in _POOLED
                         if c in rows[0] and len({r[c] for r in rows}) > 1})
    if not baseline.n_events:
        raise ValueError(f"--schedule: none of the {baseline.n_runs} runs of {name} on {env_id} in {path} learned "
                         "(every one is censored); with no event in the baseline a speed-up cannot show, so power "
                         "cannot be estimated from these runs")
    return baseline


def _comma_list(text: str, flag: str, convert: Callable[[str], Any], what: str, example: str) -> list[Any]:
    """The comma-separated items of ``text``, each through ``convert`` (which raises a ValueError naming
    ``flag``), duplicates dropped, order kept; :raises ValueError: no item at all."""
    out: list[Any] = []
    for item in (text or "").split(","):
        item = item.strip()
        if item and (value := convert(item)) not in out:
            out.append(value)
    if not out:
        raise ValueError(f"{flag}: give at least one {what}, e.g. {example}")
    return out


def parse_seeds(text: str, flag: str = "--seeds") -> list[int]:
    """``"5,10,15,20"`` -> ``[5, 10, 15, 20]`` (duplicates dropped, order kept).

    Raises:
        ValueError: naming ``flag``: empty, not an int, or fewer than 2 seeds (one run per arm has no spread).
    """
    def seeds(item: str) -> int:
        try:
            n = int(item)
        except ValueError:
            raise ValueError(f"{flag}: {item!r} is not a whole number of seeds") from None
        if n < 2:
            raise ValueError(f"{flag}: {n} seeds per arm is too few; give at least 2")
        return n

    return _comma_list(text, flag, seeds, "number of seeds", "5,10,15,20")


def parse_effects(text: str, flag: str = "--effects") -> list[float]:
    """``"1,0.75,0.5"`` -> ``[1.0, 0.75, 0.5]`` (duplicates dropped, order kept).

    Raises:
        ValueError: naming ``flag``: empty, not a number, or not a finite number > 0.
    """
    def effect(item: str) -> float:
        try:
            value = float(item)
        except ValueError:
            raise ValueError(f"{flag}: {item!r} is not a number") from None
        if not math.isfinite(value) or value <= 0:
            raise ValueError(f"{flag}: {item} is not an acceleration factor > 0 (0.5: learns in half the steps; "
                             "1: no difference)")
        return value

    return _comma_list(text, flag, effect, "effect", "1,0.75,0.5,0.33")


# ---------------------------------------------------------------------------------------------------------------
# The model


def infer_eval_every(times: np.ndarray, events: np.ndarray) -> int:
    """The evaluation grid implied by measured runs: the greatest common divisor of their distinct positive event
    times. Evaluations at multiples of a grid step give a multiple of that step: the step itself once the runs
    learned at enough different evaluations, a coarser one otherwise (which rounds the method arm's times up
    further: conservative). Evaluations that are not evenly spaced give a common divisor (e.g. the rollout size).

    Returns:
        The GCD; 0 (no rounding) when an event time is not a whole number or there is none.
    """
    learned = np.unique(np.asarray(times, dtype=float)[np.asarray(events, dtype=bool)])
    learned = learned[learned > 0]
    if not learned.size or np.any(learned != np.round(learned)):
        return 0
    return int(reduce(math.gcd, (int(t) for t in learned)))


def scale_times(times: np.ndarray, events: np.ndarray, budgets: np.ndarray, effect: float,
                eval_every: float, shared_until: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The method arm's version of measured runs: event times times ``effect``, rounded up to the grid, censored at
    the run's budget when later; censored runs unchanged. With ``shared_until`` ``T``, only the time after ``T`` is
    scaled: an event at ``t <= T`` is kept as measured (the method run is the baseline run up to ``T``), a later one
    becomes ``T + effect * (t - T)``.

    Args:
        times: time-to-learn per run.
        events: per run, learned (True) or censored (False).
        budgets: per run, the step it was followed to (the latest a scaled time can be seen as an event).
        effect: the acceleration factor (> 0).
        eval_every: the evaluation grid; 0 for no rounding.
        shared_until: the step up to which the method run is the baseline run (None: no shared prefix).

    Returns:
        ``(times, events)`` of the method arm, new arrays.
    """
    times = np.asarray(times, dtype=float)
    events = np.asarray(events, dtype=bool)
    budgets = np.asarray(budgets, dtype=float)
    if shared_until is None:
        changed = np.ones(times.shape, dtype=bool)
        scaled = times * effect
    else:
        # Learned by T: the very run the baseline arm has, its measured time kept (not re-rounded).
        changed = times > shared_until
        scaled = np.where(changed, shared_until + (times - shared_until) * effect, times)
    if eval_every:
        # Rounded up: a run that learns between two evaluations is first seen learned at the next one. The
        # 1e-9-of-a-grid-step slack keeps float error (3000 * 1.1 = 3300.0000000000005) from adding a step.
        scaled = np.where(changed, np.ceil(scaled / eval_every - 1e-9) * eval_every, scaled)
    late = scaled > budgets
    # A censored run keeps its own time and stays censored: when it would have learned is unknown (conservative).
    out_times = np.where(events, np.where(late, budgets, scaled), times)
    out_events = events & ~late
    return out_times, out_events


def draw_arm(n_runs: int, n_seeds: int, sims: int, rng: np.random.Generator) -> np.ndarray:
    """How often each measured run is drawn in each of ``sims`` experiments of ``n_seeds`` draws with replacement.

    Returns:
        ``(sims, n_runs)`` int counts, each row summing to ``n_seeds``.
    """
    picks = rng.integers(0, n_runs, size=(sims, n_seeds))
    flat = (picks + n_runs * np.arange(sims)[:, None]).ravel()
    return np.bincount(flat, minlength=sims * n_runs).reshape(sims, n_runs)


@dataclass(frozen=True)
class _Pool:
    """One arm's measured runs on the grid of both arms' distinct times, so an experiment's log-rank terms are
    ``counts @ events_at`` and ``counts @ at_risk``."""

    times: np.ndarray  # (N,)
    events_at: np.ndarray  # (N, K): run i learned at grid time k
    at_risk: np.ndarray  # (N, K): run i not yet learned nor censored before grid time k


def _pools(grid: np.ndarray, *arms: tuple[np.ndarray, np.ndarray]) -> list[_Pool]:
    return [_Pool(t, ((t[:, None] == grid[None, :]) & e[:, None]).astype(float),
                  (t[:, None] >= grid[None, :]).astype(float)) for t, e in arms]


def _follow_up(counts: np.ndarray, pool: _Pool) -> tuple[np.ndarray, np.ndarray]:
    """Per experiment, a sample's latest time and the time up to which its Kaplan–Meier curve is known.

    The curve is known up to the latest time, and past it too where every run still at risk then learned (the
    curve reaches 0 and stays there): infinity. Without that, a method arm whose runs all learned by ``t`` and a
    baseline that had learned no more before ``t`` would tie on the area up to ``t``, however late the baseline
    learns.
    """
    drawn = counts > 0
    last = np.where(drawn, pool.times, -np.inf).max(axis=1)
    censored = ~pool.events_at.any(axis=1)  # every event time is on the grid
    censored_last = (drawn & (pool.times[None, :] == last[:, None]) & censored[None, :]).any(axis=1)
    return last, np.where(censored_last, last, np.inf)


def _km_area(deaths: np.ndarray, at_risk: np.ndarray, grid: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Per row, the area under the Kaplan–Meier curve (fraction not yet learned) from 0 to ``tau``: the restricted
    mean time not yet learned."""
    with np.errstate(divide="ignore", invalid="ignore"):
        hazard = np.where(at_risk > 0, deaths / at_risk, 0.0)
    surv = np.cumprod(1.0 - hazard, axis=1)  # the level just after each grid time
    level = np.concatenate([np.ones((surv.shape[0], 1)), surv], axis=1)  # on [0, t0), [t0, t1), ..., [t_last, inf)
    low = np.concatenate([[0.0], grid])
    high = np.concatenate([grid, [np.inf]])
    lengths = np.clip(np.minimum(high[None, :], tau[:, None]) - low[None, :], 0.0, None)
    return np.sum(level * lengths, axis=1)


def logrank_pvalues(counts_x: np.ndarray, counts_y: np.ndarray, x: tuple[np.ndarray, np.ndarray],
                    y: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``scipy.stats.logrank(x, y)`` (two-sided) for many experiments at once, each given as counts of pool runs.

    Args:
        counts_x: ``(sims, N)`` how often each run of pool ``x`` is in each experiment's first sample.
        counts_y: ``(sims, M)`` the same for pool ``y``.
        x: pool ``x`` as ``(times, events)``.
        y: pool ``y`` as ``(times, events)``.

    Returns:
        ``(p_value, x_faster, any_event)`` per experiment: the two-sided p-value (NaN where the variance is 0, e.g.
        no event), whether sample ``x``'s restricted mean time not yet learned is lower than ``y``'s (up to the
        shorter follow-up of the two), and whether either sample has an event.
    """
    from scipy.special import ndtr

    grid = np.unique(np.concatenate([x[0], y[0]]))
    px, py = _pools(grid, (np.asarray(x[0], float), np.asarray(x[1], bool)),
                    (np.asarray(y[0], float), np.asarray(y[1], bool)))
    cx, cy = counts_x.astype(float), counts_y.astype(float)
    dx, dy = cx @ px.events_at, cy @ py.events_at
    nx, ny = cx @ px.at_risk, cy @ py.at_risk
    d, n = dx + dy, nx + ny
    with np.errstate(divide="ignore", invalid="ignore"):
        # scipy's terms: expected events of x, and the hypergeometric variance (0 where one run is at risk)
        expected = np.where(n > 0, nx * d / n, 0.0).sum(axis=1)
        var = np.where(n > 1, nx * ny * d * (n - d) / (n**2 * (n - 1)), 0.0).sum(axis=1)
        z = np.where(var > 0, (dx.sum(axis=1) - expected) / np.sqrt(var), np.nan)
    p_value = 2 * ndtr(-np.abs(z))
    # Restricted to the shorter follow-up of the two samples, where both Kaplan–Meier curves are defined; where
    # both reach 0, the later of their last times (both are 0 past it, so that bound loses nothing).
    (x_last, x_known), (y_last, y_known) = _follow_up(cx, px), _follow_up(cy, py)
    tau = np.minimum(x_known, y_known)
    tau = np.where(np.isinf(tau), np.maximum(x_last, y_last), tau)
    area_x, area_y = _km_area(dx, nx, grid, tau), _km_area(dy, ny, grid, tau)
    x_faster = area_x < area_y - 1e-9 * np.maximum(tau, 1.0)
    return p_value, x_faster, d.sum(axis=1) > 0


def simulate_power(baseline: Baseline, n_seeds: int, effect: float, *, alpha: float, holm_m: int, sims: int,
                   rng: np.random.Generator, eval_every: float, shared_until: float | None = None,
                   progress: Callable[[int], Any] | None = None) -> PowerResult:
    """Power at ``n_seeds`` per arm and ``effect``: the fraction of ``sims`` simulated experiments that detect.

    Args:
        baseline: the measured runs.
        n_seeds: runs per arm.
        effect: the method arm's acceleration factor.
        alpha: the family-wise level.
        holm_m: the family's number of primary tests; each test is run at ``alpha / holm_m``.
        sims: simulated experiments.
        rng: the generator every draw comes from (baseline draws, then method draws).
        eval_every: the evaluation grid (0: no rounding).
        shared_until: the method run of a seed is its baseline run up to this step (see :func:`scale_times`); the
            two arms are then one draw of seeds. None: independent arms.
        progress: called with the number of simulations done after each block.

    Returns:
        The :class:`PowerResult`.
    """
    method = scale_times(baseline.times, baseline.events, baseline.budgets, effect, eval_every, shared_until)
    base = (baseline.times, baseline.events)
    counts_b = draw_arm(baseline.n_runs, n_seeds, sims, rng)
    # Shared trajectories: a seed's method run continues that seed's baseline run, so both arms hold the same draws.
    counts_m = counts_b if shared_until is not None else draw_arm(baseline.n_runs, n_seeds, sims, rng)
    detected = 0
    for start in range(0, sims, _BLOCK):
        block = slice(start, min(start + _BLOCK, sims))
        p_value, faster, any_event = logrank_pvalues(counts_m[block], counts_b[block], method, base)
        # NaN p-values (no event, or no variance) compare False: not detected.
        detected += int(np.sum((p_value < alpha / holm_m) & faster & any_event))
        if progress is not None:
            progress(block.stop - block.start)
    return PowerResult(n_seeds, effect, detected, sims)


def power_table(baseline: Baseline, seeds: Sequence[int], effects: Sequence[float], *, alpha: float = 0.05,
                holm_m: int = 1, sims: int = 2000, seed: int = 0, eval_every: float | None = None,
                shared_until: float | None = None, progress: bool = False) -> tuple[list[dict[str, Any]], float]:
    """The power table (:data:`POWER_COLUMNS`), one row per number of seeds and effect, in the given order.

    Args:
        baseline: the measured runs.
        seeds: runs per arm to try (each >= 2).
        effects: acceleration factors to try (each > 0).
        alpha: the family-wise level, in (0, 1).
        holm_m: primary tests in the family (>= 1).
        sims: simulated experiments per row (>= 1).
        seed: the seed of the one ``numpy.random.Generator(PCG64(seed))`` every draw comes from, so a table
            reproduces (given the same ``seeds`` and ``effects``, in the same order).
        eval_every: the evaluation grid; None: :func:`infer_eval_every`; 0: no rounding.
        shared_until: the step up to which a seed's method run is its baseline run (S2D against Only Sparse: its
            switch point); None: independent arms.
        progress: show a tqdm bar (on a terminal) while simulating.

    Returns:
        ``(rows, eval_every)``: the table and the grid used.

    Raises:
        ValueError: naming the argument out of range.
    """
    from tolman.validation import positive_int

    seeds = [positive_int("--seeds", int(n)) for n in seeds]
    if not seeds or min(seeds) < 2:
        raise ValueError(f"--seeds: need at least 2 seeds per arm, got {list(seeds)}")
    if not effects or not all(math.isfinite(e) and e > 0 for e in effects):
        raise ValueError(f"--effects: every effect must be a finite number > 0, got {list(effects)}")
    if not 0 < alpha < 1:
        raise ValueError(f"--alpha must be in (0, 1), got {alpha}")
    holm_m = positive_int("--holm-m", holm_m)
    sims = positive_int("--sims", sims)
    seed = positive_int("--seed", seed, allow_zero=True)
    if eval_every is None:
        eval_every = infer_eval_every(baseline.times, baseline.events)
    elif not math.isfinite(eval_every) or eval_every < 0:
        raise ValueError(f"--eval-every must be a non-negative number of steps (0: no rounding), got {eval_every}")
    if shared_until is not None and (not math.isfinite(shared_until) or shared_until < 0):
        raise ValueError(f"--shared-until must be a non-negative number of steps, got {shared_until}")
    rng = np.random.Generator(np.random.PCG64(seed))
    total = sims * len(seeds) * len(effects)
    bar = None
    if progress and total >= _PROGRESS_FROM:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, desc="power", unit="sim", disable=None, file=sys.stderr)  # None: terminals only
    rows: list[dict[str, Any]] = []
    try:
        for n in seeds:
            for effect in effects:
                result = simulate_power(baseline, n, effect, alpha=alpha, holm_m=holm_m, sims=sims, rng=rng,
                                        eval_every=eval_every, shared_until=shared_until,
                                        progress=bar.update if bar is not None else None)
                low, high = result.ci()
                rows.append({"schedule": baseline.schedule, "env": baseline.env, "n_seeds": n, "effect": effect,
                             "power": round(result.power, 6), "power_ci_low": round(low, 6),
                             "power_ci_high": round(high, 6), "sims": sims, "alpha": alpha, "holm_m": holm_m,
                             "alpha_per_test": float(f"{alpha / holm_m:.6g}"),
                             "eval_every": _num(eval_every), "baseline_runs": baseline.n_runs,
                             "baseline_events": baseline.n_events,
                             "shared_until": "" if shared_until is None else _num(shared_until)})
    finally:
        if bar is not None:
            bar.close()
    return rows, eval_every


def _num(value: float) -> int | float:
    return int(value) if float(value).is_integer() else float(value)


def smallest_effects(rows: Iterable[Mapping[str, Any]], target: float) -> dict[int, float | None]:
    """Per number of seeds, the smallest speed-up among the tried effects whose power is at least ``target``: the
    largest effect factor below 1 that reaches it (1 is no speed-up at all); None where none does."""
    out: dict[int, float | None] = {}
    for row in rows:
        n, effect = int(row["n_seeds"]), float(row["effect"])
        out.setdefault(n, None)
        if effect < 1 and float(row["power"]) >= target:
            best = out[n]
            out[n] = effect if best is None else max(best, effect)
    return out


# ---------------------------------------------------------------------------------------------------------------
# Output


def plot_power(rows: Sequence[Mapping[str, Any]], path: Path, target: float) -> Path:
    """A PNG of power against seeds per arm, one line per effect (its Clopper–Pearson interval as error bars), and
    a dashed line at ``target``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tolman.agents.rundir.files import save_figure

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    effects = list(dict.fromkeys(float(r["effect"]) for r in rows))
    for i, effect in enumerate(effects):
        mine = sorted((r for r in rows if float(r["effect"]) == effect), key=lambda r: int(r["n_seeds"]))
        n = [int(r["n_seeds"]) for r in mine]
        power = np.array([float(r["power"]) for r in mine])
        err = np.array([[power[j] - float(r["power_ci_low"]), float(r["power_ci_high"]) - power[j]]
                        for j, r in enumerate(mine)]).T
        ax.errorbar(n, power, yerr=err, marker="o", capsize=3, color=plt.get_cmap("tab10")(i % 10),
                    label=f"effect {effect:g}" + (" (no difference)" if effect == 1 else ""))
    ax.axhline(target, linestyle="--", color="0.4", label=f"power {target:g}")
    head = rows[0]
    ax.set_xlabel("seeds per schedule")
    ax.set_ylabel("power (two-sided log-rank)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"baseline {head['schedule']} on {head['env']} ({head['baseline_runs']} runs, "
                 f"{head['baseline_events']} learned); alpha {float(head['alpha_per_test']):g} per test, "
                 f"{head['sims']} sims", fontsize=8)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return save_figure(fig, Path(path), dpi=100)


def _summary(baseline: Baseline, rows: Sequence[Mapping[str, Any]], eval_every: float, inferred: bool,
             args: argparse.Namespace) -> str:
    grid = (f"{_num(eval_every)} steps" if eval_every else "none (times not rounded)")
    if inferred:
        grid += (" (inferred: the greatest common divisor of the baseline's event times; set it with --eval-every)"
                 if eval_every else " (no whole-number event times to infer it from; set it with --eval-every)")
    lines = [f"baseline: {baseline.schedule} on {baseline.env}, {baseline.n_runs} runs, {baseline.n_events} learned"
             f" ({baseline.n_runs - baseline.n_events} censored)"]
    for column, values in baseline.pooled.items():
        lines.append(f"  pools {len(values)} {column} values: {', '.join(values)}")
    if args.shared_until is not None:
        lines.append(f"shared trajectories: a seed's method run is its baseline run up to {_num(args.shared_until)} "
                     "steps (one draw of seeds for both arms; only later times are scaled)")
    lines += [f"evaluation grid: {grid}",
              f"two-sided log-rank, alpha {args.alpha:g} / holm-m {args.holm_m} = {args.alpha / args.holm_m:.4g} "
              f"per test; {args.sims} simulations per cell, seed {args.seed}",
              "power [95% Clopper-Pearson] by seeds per schedule (rows) and effect (columns; 0.5 = learns in half "
              "the steps):"]
    effects = list(dict.fromkeys(float(r["effect"]) for r in rows))
    width = 24
    lines.append("n_seeds".ljust(8) + "".join(f"effect {e:g}".ljust(width) for e in effects))
    by = {(int(r["n_seeds"]), float(r["effect"])): r for r in rows}
    for n in dict.fromkeys(int(r["n_seeds"]) for r in rows):
        cells = [by[(n, e)] for e in effects]
        lines.append(str(n).ljust(8) + "".join(
            f"{float(c['power']):.3f} [{float(c['power_ci_low']):.3f}, {float(c['power_ci_high']):.3f}]".ljust(width)
            for c in cells))
    lines.append(f"smallest speed-up with power >= {args.power:g} (largest effect < 1 among the given):")
    for n, effect in smallest_effects(rows, args.power).items():
        lines.append(f"  {n} seeds: " + (f"effect {effect:g}" if effect is not None else "none of the given effects"))
    return "\n".join(line.rstrip() for line in lines)


def run_power(args: argparse.Namespace) -> int:
    """``tolman power``: every argument and path checked before the simulation; the CSV (and plot) written
    atomically at the end."""
    from tolman.agents.rundir.files import atomic_write_csv
    from tolman.validation import output_file

    out = output_file("-o", args.output, create_parents=True)
    if args.plot is not None:
        output_file("--plot", args.plot, create_parents=True)
        if Path(args.plot).resolve() == out.resolve():
            raise ValueError("--plot: the same path as -o")
    seeds = parse_seeds(args.seeds)
    effects = parse_effects(args.effects)
    if not 0 < args.alpha < 1:
        raise ValueError(f"--alpha must be in (0, 1), got {args.alpha:g}")
    if not 0 < args.power < 1:
        raise ValueError(f"--power must be in (0, 1), got {args.power:g}")
    if args.holm_m < 1:
        raise ValueError(f"--holm-m must be at least 1 (the number of primary tests), got {args.holm_m}")
    if args.sims < 1:
        raise ValueError(f"--sims must be at least 1, got {args.sims}")
    if args.seed < 0:
        raise ValueError(f"--seed must be a non-negative int, got {args.seed}")
    if args.eval_every is not None and args.eval_every < 0:
        raise ValueError(f"--eval-every must be a non-negative number of steps (0: no rounding), got "
                         f"{args.eval_every}")
    if args.shared_until is not None and not (math.isfinite(args.shared_until) and args.shared_until >= 0):
        raise ValueError(f"--shared-until must be a non-negative number of steps, got {args.shared_until:g}")
    baseline = load_baseline(args.survival_csv, args.schedule, args.env)
    if args.eval_every:
        # A measured time off the given grid is rounded up too, so effect 1 would already look slower.
        off = sorted({int(t) for t in baseline.times[baseline.events] if t % args.eval_every})
        if off:
            print(f"tolman: warning: --eval-every {_num(args.eval_every)}: baseline event times "
                  f"{', '.join(map(str, off[:5]))}{', ...' if len(off) > 5 else ''} are not on that grid; the method "
                  "arm's rounded times are later than an exact scaling would give", file=sys.stderr)
    rows, eval_every = power_table(baseline, seeds, effects, alpha=args.alpha, holm_m=args.holm_m, sims=args.sims,
                                   seed=args.seed, eval_every=args.eval_every, shared_until=args.shared_until,
                                   progress=not args.no_progress)
    print(_summary(baseline, rows, eval_every, args.eval_every is None, args))
    atomic_write_csv(out, rows, POWER_COLUMNS)
    written = [out]
    if args.plot is not None:
        written.append(plot_power(rows, args.plot, args.power))
    print("wrote " + ", ".join(map(str, written)))
    return 0


def add_power_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``power`` to the ``tolman`` subcommands."""
    parser = subparsers.add_parser(
        "power", help="seeds needed to detect a time-to-learn speed-up (log-rank power, by simulation)",
        description="Power of a two-sided log-rank test of time-to-learn, simulated from measured runs (the CSV of "
                    "`tolman leaderboard --survival-csv`): per number of seeds per schedule and speed-up, the "
                    "fraction of simulated experiments that find the method significantly faster. The baseline arm "
                    "is drawn from the measured runs with replacement, the method arm from the same runs with their "
                    "event times scaled by the effect (rounded up to the evaluation grid, censored at the budget; "
                    "censored runs stay censored). See docs/statistics.md, 'Power: how many seeds'.",
    )
    parser.add_argument("survival_csv", type=Path, metavar="SURVIVAL_CSV",
                        help="time-to-learn per run, as `tolman leaderboard --survival-csv PATH` writes it")
    parser.add_argument("-o", "--output", type=Path, required=True, help="the power table (CSV)")
    parser.add_argument("--plot", type=Path, metavar="PNG", help="also draw power against seeds, a line per effect")
    parser.add_argument("--schedule", help="the baseline's schedule (needed when the CSV holds several)")
    parser.add_argument("--env", help="the baseline's env id (needed when the CSV holds several)")
    parser.add_argument("--seeds", default="5,10,15,20", metavar="N,...",
                        help="seeds per schedule to try, each at least 2 (default: 5,10,15,20)")
    parser.add_argument("--effects", default="1,0.75,0.5,0.33", metavar="E,...",
                        help="acceleration factors of the method's time-to-learn: 0.5 learns in half the steps, 1 is "
                             "no difference (default: 1,0.75,0.5,0.33)")
    parser.add_argument("--alpha", type=float, default=0.05, help="family-wise significance level (default: 0.05)")
    parser.add_argument("--holm-m", type=int, default=1, metavar="M",
                        help="primary tests in the family: each is run at alpha / M, Holm's first (Bonferroni) step "
                             "(default: 1)")
    parser.add_argument("--power", type=float, default=0.8,
                        help="the power to reach, for the smallest-effect summary and the plot (default: 0.8)")
    parser.add_argument("--sims", type=int, default=2000, help="simulated experiments per cell (default: 2000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulation's random generator (default: 0)")
    parser.add_argument("--eval-every", type=float, metavar="STEPS",
                        help="evaluation grid the scaled times are rounded up to; 0: no rounding (default: the "
                             "greatest common divisor of the baseline's event times)")
    parser.add_argument("--shared-until", type=float, metavar="STEPS",
                        help="the method shares each seed's baseline trajectory up to this step (S2D against Only "
                             "Sparse: its switch point C): both arms are one draw of seeds, times up to it are the "
                             "baseline's and only later ones are scaled (default: independent arms)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run_power)
    return parser
