"""``tolman leaderboard``: argument parsing and file writing; the tables are :mod:`tolman.agents.leaderboard.tables`'s,
the Markdown and plots :mod:`tolman.agents.leaderboard.report`'s."""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

__all__ = ["DEFAULT_LEARNED", "add_leaderboard_parser", "run_leaderboard"]

#: ``--learned`` when neither the flag nor a ``--preset`` says: trained-goal-style success within the tight limit
#: on three quarters of an evaluation's episodes (issue #23's "learned").
DEFAULT_LEARNED = "success_tight>=0.75"


def _read_table(path: Path) -> list[dict[str, str]]:
    try:
        with path.open(newline="") as handle:
            return list(csv.DictReader(handle))
    except OSError as exc:
        raise ValueError(f"cannot read {path}: {exc.strerror or exc}") from None


def _check_outputs(args: argparse.Namespace, *, from_table: bool) -> Path:
    """Every path the command writes, checked before any work: ``-o`` and the CSVs beside it, ``--runs-csv`` and
    the curves.csv beside it (unless a runs.csv is the source), ``--md`` and the ``--plots`` folder."""
    from tolman.validation import output_dir, output_file

    out = output_file("-o", args.output, create_parents=True)
    for sibling in ("improvement.csv", "paper.csv"):
        output_file("-o", out.with_name(sibling), create_parents=True)
    if not from_table:
        runs_csv = output_file("--runs-csv" if args.runs_csv else "-o", args.runs_csv or out.with_name("runs.csv"),
                               create_parents=True)
        output_file("--runs-csv" if args.runs_csv else "-o", runs_csv.with_name("curves.csv"), create_parents=True)
    if args.md:
        output_file("--md", args.md, create_parents=True)
    if args.plots:
        output_dir("--plots", args.plots)
    if args.paired_csv:
        output_file("--paired-csv", args.paired_csv, create_parents=True)
    if args.survival_csv:
        output_file("--survival-csv", args.survival_csv, create_parents=True)
        output_file("--survival-csv", logrank_path(args.survival_csv), create_parents=True)
    if args.km_plot:
        output_file("--km-plot", args.km_plot, create_parents=True)
    return out


def logrank_path(survival_csv: Path) -> Path:
    """The log-rank table beside ``--survival-csv``: ``ttl.csv`` -> ``ttl_logrank.csv``."""
    return Path(survival_csv).with_name(Path(survival_csv).stem + "_logrank.csv")


_Table = tuple[Path, list[dict[str, Any]], tuple[str, ...]]


def _apply_preset(args: argparse.Namespace, from_table: bool) -> None:
    """``--preset``: the preset's pre-registered analysis (``analysis``) fills ``--learned``, ``--primary``,
    ``--contrasts`` and ``--goal`` (not for a runs.csv source, which already holds its goal group); a flag given as
    well must say the same, or the analysis would drift from what was registered."""
    from tolman.agents.leaderboard.paired import parse_contrasts
    from tolman.agents.sweep.grid import load_preset

    if args.preset is None:
        return
    analysis = load_preset(args.preset).analysis
    if analysis is None:
        raise ValueError(f"--preset {args.preset}: the preset declares no 'analysis' to apply")
    for flag, attr, registered, same in (
        ("--learned", "learned", analysis.learned, lambda given: given == analysis.learned),
        ("--primary", "primary", analysis.flag(analysis.primary),
         lambda given: parse_contrasts(given, "--primary") == list(analysis.primary)),
        ("--contrasts", "contrasts", analysis.flag(analysis.contrasts),
         lambda given: parse_contrasts(given, "--contrasts") == list(analysis.contrasts)),
        ("--goal", "goal", None if from_table else analysis.goal, lambda given: given == analysis.goal),
    ):
        given = getattr(args, attr)
        if given is not None and registered and not same(given):
            raise ValueError(f"{flag} {given!r} differs from what --preset {args.preset} pre-registers "
                             f"({registered!r}); drop one of them")
        if given is None and registered:
            setattr(args, attr, registered)


