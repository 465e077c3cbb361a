"""``tolman probe <name> RUN_DIR [RUN_DIR …]``: argument parsing and the per-run loop; the work is in the probe
modules. Each probe writes into ``RUN_DIR/probes/``; given several RUN_DIRs it also writes comparison plots into
``--out``. ``tolman probe all`` runs every probe with its defaults.

The one-table probes (``rnn-distance``, ``actions``, ``map-decoding``, ``sharpness``) run each RUN_DIR through
their module's ``probe()``, the function ``tolman sweep`` calls too (``agents/sweep/probes.py``).

An external RUN_DIR (``tolman evaluate``) gets the behaviour probes (``record``, ``actions``, ``heatmap``) through
its policy; the :data:`HIDDEN_STATE_PROBES` refuse it (exit 2, one line, nothing written) unless it evaluated
recurrent SB3 models, and ``tolman probe all`` skips them for it.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tolman.probes.defaults import RHO, TERMS

if TYPE_CHECKING:
    from tolman.probes.loader import ProbeRun
    from tolman.probes.ppo_loss import BatchSettings
    from tolman.probes.trajectory import Trajectory

__all__ = ["ALL", "HIDDEN_STATE_PROBES", "add_probe_parser"]

#: What ``tolman probe all`` runs, in order (``rnn-distance`` records the trajectory when there is none).
ALL = ("rnn-distance", "actions", "heatmap", "map-decoding", "landscape", "sharpness")
#: The probes that need a recurrent model's hidden states or PPO loss (not a policy an external run evaluated).
HIDDEN_STATE_PROBES = ("rnn-distance", "map-decoding", "landscape", "sharpness")


# ------------------------------------------------------------------------------------------------ helpers
def _runs(args: argparse.Namespace) -> list[ProbeRun]:
    import torch

    from tolman.probes.loader import load_run, warn
    from tolman.validation import output_dir, positive_int

    positive_int("--torch-threads", args.torch_threads)
    positive_int("--seed", getattr(args, "seed", 0), allow_zero=True)
    for flag in ("episodes", "max_episodes", "bins_per_cell", "resolution", "batch_envs", "batch_steps",
                 "episodes_per_goal", "episode_limit"):
        if getattr(args, flag, None) is not None:
            positive_int("--" + flag.replace("_", "-"), getattr(args, flag))
    if getattr(args, "folds", None) is not None and (isinstance(args.folds, bool) or args.folds < 2):
        raise ValueError(f"--folds must be >= 2, got {args.folds}")
    if len(args.run_dirs) > 1 or getattr(args, "pair", None):  # --out is written: check it before any probe runs
        output_dir("--out", args.out)
    # One intra-op thread: on a small shared CPU more threads spin against each other (measured: see
    # TrainConfig.torch_threads).
    torch.set_num_threads(args.torch_threads)
    runs = [load_run(d) for d in args.run_dirs]
    for run in runs:
        if run.manifest.get("status") == "running":
            warn(f"{run.run_dir} is still training (manifest status 'running'): probing the checkpoints it has now")
    return runs


def _hidden_states(runs: Sequence[ProbeRun], probe: str) -> None:
    """:raises ValueError: a run cannot give ``probe`` hidden states or a loss (checked before anything is written)."""
    for run in runs:
        run.require_hidden_states(probe)


def _progress(args: argparse.Namespace) -> bool:
    return not args.no_progress


def _print(title: str, rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> None:
    print(title)
    cells = [[str(r.get(c, "")) for c in columns] for r in rows]
    widths = [max(len(c), *(len(row[i]) for row in cells)) if cells else len(c) for i, c in enumerate(columns)]
    print("  " + "  ".join(c.rjust(w) for c, w in zip(columns, widths, strict=True)))
    for row in cells:
        print("  " + "  ".join(v.rjust(w) for v, w in zip(row, widths, strict=True)))


def _compare(args: argparse.Namespace, runs: Sequence[ProbeRun]) -> Path | None:
    """``--out`` when there are several runs to compare, created; else None."""
    if len(runs) < 2:
        return None
    args.out.mkdir(parents=True, exist_ok=True)
    return args.out


def _trajectories(args: argparse.Namespace, runs: Sequence[ProbeRun]) -> Trajectory:
    """``--trajectory``, else the first run's (recorded if absent), shared by every run for a fair comparison."""
    from tolman.probes.record import trajectory_for
    from tolman.probes.trajectory import check_compatible

    traj = trajectory_for(runs[0], args.trajectory, seed=args.seed, progress=_progress(args))
    for run in runs[1:]:
        check_compatible(traj, run)
    if len(runs) > 1 and args.trajectory is None:
        print(f"all runs replay the trajectory of {runs[0].name} ({runs[0].probe_dir / 'trajectory.npz'})")
    return traj


