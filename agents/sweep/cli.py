"""``tolman sweep``: argument parsing, the plan printed up front, and the exit code; the work is
:func:`tolman.agents.sweep.runner.run_sweep` on an executor of :mod:`tolman.agents.sweep.executors`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from tolman.agents.sweep.executors import EXECUTORS, make_executor
from tolman.agents.sweep.grid import (
    PRESETS,
    Group,
    Preset,
    Trial,
    expand,
    load_preset,
    override,
    parse_env_list,
    parse_schedules,
    parse_seeds,
    validate,
)
from tolman.agents.sweep.probes import SWEEP_PROBES, parse_probes
from tolman.agents.sweep.runner import BUSY_POLICIES, format_duration, plan, run_sweep
from tolman.schedules import Schedule, parse_steps
from tolman.validation import json_object, positive_int

__all__ = ["add_sweep_parser", "build_trials", "run_sweep_command"]

_SIGNAL_EXIT = {"SIGINT": 130, "SIGTERM": 143}


def _env_kwargs(text: str | None) -> dict[str, Any] | None:
    """``--env-kwargs`` as a dict; None when not given (the preset's own then apply)."""
    return None if text is None else json_object("--env-kwargs", text)


def build_trials(args: argparse.Namespace) -> tuple[list[Trial], Preset | None, dict[str, Schedule]]:
    """The validated trials the arguments describe (a preset with overrides, or the flags alone), the preset, and
    each trial's resolved schedule by name (:func:`~tolman.agents.sweep.grid.validate`)."""
    steps = None if args.steps is None else positive_int("--steps", parse_steps(args.steps))
    envs = parse_env_list(args.envs) if args.envs else None
    schedules = parse_schedules(args.schedules) if args.schedules else None
    seeds = parse_seeds(args.seeds) if args.seeds else None
    probes = None if args.probes is None else parse_probes(args.probes)
    preset = load_preset(args.preset) if args.preset else None
    if preset is not None:
        groups = override(preset.groups, envs=envs, schedules=schedules, seeds=seeds, steps=steps,
                          recipe=args.recipe, env_kwargs=_env_kwargs(args.env_kwargs), probes=probes)
    else:
        if envs is None or steps is None:
            raise ValueError(f"without --preset ({', '.join(PRESETS)}), --envs and --steps are required")
        groups = (Group(tuple(envs), schedules or parse_schedules("all"), seeds or (0,), steps,
                        args.recipe or "default", _env_kwargs(args.env_kwargs) or {}, probes=probes or ()),)
    trials = expand(groups)
    return trials, preset, validate(trials)


def _print_plan(trials: list[Trial], out: Path, preset: Preset | None, dry_run: bool) -> None:
    planned = plan(trials, out)
    counts = {s: sum(p.state == s for p in planned) for s in ("complete", "probe", "resume", "new")}
    left = sum(p.trial.steps - p.step for p in planned if p.state in ("resume", "new"))
    head = f"preset {preset.name}: " if preset else ""
    to_probe = f"{counts['probe']} to probe, " if counts["probe"] else ""
    trials_word = "trial" if len(planned) == 1 else "trials"
    print(f"{head}{len(planned)} {trials_word} in {out}: {counts['complete']} complete, {to_probe}{counts['resume']} "
          f"to resume, {counts['new']} new; {left:,} env steps to go")
    if preset is not None and preset.wall_time and trials == expand(preset.groups):  # not for a grid cut down
        print(f"expected wall time of the whole preset: {preset.wall_time}")
    if dry_run:
        for p in planned:
            where = f" at step {p.step:,}" if p.state == "resume" else ""
            probes = f", probes {','.join(p.trial.probes)}" if p.trial.probes else ""
            print(f"  {p.state:>8}{where}  {p.trial.name}  ({p.trial.steps:,} steps, recipe {p.trial.recipe}{probes})")


def run_sweep_command(args: argparse.Namespace) -> int:
    """``tolman sweep``; bad input raises ``ValueError`` (exit 2); failed trials exit 1, a stop 130/143."""
    from tolman.validation import output_dir

    out = output_dir("--out", args.out)
    if args.export is not None:
        output_dir("--export", args.export)
    trials, preset, resolved = build_trials(args)
    cpus = args.cpus_per_trial if args.cpus_per_trial is not None else (preset.cpus_per_trial if preset else 1)
    if args.dry_run:  # checks everything a real run would, the executor's resources too, and starts nothing
        if args.executor == "local":
            make_executor(args.executor, out, cpus, args.workers, args.address).close()
        else:
            positive_int("--cpus-per-trial", cpus)
            if args.workers is not None:
                positive_int("--workers", args.workers)
        _print_plan(trials, out, preset, dry_run=True)
        return 0
    executor = make_executor(args.executor, out, cpus, args.workers, args.address)
    try:
        _print_plan(trials, out, preset, dry_run=False)
        print(f"executor {executor.name}: {executor.slots} trial(s) at once, {executor.cpus_per_trial} CPU(s) each")
        report = run_sweep(trials, out, executor, busy=args.busy, progress=False if args.no_progress else None,
                           export=args.export, schedules=resolved)
    finally:
        executor.close()
    new = report.complete - report.already_complete
    print(f"sweep: {report.complete}/{report.total} trials complete ({new} this time) in "
          f"{format_duration(report.wall_s)}"
          + (f"; {len(report.failed)} failed: {', '.join(report.failed)}" if report.failed else "")
          + (f"; {len(report.skipped)} skipped (held by other processes)" if report.skipped else "")
          + (f"; stopped by {report.stopped_by}, run the same command to continue" if report.stopped_by else ""))
    if report.stopped_by:
        return _SIGNAL_EXIT.get(report.stopped_by, 1)
    return 0 if report.ok else 1


def add_sweep_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``sweep`` to the ``tolman`` subcommands."""
    parser = subparsers.add_parser(
        "sweep", help="train a grid of env x schedule x seed trials, locally or on Ray; re-run to continue",
        description="Train every trial of a grid into OUT/{env}__{kwargs}__{schedule}__s{seed}. Re-running the "
                    "same command skips complete trials and resumes the others from their newest checkpoint.",
    )
    parser.add_argument("--preset", help=f"{'|'.join(PRESETS)} or a preset YAML path")
    parser.add_argument("--envs", help="comma-separated env ids, ID[key=value;...] for kwargs; with --preset: "
                                       "keep only these of its envs")
    parser.add_argument("--schedules", help="comma-separated schedule specs, or 'all' (default without a preset: all)")
    parser.add_argument("--seeds", help="seeds: 0,1,2 or 0-9 (default without a preset: 0)")
    parser.add_argument("--steps", help="budget per trial in env steps: 100000, 150k, 1M (overrides the preset's)")
    parser.add_argument("--recipe", help="default, paper or a YAML path (overrides the preset's)")
    parser.add_argument("--env-kwargs", help="JSON env kwargs for every trial, merged over the preset's")
    parser.add_argument("--probes", help="probes run on each trial's final checkpoint, e.g. sharpness (overrides the "
                                         f"preset's; '' for none; known: {', '.join(SWEEP_PROBES)})")
    parser.add_argument("--executor", choices=EXECUTORS, default="local", help="default: local")
    parser.add_argument("--address", help="Ray cluster address for --executor ray (default: a local Ray instance)")
    parser.add_argument("--workers", type=int, help="trials at once (default: CPUs / --cpus-per-trial)")
    parser.add_argument("--cpus-per-trial", type=int, help="cores each trial claims and is pinned to; with 1 a "
                                                           "trial steps its envs in-process (default: preset, else 1)")
    parser.add_argument("--busy", choices=BUSY_POLICIES, default="wait",
                        help="a trial another process is training: wait for it, or skip it (default: wait)")
    parser.add_argument("--dry-run", action="store_true", help="print the trials and their state; run nothing")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--out", required=True, type=Path, help="sweep folder: one RUN_DIR per trial")
    parser.add_argument("--export", type=Path, help="copy each complete trial's manifest, eval.csv, progress.csv "
                        "and probe CSVs into EXPORT/NAME/ (a folder to commit; tolman leaderboard reads it)")
    parser.set_defaults(func=run_sweep_command)
    return parser