def _stat_args(args: argparse.Namespace) -> tuple[list[tuple[str, str]], list[tuple[str, str]], Any]:
    """``--contrasts``, ``--primary`` and ``--learned`` parsed, before any work."""
    from tolman.agents.leaderboard.paired import parse_contrasts
    from tolman.agents.leaderboard.survival import parse_learned

    return (parse_contrasts(args.contrasts, "--contrasts"), parse_contrasts(args.primary, "--primary"),
            parse_learned(args.learned or DEFAULT_LEARNED))


def _contrast_tables(args: argparse.Namespace, parsed: tuple[list[tuple[str, str]], list[tuple[str, str]], Any],
                     runs: list[dict[str, str]], curves_csv: Path,
                     reps: int) -> tuple[list[_Table], list[dict[str, Any]]]:
    """The optional paired and time-to-learn tables (``--paired-csv``, ``--survival-csv``), computed before
    anything is written: ``([(path, rows, columns), ...], time-to-learn rows for --km-plot)``."""
    from tolman.agents.leaderboard.paired import PAIRED_COLUMNS, paired_rows
    from tolman.agents.leaderboard.survival import LOGRANK_COLUMNS, TTL_COLUMNS, logrank_rows, time_to_learn
    from tolman.agents.leaderboard.tables import is_s2d

    contrasts, primary, learned = parsed
    tables: list[_Table] = []
    ttl: list[dict[str, Any]] = []
    if args.paired_csv:
        tables.append((args.paired_csv, paired_rows(runs, contrasts, primary, reps=reps, seed=args.seed),
                       PAIRED_COLUMNS))
    if args.survival_csv or args.km_plot:
        if not curves_csv.is_file():
            raise ValueError(f"--survival-csv/--km-plot: time-to-learn reads the learning curves, and there is no "
                             f"{curves_csv}; give the RUN_DIRs instead of runs.csv")
        ttl = time_to_learn(_read_table(curves_csv), learned)
        if args.km_plot and not ttl:
            raise ValueError(f"--km-plot: no complete run in {curves_csv} has an evaluation of {learned.metric}")
        if args.survival_csv:
            complete = [r for r in runs if r.get("status") == "complete"]
            s2d = {s: all(is_s2d(r) for r in complete if r["schedule"] == s)
                   for s in {r["schedule"] for r in complete}}
            tables.append((args.survival_csv, ttl, TTL_COLUMNS))
            tables.append((logrank_path(args.survival_csv), logrank_rows(ttl, contrasts, primary, s2d),
                           LOGRANK_COLUMNS))
    return tables, ttl


def _warn_without_eval(run_rows: list[dict[str, Any]]) -> None:
    """A complete run without eval.csv has no scores: its cells would be empty without a word."""
    for row in run_rows:
        if row.get("status") == "complete" and row.get("run_dir") and not (Path(row["run_dir"]) / "eval.csv").is_file():
            print(f"tolman: warning: run {row.get('run') or row['run_dir']} ({row['run_dir']}) is complete but has no "
                  "eval.csv; it has no scores in the leaderboard", file=sys.stderr)


