"""The front door: README Quickstart, generated docs and pictures, and the bench/gallery commands."""

from __future__ import annotations

import csv
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest
from conftest import BUILTIN_IDS

import tolman  # noqa: F401  (registers the ids)
from tolman.bench import measure_env_speed, parse_size, shortest_path_steps
from tolman.cli import main
from tolman.gallery import DOC_SECTIONS, env_class, env_docs_markdown, slug
from tolman.layout import load_layout

ROOT = Path(__file__).resolve().parents[1]


def quickstart_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Quickstart", 1)[1]
    block = re.search(r"```[a-z]*\n(.*?)```", section, re.S)
    assert block, "README Quickstart has no fenced block"
    return [line for line in block.group(1).splitlines() if line.strip()]


def test_quickstart_has_install_and_test_commands() -> None:
    commands = quickstart_commands()
    assert len(commands) == 2
    assert "pip install -c constraints.txt" in commands[0] and "tolman sweep --preset smoke" in commands[0]
    assert "tolman leaderboard" in commands[0]
    assert "pytest" in commands[1]
    ci = (ROOT / ".ci" / "run").read_text()
    assert "quickstart_line 2" in ci  # CI checks its command against the README's ...
    # ... and runs exactly that command (through its exit-code-5 wrapper)
    assert any(line.strip() in (commands[1], f"run_pytest {commands[1]}") for line in ci.splitlines())


@pytest.mark.parametrize("env_id", BUILTIN_IDS)
def test_every_maze_is_pictured_and_documented(env_id: str) -> None:
    picture = ROOT / "docs" / "mazes" / f"{slug(env_id)}.png"
    assert picture.is_file() and picture.stat().st_size > 1000
    assert f"docs/mazes/{slug(env_id)}.png" in (ROOT / "README.md").read_text()
    doc = env_class(env_id).__doc__ or ""
    positions = [doc.find(f"## {sec}") for sec in DOC_SECTIONS]
    assert all(p >= 0 for p in positions), positions
    assert positions == sorted(positions), "docstring sections out of Gymnasium's order"


def test_generated_env_docs_are_current() -> None:
    assert (ROOT / "docs" / "envs.md").read_text() == env_docs_markdown(BUILTIN_IDS), "run `tolman gallery`"


def test_parse_size() -> None:
    assert parse_size("114x64") == (114, 64)
    for bad in ("114", "0x5", "ax4", "4x4x4", "-3x4"):
        with pytest.raises(ValueError, match="--obs"):
            parse_size(bad)


def test_env_speed_row_is_consistent() -> None:
    row = measure_env_speed("Tolman/RoomSeen-v0", steps=60, size=(16, 16))
    assert row.obs == "16x16" and row.steps == 60
    assert row.env_steps_per_s > 0 and row.raw_render_per_s > 0
    assert row.step_over_render == pytest.approx(row.raw_render_per_s / row.env_steps_per_s, rel=0.02)
    assert row.vs_miniworld is None  # no MiniWorld reference at 16x16


def test_bench_envs_cli_writes_csv(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "b.csv"
    assert main(["bench", "envs", "--ids", "Tolman/RoomSeen-v0", "--steps", "40", "--obs", "42x42",
                 "--csv", str(out)]) == 0
    rows = list(csv.DictReader(out.open()))
    assert [r["env_id"] for r in rows] == ["Tolman/RoomSeen-v0"]
    assert float(rows[0]["vs_miniworld"]) == pytest.approx(float(rows[0]["env_steps_per_s"]) / 1395, rel=0.01)
    assert "Tolman/RoomSeen-v0" in capsys.readouterr().out


def test_bench_leaderboard_times_the_decisive_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "lb.csv"
    assert main(["bench", "leaderboard", "--runs", "18", "--evals", "5", "--stats", "--no-plots",
                 "--csv", str(out)]) == 0
    rows = list(csv.DictReader(out.open()))
    assert {r["runs"] for r in rows} == {"18"}
    assert rows[-1]["phase"] == "whole command with the paired and time-to-learn tables"
    assert all(float(r["seconds"]) >= 0 for r in rows)
    assert main(["bench", "leaderboard", "--runs", "18", "--evals", "0", "--csv", str(out)]) == 2
    assert "--evals" in capsys.readouterr().err


def test_cross_maze_shortest_path_matches_layout() -> None:
    # Spawn cells (row 14, y = 1.5 m) to the north goal point (row 1, y = 14.5 m) is 13 m straight ahead
    # (spawn faces north, same x). Success needs Manhattan distance < 2 m: the smallest n with
    # 13 - 0.25 n < 2 is n = 45 forward steps, no turns.
    env = gym.make("Tolman/CrossMaze-v0", obs_width=8, obs_height=8, split="eval", spawn_jitter=0.0)
    try:
        env.reset(seed=0)
        env.reset()  # eval cycles goals 0, 1, 2: the second episode is goal 1, north
        assert env.unwrapped._episode.goal_index == 1
        steps = shortest_path_steps(env)
        assert steps == 45
        for _ in range(steps):
            _, _, terminated, _, info = env.step(0)
        assert terminated and info["is_success"]
    finally:
        env.close()


@pytest.mark.parametrize(
    "argv",
    [
        ["bench", "envs", "--ids", "Tolman/Nope-v0"],
        ["bench", "envs", "--steps", "0"],
        ["bench", "envs", "--obs", "64"],
        ["bench", "horizon", "--episodes", "-1"],
        ["gallery", "--ids", "Nope"],
    ],
)
def test_bad_cli_input_is_one_line_exit_2(argv: list[str]) -> None:
    proc = subprocess.run([sys.executable, "-m", "tolman.cli", *argv], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tolman: error:"), proc.stderr


def test_bench_culling_cli(tmp_path: Path) -> None:
    out = tmp_path / "c.csv"
    assert main(["bench", "culling", "--ids", "Tolman/CrossMaze-v0", "--obs", "16x16", "--repeats", "1", "--csv",
                 str(out)]) == 0
    (row,) = list(csv.DictReader(out.open()))
    open_cells = sum(ch != "#" for line in load_layout("cross").rows for ch in line)
    assert row["obs"] == "16x16" and int(row["poses"]) == 4 * open_cells
    assert float(row["speedup"]) == pytest.approx(
        float(row["culled_frames_per_s"]) / float(row["unculled_frames_per_s"]), rel=0.01)
