"""The paper's maze figures beside ours: the data, the matching and the leaderboard's paper.csv / Markdown."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from test_leaderboard import board_grid, fake_run, read_csv

from tolman.agents.leaderboard.paper_table import PAPER_ROWS, comparison, paper_row
from tolman.cli import main as cli_main
from tolman.registry import default_env_kwargs, env_ids

PAPER_TEXT = Path(__file__).resolve().parents[2] / "shared" / "seed" / "000_317726f60c1aa0d9.txt"


def test_rows_name_registered_envs_and_every_column() -> None:
    assert [r.task for r in PAPER_ROWS] == ["Cross Maze 0", "Cross Maze 1", "Cross Maze 2", "Playroom"]
    for row in PAPER_ROWS:
        assert row.env in env_ids()
        assert set(row.perf) == {"s2d-c1", "s2d-c2", "s2d-c3", "sparse", "dense", "d2s-c1", "d2s-c2", "d2s-c3"}
    best = {r.task: max(r.perf, key=lambda s: r.perf[s][0]) for r in PAPER_ROWS}  # the table's bold cells
    assert best == {"Cross Maze 0": "s2d-c2", "Cross Maze 1": "s2d-c2", "Cross Maze 2": "s2d-c1",
                    "Playroom": "s2d-c3"}


@pytest.mark.skipif(not PAPER_TEXT.is_file(), reason="the paper's text is not beside this checkout")
def test_rows_equal_the_papers_latex_table() -> None:
    text = PAPER_TEXT.read_text()
    for row in PAPER_ROWS:
        name = "playroom maze" if row.task == "Playroom" else row.task
        line = next(x for x in text.splitlines() if x.startswith(name) and "Perf." in x)
        cells = [(float(m), float(s)) for m, s in re.findall(r"([\d.]+)\}?\\stdv\{([\d.]+)\}", line)]
        assert cells == [row.perf[s] for s in ("s2d-c1", "s2d-c2", "s2d-c3", "sparse", "dense", "d2s-c1",
                                               "d2s-c2", "d2s-c3")]


@pytest.mark.parametrize(("env", "kwargs", "split", "task"), [
    ("Tolman/CrossMaze-v0", '{"held_out_goal":0}', "eval/all", "Cross Maze 0"),
    ("Tolman/CrossMaze-v0", '{"held_out_goal":2}', "eval/all", "Cross Maze 2"),
    ("Tolman/CrossMaze-v0", "{}", "eval/all", "Cross Maze 2"),  # the env's default holds out goal 2
    ("Tolman/Playroom-v0", "{}", "eval/all", "Playroom"),
    ("Tolman/CrossMaze-v0", '{"held_out_goal":2}', "eval/held_out", None),  # the paper scores all three goals
    ("Tolman/CrossMaze-v0", '{"held_out_goal":2,"texture_seed":3}', "eval/all", None),  # another variant
    ("Tolman/CrossMaze-v0", '{"texture_seed":0}', "eval/all", "Cross Maze 2"),  # defaults spelled out
    ("Tolman/CrossMaze-v0", '{"held_out_goal":1,"texture_seed":0}', "eval/all", "Cross Maze 1"),
    ("Tolman/RoomSeen-v0", "{}", "unseen/all", None),  # no row in the table
])
def test_paper_row_matching(env: str, kwargs: str, split: str, task: str | None) -> None:
    row = paper_row(env, kwargs, split)
    assert (row.task if row else None) == task


def test_default_kwargs_come_from_the_env_constructor() -> None:
    # The matching above relies on these, read from the code rather than restated.
    assert default_env_kwargs("Tolman/CrossMaze-v0")["held_out_goal"] == 2
    assert default_env_kwargs("Tolman/RoomUnseen-v0")["wall_set"] == "unseen"  # the id's kwargs win


def test_matching_a_paper_row_needs_neither_torch_nor_sb3() -> None:
    # The leaderboard reads CSVs; matching its sections to the paper must not pay for the learner's imports.
    code = ("import sys; from tolman.agents.leaderboard.paper_table import paper_row; "
            "assert paper_row('Tolman/CrossMaze-v0', '{}', 'eval/all').task == 'Cross Maze 2'; "
            "print(sorted(m for m in ('torch', 'stable_baselines3', 'sb3_contrib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_comparison_is_in_percent_and_keeps_either_sides_schedules(tmp_path: Path) -> None:
    for seed, value in enumerate((0.3, 0.6, 0.9)):
        fake_run(tmp_path / "runs", "s2d-c1", seed, [0.0, value])
    fake_run(tmp_path / "runs", "rnd", 0, [0.0, 0.0])
    out = tmp_path / "lb" / "leaderboard.csv"
    assert cli_main(["leaderboard", str(tmp_path / "runs"), "-o", str(out), "--md", str(out.with_suffix(".md")),
                     "--reps", "200", "--goal", "all"]) == 0
    rows = {r["schedule"]: r for r in read_csv(out.with_name("paper.csv"))}
    assert set(rows) == {"s2d-c1", "s2d-c2", "s2d-c3", "sparse", "dense", "d2s-c1", "d2s-c2", "d2s-c3", "rnd"}
    mine = rows["s2d-c1"]
    assert (mine["task"], float(mine["paper_perf"]), mine["n_runs"]) == ("Cross Maze 2", 63.60, "3")
    board = {r["schedule"]: r for r in read_csv(out) if r["metric"] == "success_rate"}
    assert float(mine["iqm"]) == pytest.approx(100 * float(board["s2d-c1"]["iqm"]), abs=0.01)
    assert float(mine["ci_low"]) <= float(mine["iqm"]) <= float(mine["ci_high"])
    assert rows["sparse"]["iqm"] == "" and rows["sparse"]["n_runs"] == ""  # the paper's, not ours
    assert rows["rnd"]["paper_perf"] == "" and rows["rnd"]["iqm"] != ""  # ours, not the paper's
    md = out.with_suffix(".md").read_text()
    assert "Against the paper's Cross Maze 2 row" in md and "| s2d-c1 | 63.60 ± 0.05 | " in md
    assert "| sparse | 57.26 ± 0.03 | – | 0 |" in md


def test_comparison_sets_the_large_final_evaluation_beside_the_paper_where_runs_have_one(tmp_path: Path) -> None:
    from test_final_eval import write_final_eval

    for seed, k in enumerate((16, 24, 32)):  # success within 500 over 32 final episodes of all goals
        run = fake_run(tmp_path / "runs", "s2d-c1", seed, [0.0, 0.5])
        write_final_eval(run, 100, "all", k, 32)
    fake_run(tmp_path / "runs", "dense", 0, [0.0, 0.5])  # never probed
    out = tmp_path / "lb" / "leaderboard.csv"
    assert cli_main(["leaderboard", str(tmp_path / "runs"), "-o", str(out), "--reps", "200", "--goal", "all"]) == 0
    rows = {r["schedule"]: r for r in read_csv(out.with_name("paper.csv"))}
    board = {r["schedule"]: r for r in read_csv(out) if r["metric"] == "final_eval_success"}
    mine = rows["s2d-c1"]
    assert mine["final_eval_n_runs"] == "3" and set(board) == {"s2d-c1"}
    assert float(mine["final_eval_iqm"]) == pytest.approx(100 * float(board["s2d-c1"]["iqm"]), abs=0.01)
    assert float(mine["final_eval_ci_low"]) <= float(mine["final_eval_iqm"]) <= float(mine["final_eval_ci_high"])
    assert rows["dense"]["final_eval_iqm"] == "" and rows["dense"]["iqm"] != ""  # ours, but no final evaluation
    assert cli_main(["leaderboard", str(tmp_path / "runs"), "-o", str(out), "--md", str(out.with_suffix(".md")),
                     "--reps", "200", "--goal", "all"]) == 0
    md = out.with_suffix(".md").read_text()
    assert "| schedule | paper | ours: IQM [95 % CI] | n | final evaluation: IQM [95 % CI] | n |" in md
    assert f"| {float(mine['final_eval_iqm']):.1f} [" in md and "| dense | 57.54 ± 0.07 |" in md


def test_sections_without_a_paper_row_write_an_empty_paper_csv(tmp_path: Path) -> None:
    board_grid(tmp_path / "runs")  # judged on the held-out goal: not the paper's measure
    out = tmp_path / "lb" / "leaderboard.csv"
    out.parent.mkdir()
    out.with_name("paper.csv").write_text("task\nstale\n")
    assert cli_main(["leaderboard", str(tmp_path / "runs"), "-o", str(out), "--md", str(out.with_suffix(".md")),
                     "--reps", "200"]) == 0
    assert read_csv(out.with_name("paper.csv")) == []
    assert "Against the paper" not in out.with_suffix(".md").read_text()
    assert comparison([]) == []