def run_leaderboard(args: argparse.Namespace) -> int:
    """Raw tables first (unless the source is a runs.csv), then the aggregates from runs.csv's rows alone."""
    from tolman.agents.leaderboard.paper_table import COMPARISON_COLUMNS, comparison
    from tolman.agents.leaderboard.stats import DEFAULT_REPS
    from tolman.agents.leaderboard.tables import (
        BOARD_COLUMNS,
        CURVE_COLUMNS,
        POI_COLUMNS,
        RUN_COLUMNS,
        build_board,
        collect,
    )
    from tolman.agents.rundir.files import atomic_write_csv
    from tolman.atomic import write_bytes_atomic, write_text_atomic

    sources = [Path(s) for s in args.sources]
    tables = [s for s in sources if s.suffix == ".csv"]
    out = _check_outputs(args, from_table=bool(tables))
    _apply_preset(args, from_table=bool(tables))
    parsed = _stat_args(args)
    reps = DEFAULT_REPS if args.reps is None else args.reps
    if reps < 100:
        raise ValueError(f"--reps must be at least 100 bootstrap replications, got {reps}")
    if tables:
        if len(sources) != 1:
            raise ValueError("sources: give either RUN_DIRs / sweep folders or one runs.csv, not both")
        if args.goal is not None:
            raise ValueError("--goal picks the goal group while reading RUN_DIRs; a runs.csv already holds one")
        runs_csv = tables[0]
        if not runs_csv.is_file():
            raise ValueError(f"sources: {runs_csv} does not exist")
        curves_csv = runs_csv.with_name("curves.csv")
    else:
        run_rows, curve_rows = collect(sources, args.goal)
        _warn_without_eval(run_rows)
        runs_csv = args.runs_csv or out.with_name("runs.csv")
        curves_csv = runs_csv.with_name("curves.csv")
        # Staged, and put in place only once the aggregates worked: a failing leaderboard writes nothing.
        staging = tempfile.TemporaryDirectory(prefix="tolman-leaderboard-")
        staged = {runs_csv: Path(staging.name) / "runs.csv", curves_csv: Path(staging.name) / "curves.csv"}
        atomic_write_csv(staged[runs_csv], run_rows, RUN_COLUMNS)
        atomic_write_csv(staged[curves_csv], curve_rows, CURVE_COLUMNS)
    # the aggregates see exactly what runs.csv holds, whatever the source
    runs = _read_table(staged[runs_csv] if not tables else runs_csv)
    if not runs:
        raise ValueError(f"{runs_csv} has no runs")
    board = build_board(runs, pool_budgets=args.pool_budgets, pool_versions=args.pool_versions,
                        pool_trained_steps=args.pool_trained_steps, reps=reps, seed=args.seed)
    source_curves = staged[curves_csv] if not tables else curves_csv
    extra_tables, ttl_rows = _contrast_tables(args, parsed, runs, source_curves, reps)
    poi_csv = out.with_name("improvement.csv")
    if not tables:
        for final, temp in staged.items():
            write_bytes_atomic(final, temp.read_bytes())
        staging.cleanup()
    atomic_write_csv(out, board.rows, BOARD_COLUMNS)
    atomic_write_csv(poi_csv, board.poi, POI_COLUMNS)
    paper_csv = out.with_name("paper.csv")  # written even when empty, so an older comparison never lingers
    atomic_write_csv(paper_csv, comparison(board.rows), COMPARISON_COLUMNS)
    for path, rows, columns in extra_tables:
        atomic_write_csv(path, rows, columns)
    left_out = board.n_runs - board.n_complete
    note = (f"{board.n_runs} runs, {board.n_complete} complete" +
            (f"; {left_out} incomplete runs left out (counted in n_incomplete)" if left_out else "") + ".")
    note += _pooled_note(runs, "code_version", "code versions", "--pool-versions")
    note += _pooled_note(runs, "steps", "budgets", "--pool-budgets")
    note += _pooled_note(runs, "num_timesteps", "trained steps", "--pool-trained-steps", within="steps")
    from tolman.agents.leaderboard.report import markdown, plot_curves, plot_profiles

    text = markdown(board.rows, board.poi, note, runs=runs)  # runs: the copies section (identical_to, ...)
    print(text)
    written = [runs_csv, curves_csv] if not tables else []
    written += [out, poi_csv, paper_csv, *(path for path, _, _ in extra_tables)]
    if args.km_plot:
        from tolman.agents.leaderboard.survival import plot_km

        written.append(plot_km(ttl_rows, args.km_plot))
    if args.md:
        write_text_atomic(args.md, text + "\n")
        written.append(args.md)
    if args.plots:
        written += plot_profiles(runs, args.plots, reps=reps, seed=args.seed)
        if curves_csv.is_file():
            written += plot_curves(_read_table(curves_csv), args.plots, reps=reps, seed=args.seed)
        else:
            print(f"tolman: warning: no {curves_csv}; learning curves not drawn")
    print("wrote " + ", ".join(map(str, written)))
    return 0


def _pooled_note(runs: list[dict[str, str]], column: str, what: str, flag: str, within: str | None = None) -> str:
    """A sentence per env variant whose complete runs a pooling flag let through (several code versions, budgets
    or trained steps), so a reader of the Markdown sees what was pooled. ``within``: a column the flag's check is
    made within (trained steps are compared per budget), named in the sentence."""
    groups: dict[tuple[str, str, str, str], Counter[str]] = defaultdict(Counter)
    for row in runs:
        if row.get("status") == "complete":
            part = f" at {within} {row.get(within, '')}" if within else ""
            groups[(row["env"], row["kwargs"], row["recipe"], part)][row.get(column) or ""] += 1
    return "".join(f" {env} {kwargs} (recipe {recipe}){part} pools complete runs of {len(counts)} {what} ({flag}): "
                   + ", ".join(f"{value or '?'} ({n} runs)" for value, n in sorted(counts.items())) + "."
                   for (env, kwargs, recipe, part), counts in sorted(groups.items()) if len(counts) > 1)


