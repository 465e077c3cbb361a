"""Runs that are copies of another (agents/leaderboard/copies.py): flagged in runs.csv and the report."""

from __future__ import annotations

import shutil
from pathlib import Path

from tests.test_leaderboard import fake_run
from tolman.agents.leaderboard.report import markdown
from tolman.agents.leaderboard.tables import build_board, collect


def test_two_copied_run_directories_are_flagged_as_identical(tmp_path: Path) -> None:
    original = fake_run(tmp_path, "dense", 0, [0.0, 0.5, 0.9])
    copy = tmp_path / "Tolman-CrossMaze-v0__dense__s0-copy"
    shutil.copytree(original, copy)
    fake_run(tmp_path, "dense", 1, [0.0, 0.4, 0.8])
    runs, _ = collect([tmp_path])
    flags = {Path(r["run_dir"]).name: Path(r["identical_to"]).name if r["identical_to"] else "" for r in runs}
    assert flags == {original.name: copy.name, copy.name: original.name, "Tolman-CrossMaze-v0__dense__s1": ""}
    report = markdown(build_board(runs, reps=200).rows, [], runs=runs)
    assert "## Runs that are copies" in report and copy.name in report


def test_an_s2d_run_that_repeats_only_sparse_is_flagged_until_it_diverges(tmp_path: Path) -> None:
    """S2D equals the same seed's Only Sparse for its first evaluations (the fixture switches at step 10 and
    records the first env's switch at 10): ``same_as_sparse_until`` is the last step of the common prefix."""
    fake_run(tmp_path, "sparse", 0, [0.0, 0.1, 0.2, 0.3])
    fake_run(tmp_path, "s2d-c1", 0, [0.0, 0.1, 0.2, 0.9])  # diverges at the last evaluation
    fake_run(tmp_path, "s2d-c1", 1, [0.0, 0.5, 0.6, 0.7])  # no Only Sparse at seed 1: nothing to compare
    runs, _ = collect([tmp_path])
    until = {(r["schedule"], r["seed"]): r["same_as_sparse_until"] for r in runs}
    assert until == {("sparse", 0): "", ("s2d-c1", 0): 67, ("s2d-c1", 1): ""}
    report = markdown(build_board(runs, reps=200).rows, [], runs=runs)
    assert "| Tolman-CrossMaze-v0__s2d-c1__s0 | s2d-c1 | 0 | 10 | – | 67 |" in report


def test_the_leaderboard_command_writes_the_copies_section(tmp_path: Path) -> None:
    """The CLI builds the Markdown from runs.csv's rows, copy flags included (they were computed but never
    reached ``tolman leaderboard --md``)."""
    from tolman.cli import main as cli_main

    original = fake_run(tmp_path / "runs", "dense", 0, [0.0, 0.5, 0.9])
    shutil.copytree(original, tmp_path / "runs" / "copy-of-dense")
    md = tmp_path / "out" / "leaderboard.md"
    assert cli_main(["leaderboard", str(tmp_path / "runs"), "-o", str(tmp_path / "out" / "leaderboard.csv"),
                     "--md", str(md), "--reps", "200"]) == 0
    text = md.read_text()
    assert "## Runs that are copies" in text and "copy-of-dense" in text
