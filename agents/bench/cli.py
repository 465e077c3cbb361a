"""``tolman bench train|vec-env|eval|sweep|leaderboard``: argument parsing and printing only, so that ``tolman --help``
never imports torch. The measurements are :mod:`tolman.agents.bench.train`, :mod:`tolman.agents.bench.vec_env`,
:mod:`tolman.agents.bench.evaluation` and :mod:`tolman.agents.bench.sweep`.

``tolman bench train``: end-to-end training steps/s of each recipe, and its learner-only ceiling.

For each recipe, alternating (A B A B ...) so slow drifts of a shared machine hit all recipes alike:

* **end to end**: RecurrentPPO on the real env in SubprocVecEnv workers, exactly as ``tolman train`` runs it;
* **ceiling**: the same learner on :class:`ZeroCostEnv`, an in-process env with the real env's spaces and
  episode length whose ``step`` costs nothing, so the figure is the learner alone (rollout forward passes
  plus updates).

``end_to_end / ceiling`` near 1 means the env is not the bottleneck. The first rollout and update of each
measurement are a warm-up and are not timed. Each row also gives the torch threads it ran with (rollout/update),
its minibatches and its mean time per update (``train()``, end to end).

``--variants`` adds rows of the *first* recipe with one thing changed (``threads:1`` / ``threads:all``: one
thread or all cores in every update, against the recipe's ``auto``; ``chunks:32:4`` / ``envs:4``: shuffled
whole-sequence minibatches; ``rollout``: sb3-contrib's whole-rollout batch; ``vec:subproc`` / ``vec:dummy`` /
``workers:N`` / ``local:off``: another training vector env; ``rnd``: the ``rnd`` schedule's exploration bonus;
joined with ``+``; see :mod:`tolman.agents.bench.train`). The speed-up column is always against the last row: the
last recipe as written.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict
from pathlib import Path
from typing import Any

from tolman.agents.rundir.files import atomic_write_csv
from tolman.bench import CSV_HELP, default_csv
from tolman.schedules import parse_steps
from tolman.validation import positive_int

__all__ = ["add_bench_eval_parser", "add_bench_leaderboard_parser", "add_bench_sweep_parser", "add_bench_train_parser",
           "add_bench_vec_env_parser"]


def _run_train_bench(args: argparse.Namespace) -> int:
    # Imported here: torch and SB3 take seconds to import, and every ``tolman`` command builds this parser.
    from tolman.agents.bench.train import TrainSpeed, apply_variant, measure_train_speed, summarise
    from tolman.agents.train.envs import check_env_id, cpu_count
    from tolman.agents.train.recipes import load_recipe

    check_env_id(args.env)
    recipes = [r.strip() for r in args.recipes.split(",") if r.strip()]
    if not recipes:
        raise ValueError("--recipes needs at least one recipe")
    for name in recipes:
        load_recipe(name, args.env)  # fail on a bad name before minutes of measuring
    steps = positive_int("--steps", parse_steps(args.steps))
    n_envs = None if args.n_envs is None else positive_int("--n-envs", args.n_envs)
    rounds = positive_int("--rounds", args.rounds)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    for variant in variants:  # a bad variant, or a minibatch that does not fit the rollout, fails now too
        changed = apply_variant(load_recipe(recipes[0], args.env), variant)
        changed.learner_kwargs(n_envs or changed.n_envs or cpu_count())
    runs = [(recipes[0], ""), *[(recipes[0], v) for v in variants], *[(name, "") for name in recipes[1:]]]
    rows: list[TrainSpeed] = []
    for round_index in range(rounds):
        for name, variant in runs:
            for zero_cost in (False, True):
                row = measure_train_speed(args.env, name, steps, n_envs=n_envs, zero_cost=zero_cost,
                                          round_index=round_index, variant=variant)
                print(f"  round {round_index} {row.label:>8} {row.kind:>10}: {row.steps_per_s:8.1f} steps/s, "
                      f"{row.update_s:.3f} s/update ({row.n_envs} envs, {row.obs}, threads {row.rollout_threads}/"
                      f"{row.update_threads}{' auto ' + row.update_threads_auto if row.update_threads_auto else ''}, "
                      f"{row.minibatch})", flush=True)
                rows.append(row)
    atomic_write_csv(args.csv, [asdict(r) for r in rows])
    summary = summarise(rows)
    ratio_key = next(k for k in summary[0] if k.startswith("vs_"))
    print(f"\n{args.env}, {steps} timed steps per measurement, {rounds} round(s)")
    width = max(10, *(len(row["recipe"]) for row in summary))
    print(f"{'recipe':>{width}} {'end-to-end':>11} {'ceiling':>9} {'of ceiling':>11} {ratio_key:>10} "
          f"{'s/update':>9} {'threads':>10}  minibatch")
    for row in summary:
        print(f"{row['recipe']:>{width}} {row['end_to_end']:>11.1f} {row['ceiling']:>9.1f} {row['of_ceiling']:>11.2f} "
              f"{row[ratio_key]:>10.2f} {row['update_s']:>9.3f} {row['threads']:>10}  {row['minibatch']}")
    print(f"wrote {args.csv}")
    return 0


def add_bench_train_parser(bench_subparsers: Any) -> argparse.ArgumentParser:
    """Add ``train`` to the ``tolman bench`` subcommands."""
    parser = bench_subparsers.add_parser(
        "train", help="training steps/s per recipe, end to end and on a zero-cost env (learner ceiling)"
    )
    parser.add_argument("--env", default="Tolman/CrossMaze-v0", help="env id (default: Tolman/CrossMaze-v0)")
    parser.add_argument("--steps", default="4096", help="timed env steps per measurement (default 4096)")
    parser.add_argument("--recipes", default="default,paper", help="comma-separated recipes (default: default,paper)")
    parser.add_argument("--n-envs", type=int, default=None, help="envs for every recipe (default: each recipe's own)")
    parser.add_argument("--rounds", type=int, default=1, help="alternation rounds (default 1)")
    parser.add_argument("--variants", default="",
                        help="comma-separated variants of the first recipe, each its own row: threads:N|all|auto, "
                             "chunks:LENGTH:COUNT, envs:COUNT, rollout, vec:KIND, workers:N, local:on|off, rnd, joined "
                             "with + "
                             "(default: none)")
    parser.add_argument("--csv", type=Path, default=default_csv("train"), help=CSV_HELP)
    parser.set_defaults(func=_run_train_bench)
    return parser


def _run_vec_env_bench(args: argparse.Namespace) -> int:
    from tolman.agents.bench.vec_env import VEC_ENV_SETUPS, measure_forward, measure_vec_env
    from tolman.agents.train.envs import check_env_id, cpu_count
    from tolman.agents.train.recipes import load_recipe
    from tolman.bench import _print_table

    check_env_id(args.env)
    recipe = load_recipe(args.recipe, args.env)
    n_envs = positive_int("--n-envs", args.n_envs) if args.n_envs is not None else int(recipe.n_envs or cpu_count())
    steps = positive_int("--steps", parse_steps(args.steps))
    rounds = positive_int("--rounds", args.rounds)
    workers = cpu_count()
    rows: list[Any] = []
    for round_index in range(rounds):
        base = None
        for label, kind, in_process in VEC_ENV_SETUPS:
            row = measure_vec_env(args.env, args.recipe, label, kind, in_process, n_envs=n_envs, workers=workers,
                                  steps=steps, round_index=round_index)
            base = row.ms_per_step if kind == "dummy" else base
            row.vs_dummy = round(base / row.ms_per_step, 3) if base else None
            print(f"  round {round_index} {label:>16}: {row.ms_per_step:.3f} ms per step of {n_envs} envs", flush=True)
            rows.append(row)
    # Alternating, median of 3: the two sizes see the same drifts of the machine.
    sizes = (n_envs, max(1, n_envs // 2))
    runs = [measure_forward(args.env, args.recipe, n, repeats=300) for _ in range(3) for n in sizes]
    forwards = [sorted((r for r in runs if r.n_envs == n), key=lambda r: r.ms_per_forward)[1] for n in sizes]
    atomic_write_csv(args.csv, [asdict(r) for r in rows])
    _print_table(rows)
    print(f"\npolicy forward of {args.recipe} (1 thread): "
          + ", ".join(f"{f.ms_per_forward:.3f} ms for {f.n_envs} envs" for f in forwards)
          + f"; half the envs cost {forwards[1].ms_per_forward / forwards[0].ms_per_forward:.2f} of all"
          " (double-buffered sampling pays only when this is near 0.5)")
    print(f"wrote {args.csv}")
    return 0


def add_bench_vec_env_parser(subparsers: Any) -> None:
    """``tolman bench vec-env``: one step of all training envs per vector env, and the forward for all vs half."""
    parser = subparsers.add_parser("vec-env", help="ms per step of the training envs per vector env (dummy, subproc, "
                                                   "shared), and the policy forward for all envs vs half of them")
    parser.add_argument("--env", default="Tolman/CrossMaze-v0", help="env id (default: Tolman/CrossMaze-v0)")
    parser.add_argument("--recipe", default="default", help="recipe whose env kwargs and policy are used")
    parser.add_argument("--n-envs", type=int, default=None, help="envs (default: the recipe's)")
    parser.add_argument("--steps", default="600", help="timed steps of all envs per measurement (default 600)")
    parser.add_argument("--rounds", type=int, default=2, help="alternation rounds (default 2)")
    parser.add_argument("--csv", type=Path, default=default_csv("vec_env"), help=CSV_HELP)
    parser.set_defaults(func=_run_vec_env_bench)


def _run_eval_bench(args: argparse.Namespace) -> int:
    from statistics import median

    from tolman.agents.bench.evaluation import measure_evaluations
    from tolman.agents.train.envs import check_env_id
    from tolman.agents.train.recipes import load_recipe
    from tolman.bench import _report

    check_env_id(args.env)
    load_recipe(args.recipe, args.env)  # fail on a bad name before the envs are built
    limit = positive_int("--episode-limit", args.episode_limit)
    episodes = positive_int("--episodes", args.episodes) if args.episodes is not None else None
    rounds = positive_int("--rounds", args.rounds)
    rows = measure_evaluations(args.env, args.recipe, setups=list(args.setups), episode_limit=limit,
                               episodes=episodes, rounds=rounds, model_path=args.model)
    _report(rows, args.csv)
    ms = {s: median(r.ms_per_eval for r in rows if r.setup == s) for s in args.setups}
    base = args.setups[0]
    what = f"an untrained {args.recipe} model" if args.model is None else f"{args.model}"
    print(f"\n{args.env}, one evaluation of {what}, episodes cut at {limit} steps "
          f"(median of {rounds} round(s)): " + "; ".join(
              f"{s} {ms[s]:.0f} ms ({ms[base] / ms[s]:.2f}x {base})" for s in args.setups))
    return 0


def add_bench_eval_parser(subparsers: Any) -> None:
    """``tolman bench eval``: one held-out evaluation under the old protocol and the new."""
    parser = subparsers.add_parser("eval", help="ms and env steps of one held-out evaluation of an untrained model: "
                                                "4 lanes all stepped (before) vs 12 lanes, finished ones skipped")
    parser.add_argument("--env", default="Tolman/CrossMaze-v0",
                        help="training env id (default: Tolman/CrossMaze-v0, held_out_goal=2)")
    parser.add_argument("--recipe", default="default", help="recipe whose frame, policy and eval settings are used")
    parser.add_argument("--episode-limit", type=int, default=1000,
                        help="evaluation episode limit (default 1000; the trainer's is 5000): an untrained agent's "
                             "episodes run to it")
    parser.add_argument("--episodes", type=int, default=None, help="episodes per evaluation (default: the recipe's)")
    # No choices= here: the names live in tolman.agents.bench.evaluation, which imports torch; it checks them.
    parser.add_argument("--setups", nargs="+", default=["v1-all", "v2"],
                        help="what to time, the first the baseline: v1-all, v1-skip (4 lanes, finished ones "
                             "skipped), v2, v2-full (12 lanes, finished ones forwarded still) (default: v1-all v2)")
    parser.add_argument("--rounds", type=int, default=2, help="alternation rounds (default 2)")
    parser.add_argument("--model", type=Path, default=None,
                        help="a checkpoint (RUN_DIR/checkpoints/step_N.zip of a run of --recipe) instead of an "
                             "untrained model: a learning agent's episodes differ in length")
    parser.add_argument("--csv", type=Path, default=default_csv("eval"), help=CSV_HELP)
    parser.set_defaults(func=_run_eval_bench)


def _run_sweep_bench(args: argparse.Namespace) -> int:
    from tolman.agents.bench.sweep import SweepSpeed, measure_sweep
    from tolman.bench import _report, parse_size

    steps = positive_int("--steps", parse_steps(args.steps))
    trials = positive_int("--trials", args.trials)
    width, height = parse_size(args.obs)
    rows: list[SweepSpeed] = []
    for executor in args.executors:
        base = None
        for workers in args.workers:
            positive_int("--workers", workers)
            print(f"bench sweep: {executor}, {workers} worker(s), {trials} trials x {steps} steps ...", flush=True)
            row = measure_sweep(executor, workers, env_id=args.env, env_kwargs={"obs_width": width,
                                "obs_height": height}, trials=trials, steps=steps, recipe=args.recipe)
            base = row.env_steps_per_s if workers == 1 else base
            row.vs_workers_1 = round(row.env_steps_per_s / base, 3) if base else None
            rows.append(row)
    return _report(rows, args.csv)


def add_bench_sweep_parser(subparsers: Any) -> None:
    """``tolman bench sweep``: executor throughput and overhead."""
    parser = subparsers.add_parser("sweep", help="env steps/s of the same small trials per executor and --workers, "
                                                 "and the executor's overhead per trial")
    parser.add_argument("--env", default="Tolman/RoomSeen-v0", help="env of the trials (default: RoomSeen)")
    parser.add_argument("--obs", default="24x24", help="observation size WxH (default 24x24)")
    parser.add_argument("--trials", type=int, default=4, help="trials per sweep (default 4)")
    parser.add_argument("--steps", default="2048", help="steps per trial (default 2048: two default-recipe rollouts)")
    parser.add_argument("--recipe", default="default")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="worker counts (default: 1 2)")
    parser.add_argument("--executors", nargs="+", choices=("local", "ray"), default=["local", "ray"])
    parser.add_argument("--csv", type=Path, default=default_csv("sweep"), help=CSV_HELP)
    parser.set_defaults(func=_run_sweep_bench)


def _run_leaderboard_bench(args: argparse.Namespace) -> int:
    from tolman.agents.bench.sweep import measure_leaderboard
    from tolman.bench import _report

    rows = measure_leaderboard(positive_int("--runs", args.runs), plots=not args.no_plots, stats=args.stats,
                               evals=positive_int("--evals", args.evals))
    return _report(rows, args.csv)


def add_bench_leaderboard_parser(subparsers: Any) -> None:
    """``tolman bench leaderboard``: seconds for ``tolman leaderboard`` over synthetic RUN_DIRs."""
    parser = subparsers.add_parser("leaderboard", help="time tolman leaderboard over synthetic RUN_DIRs")
    parser.add_argument("--runs", type=int, default=500, help="synthetic RUN_DIRs (default 500)")
    parser.add_argument("--no-plots", action="store_true", help="leave out the plots")
    parser.add_argument("--stats", action="store_true",
                        help="also the paired, time-to-learn and Kaplan-Meier outputs (the decisive grid's report)")
    parser.add_argument("--evals", type=int, default=11, help="evaluations per synthetic run (default 11; the "
                                                              "decisive preset's runs have 26)")
    parser.add_argument("--csv", type=Path, default=default_csv("leaderboard"), help=CSV_HELP)
    parser.set_defaults(func=_run_leaderboard_bench)