def _batch(args: argparse.Namespace) -> BatchSettings:
    from tolman.probes.ppo_loss import BatchSettings

    return BatchSettings(n_envs=args.batch_envs, n_steps=args.batch_steps, warmup=args.warmup, seed=args.seed,
                         reward=args.reward)


# ------------------------------------------------------------------------------------------------ commands
def _record(args: argparse.Namespace) -> int:
    from tolman.probes.record import record
    from tolman.probes.trajectory import parse_steps_range

    steps_range = parse_steps_range(args.steps_range)
    for run in _runs(args):
        traj = record(run, seed=args.seed, episodes=args.episodes, steps_range=steps_range,
                      max_episodes=args.max_episodes, split=args.split, progress=_progress(args))
        print(f"{run.name}: {traj.n_steps} steps in {traj.n_episodes} episode(s) of checkpoint "
              f"{traj.meta['checkpoint_step']}, success {traj.success.tolist()}"
              f"{' (fallback: ' + traj.meta['fallback'] + ')' if traj.meta.get('fallback') else ''}; wrote "
              f"{run.probe_dir / 'trajectory.npz'} and trajectory.png")
    return 0


def _rnn_distance(args: argparse.Namespace) -> int:
    from tolman.probes import rnn_distance as rnn_probe
    from tolman.probes.record import plot_trajectory

    runs = _runs(args)
    _hidden_states(runs, "rnn-distance")
    traj = _trajectories(args, runs)
    results = []
    for run in runs:
        rows = rnn_probe.probe(run, args.checkpoints, trajectory=traj, keep_states=not args.no_states,
                               progress=_progress(args))
        _print(f"{run.name}: wrote {run.probe_dir / rnn_probe.CSV}", rows, rnn_probe.COLUMNS)
        results.append((run, rows))
    if out := _compare(args, runs):
        rnn_probe.plot(out / "rnn_distance.png", results, traj)
        plot_trajectory(runs[0], traj, out / "trajectory.png")
        print(f"wrote {out / 'rnn_distance.png'} and {out / 'trajectory.png'}")
    return 0


def _actions(args: argparse.Namespace) -> int:
    from tolman.probes import actions as actions_probe

    runs = _runs(args)
    results = []
    for run in runs:
        rows = actions_probe.probe(run, args.checkpoints, episodes=args.episodes, seed=args.seed, split=args.split,
                                   progress=_progress(args))
        _print(f"{run.name}: wrote {run.probe_dir / actions_probe.CSV}", rows, ("step", "name", "frequency"))
        results.append((run, rows))
    if out := _compare(args, runs):
        print(f"wrote {actions_probe.plot_comparison(out / 'action_frequency.png', results)}")
    return 0


def _goal_use(args: argparse.Namespace) -> int:
    from tolman.probes import goal_use as goal_use_probe

    for run in _runs(args):
        rows = goal_use_probe.probe(run, args.checkpoints, episodes=args.episodes, seed=args.seed, split=args.split,
                                    progress=_progress(args))
        _print(f"{run.name}: wrote {run.probe_dir / goal_use_probe.CSV} (touches on the true target, true goal vs "
               f"shifted goal)", rows, ("step", "goal_shift", "n_touched", "true_share", "goal_use"))
    return 0


def _heatmap(args: argparse.Namespace) -> int:
    from tolman.probes import heatmap as heatmap_probe

    runs = _runs(args)
    last, arms = [], []
    for run in runs:
        results, rows, base_map = heatmap_probe.heatmaps(run, run.select(args.checkpoints), episodes=args.episodes,
                                                         seed=args.seed, split=args.split,
                                                         bins_per_cell=args.bins_per_cell, progress=_progress(args))
        print(f"{run.name}: wrote {len(results)} PNG(s) and occupancy.npz into {run.probe_dir / 'heatmap'}")
        if rows:
            own = [{"step": r["step"], "goal": r["goal"], "own_arm_first": r["share"], "no_arm": none["share"],
                    "n_episodes": r["n_episodes"]}
                   for r in rows if str(r["arm"]) == str(r["goal"])
                   for none in rows if none["arm"] == "none" and (none["step"], none["goal"]) == (r["step"], r["goal"])]
            _print(f"{run.name}: wrote {run.probe_dir / 'arm_choice.csv'} (shares per arm; here the goal's own arm)",
                   own, ("step", "goal", "own_arm_first", "no_arm", "n_episodes"))
            arms.append((run, rows))
        last.append((run, results[-1], base_map))
    if out := _compare(args, runs):
        print(f"wrote {heatmap_probe.plot_comparison(out / 'heatmap.png', last)}")
        if arms:
            print(f"wrote {heatmap_probe.plot_arm_choice(out / 'arm_choice.png', arms)}")
    return 0