def add_leaderboard_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``leaderboard`` to the ``tolman`` subcommands."""
    parser = subparsers.add_parser(
        "leaderboard", help="runs.csv, then IQM + 95%% bootstrap CIs per env x schedule (rliable)",
        description="Collect RUN_DIRs into runs.csv (one row per run) and curves.csv, then aggregate runs.csv alone "
                    "into a long-format leaderboard (IQM, mean, 95% stratified-bootstrap CI per env, split, "
                    "schedule and metric), the probability of improvement of each S2D variant over each other "
                    "schedule (improvement.csv next to OUTPUT), a Markdown table and plots. Sections the paper's "
                    "table has a row for (the cross maze on all goals, the playroom) also get the paper's figures "
                    "beside ours (paper.csv next to OUTPUT; header only when none has).",
    )
    parser.add_argument("sources", nargs="+", metavar="DIR",
                        help="RUN_DIRs or folders holding them (a sweep's --out), or one runs.csv to re-aggregate")
    parser.add_argument("-o", "--output", type=Path, required=True,
                        help="leaderboard CSV, e.g. results/leaderboard.csv")
    parser.add_argument("--md", type=Path, help="also write the Markdown rendering here")
    parser.add_argument("--plots", type=Path, help="folder for learning-curve and performance-profile PNGs")
    parser.add_argument("--runs-csv", type=Path, help="where runs.csv goes (default: next to OUTPUT); curves.csv "
                                                      "goes next to it")
    parser.add_argument("--goal", metavar="GROUP",
                        help="the eval.csv goal group each run is judged on: held_out, all, train or a goal index "
                             "(default: held_out where a run has it, else all; the paper's cross-maze figure "
                             "evaluates all three goals)")
    parser.add_argument("--pool-budgets", action="store_true", help="pool runs of different budgets (steps)")
    parser.add_argument("--pool-versions", action="store_true", help="pool runs of different code versions")
    parser.add_argument("--pool-trained-steps", action="store_true",
                        help="pool runs of one budget that trained different steps (num_timesteps)")
    parser.add_argument("--reps", type=int, help="bootstrap replications (default: 2000)")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed (default: 0)")
    stats = parser.add_argument_group("paired and time-to-learn statistics (docs/statistics.md)")
    stats.add_argument("--paired-csv", type=Path, metavar="PATH",
                       help="paired-by-seed contrasts: mean difference with a bootstrap over seeds, paired and "
                            "unpaired probability of improvement, sign-flip p-value, Holm over --primary")
    stats.add_argument("--survival-csv", type=Path, metavar="PATH",
                       help="time-to-learn per run (censored at the budget); the log-rank table goes beside it "
                            "as PATH's stem + _logrank.csv")
    stats.add_argument("--km-plot", type=Path, metavar="PATH", help="Kaplan-Meier curves per schedule (PNG)")
    stats.add_argument("--contrasts", metavar="M:B,...",
                       help="contrasts to report, METHOD:BASELINE comma-separated, e.g. s2d-c2:dense,s2d-c2:sparse "
                            "(default: every S2D schedule against every other, as improvement.csv)")
    stats.add_argument("--primary", metavar="M:B,...",
                       help="the pre-registered primary contrasts (reported even if not in --contrasts); Holm's "
                            "correction runs over these")
    stats.add_argument("--learned", default=None, metavar="METRIC>=X",
                       help=f"what counts as learned for time-to-learn (default: {DEFAULT_LEARNED})")
    stats.add_argument("--preset", metavar="NAME|YAML",
                       help="apply a sweep preset's pre-registered analysis (its 'analysis' key: --learned, "
                            "--primary, --contrasts, --goal); a flag given too must agree with it")
    parser.set_defaults(func=run_leaderboard)
    return parser
