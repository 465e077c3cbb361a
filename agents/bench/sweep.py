"""What the sweep machinery costs: the measurements of ``tolman bench sweep`` and ``tolman bench leaderboard``
(parsed in :mod:`tolman.agents.bench.cli`).

* ``sweep`` runs the same small trials with each executor at each ``--workers`` count and reports the total env
  steps/s of each (trial steps over the sweep's wall time), so a setting that loses throughput to
  oversubscription shows, and the executor's overhead per trial: its wall time for the trial minus the time the
  trial spent inside ``train()`` (process start, imports, claims, result collection).
* ``leaderboard`` writes synthetic RUN_DIRs (manifests and eval.csv files shaped like the trainer's) and times
  ``tolman leaderboard`` over them, phase by phase.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["LeaderboardSpeed", "SweepSpeed", "measure_leaderboard", "measure_sweep", "synthetic_runs"]


@dataclass
class SweepSpeed:
    executor: str
    workers: int
    cpus_per_trial: int
    trials: int
    steps_per_trial: int
    startup_s: float
    wall_s: float
    env_steps_per_s: float
    in_train_steps_per_s: float
    overhead_per_trial_s: float
    vs_workers_1: float | None


def measure_sweep(executor: str, workers: int, *, env_id: str, env_kwargs: dict[str, Any], trials: int, steps: int,
                  cpus_per_trial: int = 1, recipe: str = "default") -> SweepSpeed:
    """One sweep of ``trials`` fresh trials (seeds 0..trials-1, schedule sparse) into a temporary folder."""
    from tolman.agents.sweep.executors import make_executor
    from tolman.agents.sweep.grid import Group, expand, validate
    from tolman.agents.sweep.runner import run_sweep

    grid = [Group(((env_id, {}),), ("sparse",), tuple(range(trials)), steps, recipe, dict(env_kwargs),
                  {"eval_every": 0, "eval_episodes": 4})]
    todo = expand(grid)
    resolved = validate(todo)
    with tempfile.TemporaryDirectory(prefix="tolman-bench-sweep-") as folder:
        out = Path(folder)
        t0 = time.perf_counter()
        runner = make_executor(executor, out, cpus_per_trial, workers)
        startup = time.perf_counter() - t0
        try:
            t1 = time.perf_counter()
            report = run_sweep(todo, out, runner, progress=False, echo=lambda line: None, schedules=resolved)
            wall = time.perf_counter() - t1
        finally:
            runner.close()
    if not report.ok:
        failed = [o.error for o in report.outcomes if o.status != "complete"]
        raise RuntimeError(f"bench sweep: trials failed: {failed}")
    records = [o.record for o in report.outcomes]
    total = sum(int(r["num_timesteps"]) for r in records)
    overhead = [o.wall_s - float(o.record["train_s"]) for o in report.outcomes]
    in_train = [float(r["steps_per_s"]) for r in records if r.get("steps_per_s")]
    return SweepSpeed(executor, workers, cpus_per_trial, trials, steps, round(startup, 2), round(wall, 2),
                      round(total / wall, 1), round(float(np.mean(in_train)), 1) if in_train else 0.0,
                      round(float(np.mean(overhead)), 2), None)


# ------------------------------------------------------------------------------------------------ leaderboard


def synthetic_runs(root: Path, n_runs: int, *, evals: int = 11, seed: int = 0) -> list[Path]:
    """``n_runs`` complete RUN_DIRs: cross-maze variants x the built-in schedules x seeds, each with a manifest and
    an eval.csv of ``evals`` evaluations of 6 goal groups, as the trainer writes them."""
    from tolman.agents.train.transition_points import schedule_for_env
    from tolman.schedules import BUILTIN_SCHEDULES

    rng = np.random.default_rng(seed)
    header = ["step", "split", "goal", "success_rate", "episode_length", "return", "n_episodes", "success_tight",
              "episode_length_median", "n_finished", "n_unfinished", "max_episode_steps", "episode_limit",
              "tight_limit"]
    steps = 100_000
    paths = []
    for i in range(n_runs):
        schedule = BUILTIN_SCHEDULES[i % len(BUILTIN_SCHEDULES)]
        variant = i // len(BUILTIN_SCHEDULES) // 5  # five seeds per cell
        seed_i = i // len(BUILTIN_SCHEDULES) % 5
        run = root / f"CrossMaze__v{variant}__{schedule}__s{seed_i}"
        run.mkdir(parents=True)
        manifest = {"run_name": run.name, "status": "complete", "seed": seed_i, "steps": steps, "num_timesteps": steps,
                    "config": {"env_id": "Tolman/CrossMaze-v0", "schedule": schedule, "seed": seed_i, "steps": steps,
                               "recipe": "default"},
                    "env": {"id": "Tolman/CrossMaze-v0", "kwargs": {"variant": variant}, "max_episode_steps": 20000},
                    "recipe": {"env_kwargs": {}, "hyperparams": {"gamma": 0.99}},
                    "schedule": schedule_for_env(schedule, "Tolman/CrossMaze-v0", steps).to_dict(),
                    "stage_switches": [], "git": {"sha": None, "dirty": False}, "versions": {"tolman": "bench"}}
        (run / "manifest.json").write_text(json.dumps(manifest))
        with (run / "eval.csv").open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(header)
            level = rng.random()
            for k in range(evals):
                step = k * steps // (evals - 1)
                for goal in ("0", "1", "2", "train", "held_out", "all"):
                    s = round(float(np.clip(level * k / (evals - 1) + rng.normal(0, 0.05), 0, 1)), 4)
                    w.writerow([step, "eval", goal, s, round(5000 * (1 - s), 1), s - 0.5, 12, s / 2, 4000, 12, 0,
                                20000, 5000, 500])
        paths.append(run)
    return paths


@dataclass
class LeaderboardSpeed:
    runs: int
    phase: str
    seconds: float


def measure_leaderboard(n_runs: int, plots: bool = True, stats: bool = False,
                        evals: int = 11) -> list[LeaderboardSpeed]:
    """Seconds per phase of ``tolman leaderboard`` over ``n_runs`` synthetic RUN_DIRs of ``evals`` evaluations each
    (and the whole command). ``stats``: the whole command also writes issue 26's tables (``--paired-csv``,
    ``--survival-csv`` with its log-rank table, ``--km-plot``, with a primary contrast), as the decisive grid's
    report does."""
    from tolman.agents.leaderboard.report import markdown, plot_curves, plot_profiles
    from tolman.agents.leaderboard.tables import RUN_COLUMNS, build_board, collect
    from tolman.agents.rundir.files import atomic_write_csv
    from tolman.cli import main as cli_main

    rows = []
    with tempfile.TemporaryDirectory(prefix="tolman-bench-lb-") as folder:
        root = Path(folder)
        synthetic_runs(root / "runs", n_runs, evals=evals)
        out = root / "out"
        t0 = time.perf_counter()
        argv = ["leaderboard", str(root / "runs"), "-o", str(out / "leaderboard.csv"), "--md", str(out / "lb.md")]
        if stats:
            argv += ["--paired-csv", str(out / "paired.csv"), "--survival-csv", str(out / "ttl.csv"),
                     "--km-plot", str(out / "km.png"), "--primary", "s2d-c2:dense,s2d-c2:sparse"]
        with contextlib.redirect_stdout(io.StringIO()):  # the tables of 500 synthetic runs are not the result here
            code = cli_main([*argv, "--plots", str(out / "plots")] if plots else argv)
        whole = time.perf_counter() - t0
        if code != 0:
            raise RuntimeError("bench leaderboard: tolman leaderboard failed")
        t = time.perf_counter()
        run_rows, curve_rows = collect([root / "runs"])
        atomic_write_csv(out / "runs2.csv", run_rows, RUN_COLUMNS)
        rows.append(LeaderboardSpeed(n_runs, "read RUN_DIRs, write runs.csv", round(time.perf_counter() - t, 2)))
        t = time.perf_counter()
        board = build_board(run_rows)
        rows.append(LeaderboardSpeed(n_runs, f"aggregates ({len(board.rows)} rows, {len(board.poi)} PoI pairs)",
                                     round(time.perf_counter() - t, 2)))
        t = time.perf_counter()
        markdown(board.rows, board.poi)
        rows.append(LeaderboardSpeed(n_runs, "markdown", round(time.perf_counter() - t, 2)))
        if plots:
            t = time.perf_counter()
            n = len(plot_profiles(run_rows, out / "plots2")) + len(plot_curves(curve_rows, out / "plots2"))
            rows.append(LeaderboardSpeed(n_runs, f"plots ({n} PNGs)", round(time.perf_counter() - t, 2)))
        flags = [f for f, on in (("--plots", plots), ("the paired and time-to-learn tables", stats)) if on]
        rows.append(LeaderboardSpeed(n_runs, "whole command" + (" with " + " and ".join(flags) if flags else ""),
                                     round(whole, 2)))
    return rows