def _choice(args: argparse.Namespace) -> int:
    from tolman.probes import choice as choice_probe

    runs = _runs(args)
    results = []
    for run in runs:
        _, summary = choice_probe.probe(run, run.select(args.checkpoints), episodes=args.episodes, seed=args.seed,
                                        max_steps=args.max_steps, progress=_progress(args))
        shown = [r for r in summary if r["option"] in ("map", "response", "none")]
        _print(f"{run.name}: wrote {run.probe_dir / choice_probe.CSV}, {choice_probe.SUMMARY_CSV} and choice.png "
               "(shares matching each prediction, and episodes without a choice; exact 95 % CIs)", shown,
               ("step", "condition", "option", "prediction", "count", "n", "share", "ci_low", "ci_high", "chance",
                "p_above_chance"))
        results.append((run, summary))
    if out := _compare(args, runs):
        print(f"wrote {choice_probe.plot_comparison(out / 'choice.png', results)}")
    return 0


def _final_eval(args: argparse.Namespace) -> int:
    from tolman.probes import final_eval as final_eval_probe

    for run in _runs(args):
        rows = final_eval_probe.probe(run, args.checkpoints, episodes_per_goal=args.episodes_per_goal,
                                      episode_limit=args.episode_limit, progress=_progress(args))
        _print(f"{run.name}: wrote {run.probe_dir / final_eval_probe.CSV} (success within the cap, exact 95 % CIs)",
               rows, ("step", "goal", "n_episodes", "success_rate", "success_ci_low", "success_ci_high",
                      "episode_limit"))
    return 0


def _map_decoding(args: argparse.Namespace) -> int:
    from tolman.probes import map_decoding as decoding_probe

    runs = _runs(args)
    _hidden_states(runs, "map-decoding")
    data = decoding_probe.decoding_dataset(runs[0], episodes=args.episodes, seed=args.seed, split=args.split,
                                           progress=_progress(args))
    if len(runs) > 1:
        print(f"all runs decode the episodes of {runs[0].name} ({runs[0].probe_dir / 'decoding_episodes.npz'})")
    results = []
    for run in runs:
        rows = decoding_probe.probe(run, args.checkpoints, dataset=data, folds=args.folds, seed=args.seed,
                                    progress=_progress(args))
        _print(f"{run.name}: wrote {run.probe_dir / decoding_probe.CSV}", rows, decoding_probe.COLUMNS)
        results.append((run, rows))
    if out := _compare(args, runs):
        print(f"wrote {decoding_probe.plot(out / 'map_decoding.png', results)}")
    return 0


def _landscape_rows(result: Any) -> list[dict[str, Any]]:
    z = result.surfaces[result.term]
    centre = (len(result.alphas) // 2, len(result.betas) // 2)
    return [{"step": s, "loss_at_theta": round(float(z[i][centre]), 6), "min": round(float(z[i].min()), 6),
             "max": round(float(z[i].max()), 6)} for i, s in enumerate(result.steps)]


def _landscape(args: argparse.Namespace) -> int:
    from tolman.probes import landscape as landscape_probe
    from tolman.probes.loader import load_run

    if not args.run_dirs and not args.pair:
        raise ValueError("landscape needs RUN_DIRs or --pair RUN_A RUN_B")
    runs = _runs(args)
    pair = [load_run(d) for d in args.pair] if args.pair else []
    _hidden_states([*runs, *pair], "landscape")
    common = {"resolution": args.resolution, "span": args.span, "seed": args.seed, "batch": _batch(args),
              "term": args.term, "progress": _progress(args)}
    columns = ("step", "loss_at_theta", "min", "max")
    results = []
    for run in runs:
        result = landscape_probe.landscape(run, run.select(args.checkpoints), directions=args.directions, **common)
        _print(f"{run.name}: wrote {run.probe_dir / 'landscape.npz'} and its PNGs ({args.term}; the grid centre is θ)",
               _landscape_rows(result), columns)
        results.append(result)
    if out := _compare(args, runs):
        print(f"wrote {landscape_probe.plot_runs(out / 'landscape_surface.png', results)}")
    if args.pair:
        args.out.mkdir(parents=True, exist_ok=True)
        a, b = landscape_probe.landscape_pair(pair[0], pair[1], args.out, spec=args.checkpoints, **common)
        for result in (a, b):
            _print(f"{result.run.name} (pair, shared step {a.meta['shared_step']}): wrote "
                   f"{result.run.probe_dir / 'landscape_pair.npz'}", _landscape_rows(result), columns)
        print(f"wrote {args.out / 'landscape_pair_surface.png'} and {args.out / 'landscape_pair_contour.png'}")
    return 0


def _sharpness(args: argparse.Namespace) -> int:
    from tolman.probes import sharpness as sharpness_probe

    runs = _runs(args)
    _hidden_states(runs, "sharpness")
    results = []
    for run in runs:
        rows = sharpness_probe.probe(run, args.checkpoints, rho=args.rho, batch=_batch(args), term=args.term,
                                     progress=_progress(args))
        _print(f"{run.name}: wrote {run.probe_dir / sharpness_probe.CSV}", rows, sharpness_probe.COLUMNS)
        results.append((run, rows))
    if out := _compare(args, runs):
        print(f"wrote {sharpness_probe.plot(out / 'sharpness.png', results)}")
    return 0


# ------------------------------------------------------------------------------------------------ parser
def _common(parser: argparse.ArgumentParser, *, runs_optional: bool = False, checkpoints: str = "all",
            seed: bool = True) -> None:
    """The options every probe has; ``seed=False`` for a probe whose episodes' seed is fixed by the run."""
    parser.add_argument("run_dirs", nargs="*" if runs_optional else "+", type=Path, metavar="RUN_DIR")
    parser.add_argument("--out", type=Path, default=Path("results/probes"),
                        help="comparison plots when several RUN_DIRs are given (default: results/probes)")
    if seed:
        parser.add_argument("--seed", type=int, default=0, help="seed of episodes, batches and directions (default 0)")
    parser.add_argument("--checkpoints", default=checkpoints,
                        help=f"all, last, first,last, every:K or comma-separated steps (default: {checkpoints})")
    parser.add_argument("--torch-threads", type=int, default=1, help="torch intra-op threads (default 1)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def _batch_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--batch-envs", type=int, default=2, help="sequences in the frozen batch (default 2)")
    parser.add_argument("--batch-steps", type=int, default=256, help="steps per sequence (default 256)")
    parser.add_argument("--warmup", type=int, default=16,
                        help="steps played before each sequence, so it starts mid-episode (default 16)")
    parser.add_argument("--reward", default="sparse", choices=("sparse", "dense"),
                        help="reward of the frozen batch (default: sparse, the task reward every schedule shares)")
    parser.add_argument("--term", default="loss", choices=TERMS,
                        help="loss term: loss = policy_loss + vf_coef*value_loss - ent_coef*entropy (default)")


def _split(parser: argparse.ArgumentParser, default: str) -> None:
    parser.add_argument("--split", default=default, choices=("train", "eval"),
                        help=f"the run's env or its held-out split from the manifest (default: {default})")


def _all(args: argparse.Namespace) -> int:
    from tolman.probes.loader import load_run

    runs = [load_run(d) for d in args.run_dirs]
    argv = [str(d) for d in args.run_dirs] + ["--out", str(args.out), "--seed", str(args.seed), "--checkpoints",
                                              args.checkpoints, "--torch-threads", str(args.torch_threads)]
    argv += ["--no-progress"] if args.no_progress else []
    for name in ALL:
        if name in HIDDEN_STATE_PROBES:
            try:
                _hidden_states(runs, name)
            except ValueError as exc:
                print(f"== tolman probe {name}: skipped ({exc})")
                continue
        print(f"== tolman probe {name}")
        sub_args = args.parsers[name].parse_args(argv)
        sub_args.func(sub_args)
    return 0


def add_probe_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``probe`` and its probes to the ``tolman`` subcommands."""
    probe = subparsers.add_parser(
        "probe", help="probe what trained agents learned, over their checkpoints",
        description="Probes over a RUN_DIR's checkpoints. Each writes a CSV and PNGs into RUN_DIR/probes/; several "
                    "RUN_DIRs also get comparison plots in --out.")
    sub = probe.add_subparsers(dest="probe", required=True)
    parsers: dict[str, argparse.ArgumentParser] = {}

    p = parsers["record"] = sub.add_parser("record", help="fix the trajectory the other probes replay")
    _common(p)
    p.add_argument("--episodes", type=int, default=1, help="successful episodes to keep, end to end (default 1)")
    p.add_argument("--steps-range", default=None, metavar="A:B", help="only episodes of A to B steps, e.g. 2000:3000")
    p.add_argument("--max-episodes", type=int, default=100, help="episodes tried before falling back (default 100)")
    _split(p, "train")
    p.set_defaults(func=_record)

    p = parsers["rnn-distance"] = sub.add_parser("rnn-distance", help="mean pairwise distance of LSTM hidden states")
    _common(p)
    p.add_argument("--trajectory", type=Path, default=None,
                   help="trajectory.npz to replay (default: RUN_DIR/probes/trajectory.npz of the first run)")
    p.add_argument("--no-states", action="store_true", help="do not store the hidden/cell states (rnn_states.npz)")
    p.set_defaults(func=_rnn_distance)

    p = parsers["actions"] = sub.add_parser("actions", help="action frequency f_a over rollout episodes")
    _common(p)
    p.add_argument("--episodes", type=int, default=3, help="rollout episodes per checkpoint (default 3)")
    _split(p, "train")
    p.set_defaults(func=_actions)

    p = parsers["goal-use"] = sub.add_parser(
        "goal-use", help="does the policy act on its goal: touches with the true and a shifted goal (object rooms)")
    _common(p)
    p.add_argument("--episodes", type=int, default=100, help="episodes per checkpoint and pass (default 100)")
    _split(p, "train")
    p.set_defaults(func=_goal_use)

    p = parsers["heatmap"] = sub.add_parser("heatmap", help="occupancy, frequent paths and arm choice on the map")
    _common(p)
    p.add_argument("--episodes", type=int, default=10, help="episodes per checkpoint (default 10)")
    p.add_argument("--bins-per-cell", type=int, default=4, help="occupancy bins per maze cell and side (default 4)")
    _split(p, "eval")
    p.set_defaults(func=_heatmap)

    p = parsers["choice"] = sub.add_parser(
        "choice", help="first route/arm/bearing chosen in test episodes vs a map's and a habit's prediction")
    _common(p, checkpoints="last")
    p.add_argument("--episodes", type=int, default=20, help="episodes per test condition and checkpoint (default 20)")
    p.add_argument("--max-steps", type=int, default=3000,
                   help="steps after which an episode without a choice counts as 'none' (default 3000)")
    p.set_defaults(func=_choice)

    p = parsers["final-eval"] = sub.add_parser(
        "final-eval", help="a large evaluation of the last checkpoint (30 episodes per goal, the tight limit as cap)")
    _common(p, checkpoints="last", seed=False)  # its episodes' seed is the run's (final_eval_seed): no --seed
    p.add_argument("--episodes-per-goal", type=int, default=30,
                   help="episodes per goal; 3x this in all for envs without goals (default 30)")
    p.add_argument("--episode-limit", type=int, default=None,
                   help="the cap of each episode, which success is judged within (default: the tight limit, 500)")
    p.set_defaults(func=_final_eval)

    p = parsers["map-decoding"] = sub.add_parser("map-decoding", help="linear decoding of position and goal from h_t")
    _common(p)
    p.add_argument("--episodes", type=int, default=40, help="episodes of the decoding set (default 40)")
    p.add_argument("--folds", type=int, default=5, help="group k-fold over episodes (default 5)")
    _split(p, "train")
    p.set_defaults(func=_map_decoding)

    p = parsers["landscape"] = sub.add_parser("landscape", help="PPO loss on a filter-normalised plane through θ")
    _common(p, runs_optional=True)
    p.add_argument("--pair", nargs=2, type=Path, metavar=("RUN_A", "RUN_B"), default=None,
                   help="two runs that share a checkpoint, measured in its directions (comparison into --out)")
    p.add_argument("--resolution", type=int, default=11, help="grid points per axis (default 11)")
    p.add_argument("--span", type=float, default=10.0, help="α, β in [-SPAN, SPAN] (default 10, the paper's)")
    p.add_argument("--directions", type=Path, default=None, help="reuse saved directions (landscape_directions.pt)")
    _batch_options(p)
    p.set_defaults(func=_landscape)

    p = parsers["sharpness"] = sub.add_parser("sharpness", help="SAM sharpness on the frozen probe batch")
    _common(p)
    p.add_argument("--rho", type=float, default=RHO, help="radius ρ (default 0.02, the paper's)")
    _batch_options(p)
    p.set_defaults(func=_sharpness)

    p = sub.add_parser("all", help="every probe with its defaults: " + ", ".join(ALL))
    _common(p)
    p.set_defaults(func=_all, parsers=parsers)
    return probe
