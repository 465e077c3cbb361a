"""``tolman probe choice``: scripted trajectories labelled path 1/2/3 and by bearing, the exact binomial statistics,
the files and figure of a probe, and the leaderboard's map-consistent choice rate."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from conftest import SMALL
from scipy.stats import beta
from test_classic_tasks import bfs, follow, spawn_cell

from tolman.mazes.classic import ChoiceTask
from tolman.probes import choice as choice_probe

Cell = tuple[int, int]


def walk(env: gym.Env, legs: list[set[Cell] | tuple[set[Cell], set[Cell]]], seed: int = 0) -> list[np.ndarray]:
    """Reset, then walk shortest paths to each set of cells in turn (a leg ``(target, avoid)`` keeps off
    ``avoid``); the positions walked."""
    env.reset(seed=seed)
    lay = env.unwrapped.layout
    positions = [np.array(env.unwrapped.spawn_point)]
    here = spawn_cell(env)
    for leg in legs:
        target, avoid = leg if isinstance(leg, tuple) else (leg, set())
        plan = bfs(lay, here, target, avoid)
        assert plan is not None
        pos, _, terminated = follow(env, plan)
        positions += pos[1:]
        here = plan[-1]
        if terminated:
            break
    return positions


@pytest.fixture(scope="module")
def detour() -> dict[str | None, gym.Env]:
    envs = {b: gym.make("Tolman/Detour-v0", block=b, **SMALL) for b in (None, "A", "B")}
    yield envs
    for env in envs.values():
        env.close()


def cells(env: gym.Env, chars: str) -> set[Cell]:
    return set(env.unwrapped.layout.cells(chars))


def test_first_choice_rules() -> None:
    task = ChoiceTask("t", {"1": frozenset({(0, 1)}), "2": frozenset({(0, 2)})}, hub=frozenset({(0, 0)}),
                      after=frozenset({(5, 5)}), map_choice="2", response_choice="1")
    # Before the block no choice counts; coming back into the hub from an option is no choice.
    assert task.first_choice([(0, 0), (0, 1), (5, 5), (0, 1), (0, 0), (0, 2)]) == ("2", "1", True)
    assert task.first_choice([(0, 0), (0, 1), (0, 0)]) == (None, "1", False)
    assert task.first_choice([(9, 9), (0, 1), (5, 5), (0, 0), (7, 7), (0, 1)]) == ("1", "1", True)


@pytest.mark.parametrize("path", ["1", "2", "3"])
def test_open_maze_labels_each_path(detour, path: str) -> None:
    env = detour[None]
    task = env.unwrapped.choice_task()
    entry = set(task.options[path])
    positions = walk(env, [entry, cells(env, "0")])
    assert task.label_positions(env.unwrapped.layout, positions) == (path, path, True)


def test_block_a_choice_after_the_block(detour) -> None:
    env = detour["A"]
    task = env.unwrapped.choice_task()
    # Path 1 into the block, back to the choice point, then path 2 to the goal.
    positions = walk(env, [set(task.options["1"]), set(task.hub), set(task.options["2"]), cells(env, "0")])
    assert task.label_positions(env.unwrapped.layout, positions) == ("2", "1", True)
    assert (task.map_choice, task.response_choice) == ("2", "2")


@pytest.mark.parametrize("back_via, then", [("1", "3"), ("2", "3"), ("1", "2")])
def test_block_b_choice_after_the_block(detour, back_via: str, then: str) -> None:
    env = detour["B"]
    task = env.unwrapped.choice_task()
    contact = set(task.after)
    lay = env.unwrapped.layout
    # Up path 1 to block B, back to the choice point by path 1 or (reversed) path 2, then path ``then``.
    back = set(task.options[back_via]), set() if back_via == "1" else set(task.options["1"]) | set(task.hub)
    legs = [set(task.options["1"]), contact, back, set(task.hub), set(task.options[then])]
    positions = walk(env, legs)
    assert task.label_positions(lay, positions) == (then, "1", True)
    assert (task.map_choice, task.response_choice) == ("3", "2")


def test_shortcut_labels_each_bearing() -> None:
    env = gym.make("Tolman/Shortcut-v0", phase="test", **SMALL)
    try:
        task = env.unwrapped.choice_task()
        for label, arm in task.options.items():
            positions = walk(env, [set(arm)])
            assert task.label_positions(env.unwrapped.layout, positions) == (label, label, True)
    finally:
        env.close()


def test_binomial_ci_is_clopper_pearson() -> None:
    low, high = choice_probe.binomial_ci(7, 20)
    assert low == pytest.approx(beta.ppf(0.025, 7, 14)) and high == pytest.approx(beta.ppf(0.975, 8, 13))
    assert choice_probe.binomial_ci(0, 10)[0] == 0.0 and choice_probe.binomial_ci(10, 10)[1] == 1.0
    assert all(math.isnan(v) for v in choice_probe.binomial_ci(0, 0))
    assert choice_probe.p_above(9, 10, 1 / 3) < 0.001 < choice_probe.p_above(3, 10, 1 / 3)


class ScriptedActor:
    """A policy that walks shortest paths through ``legs`` (as :func:`walk`), one action per call."""

    def __init__(self, env: gym.Env, legs: list[str]) -> None:
        self.env, self.legs = env, legs

    def __call__(self, obs: Any, start: bool, info: dict) -> int:
        u = self.env.unwrapped
        if start:
            u._yaw = math.pi / 2
            here, self.plan = spawn_cell(self.env), []
            options = u.choice_task().options if hasattr(u, "choice_task") else {}
            for leg in self.legs:
                target = set(options.get(leg) or u.layout.cells(leg))
                path = bfs(u.layout, here, target)
                self.plan += [u.layout.cell_center(*c) for c in path]
                here = path[-1]
        tol = u.motion.step_length / 2 + 1e-9
        while self.plan and abs(self.plan[0][0] - u._x) <= tol and abs(self.plan[0][1] - u._y) <= tol:
            self.plan.pop(0)
        if not self.plan:
            return 1
        dx, dy = self.plan[0][0] - u._x, self.plan[0][1] - u._y
        desired = (0.0 if dx > 0 else math.pi) if abs(dx) >= abs(dy) else (math.pi / 2 if dy > 0 else -math.pi / 2)
        err = math.pi - (math.pi - (desired - u._yaw)) % (2 * math.pi)
        return 0 if abs(err) <= 1e-6 else (1 if err > 0 else 2)


class FakeRun:
    """What the probe reads of a RUN_DIR, for a scripted policy."""

    def __init__(self, tmp_path: Path) -> None:
        self.probe_dir = tmp_path / "probes"
        self.label = "scripted"

    def env_spec(self, split: str) -> tuple[str, dict]:
        return "Tolman/Detour-v0", {"block": "B"}

    def make_env(self, split: str, **overrides: Any) -> gym.Env:
        return gym.make("Tolman/Detour-v0", **{"block": "B", **SMALL, **overrides})

    def iter_load(self, steps: list[int], desc: str, progress: bool) -> Any:
        yield type("Agent", (), {"step": 100})()


def test_probe_writes_rows_summary_and_figure(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Path 1 to block (A: its contact is path 1's first cell; B: below the shared segment), back, then path 2.
    monkeypatch.setattr(choice_probe, "_actor", lambda agent, env, seed: ScriptedActor(env, ["1", "h", "2"]))
    rows, summary = choice_probe.probe(FakeRun(tmp_path), [100], episodes=3, seed=0, max_steps=400, progress=False)
    assert [r["condition"] for r in rows] == ["block=A"] * 3 + ["block=B"] * 3
    a, b = rows[0], rows[3]
    assert (a["choice"], a["map_consistent"], a["response_consistent"]) == ("2", 1, 1)
    # Under B, path 1's first cell is not the block's contact: this walk never meets block B, so no choice.
    assert (b["choice"], b["first_option"], b["armed"]) == ("none", "1", 0)
    with open(tmp_path / "probes" / "choice.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 6
    by = {(r["condition"], r["option"]): r for r in summary}
    assert by[("block=A", "map")]["share"] == 1.0 and by[("block=A", "map")]["prediction"] == "2"
    assert by[("block=A", "2")]["ci_low"] == pytest.approx(beta.ppf(0.025, 3, 1), abs=1e-6)
    assert by[("block=B", "none")]["count"] == 3 and ("block=B", "map") not in by
    assert (tmp_path / "probes" / "choice.png").stat().st_size > 1000


def test_a_sweep_runs_the_choice_probe_on_the_last_checkpoint(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from tolman.agents.sweep.probes import run_probes
    from tolman.probes import loader

    class SelectingRun(FakeRun):
        def select(self, checkpoints: str) -> list[int]:
            assert checkpoints == "last"
            return [100]

    monkeypatch.setattr(loader, "as_run", lambda run: SelectingRun(tmp_path))
    monkeypatch.setattr(choice_probe, "_actor", lambda agent, env, seed: ScriptedActor(env, ["1", "h", "2"]))
    run_probes(tmp_path, ["choice"])  # probe defaults: 20 episodes per condition
    with open(tmp_path / "probes" / "choice.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 40 and {r["step"] for r in rows} == {"100"}
    assert {r["choice"] for r in rows if r["condition"] == "block=A"} == {"2"}


def test_probe_refuses_an_env_without_a_choice() -> None:
    env = gym.make("Tolman/LatentMaze-v0", **SMALL)
    try:
        with pytest.raises(ValueError, match="blind_alley_entries"):
            choice_probe.labeller_for(env)
    finally:
        env.close()


def test_cross_maze_choice_is_the_first_arm(make_env) -> None:
    env = make_env("Tolman/CrossMaze-v0", split="eval", **SMALL)
    episodes = choice_probe.play_condition(env, ScriptedActor(env, ["1"]), "eval", 3, seed=0)
    assert [(e.goal, e.choice, e.map_choice) for e in episodes] == [(0, "1", "0"), (1, "1", "1"), (2, "1", "2")]


def test_leaderboard_reads_the_map_choice_rate(tmp_path: Path) -> None:
    from tolman.agents.leaderboard.tables import BOARD_COLUMNS, METRICS, RUN_COLUMNS, _map_choice, build_board

    assert BOARD_COLUMNS == ("env", "kwargs", "split", "recipe", "schedule", "steps", "n_runs", "n_incomplete",
                             "metric", "iqm", "mean", "ci_low", "ci_high")
    assert {"map_choice_rate", "map_choice_n"} <= set(RUN_COLUMNS) and METRICS["map_choice_rate"] == 1
    assert _map_choice(tmp_path) == {"map_choice_rate": None, "map_choice_n": None}
    (tmp_path / "probes").mkdir()
    rows = [{"step": 50, "map_consistent": 0}, {"step": 100, "map_consistent": 1},
            {"step": 100, "map_consistent": 0}, {"step": 100, "map_consistent": 1}, {"step": 100, "map_consistent": ""}]
    with open(tmp_path / "probes" / "choice.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["step", "map_consistent"])
        writer.writeheader()
        writer.writerows(rows)
    assert _map_choice(tmp_path) == {"map_choice_rate": pytest.approx(2 / 3, abs=1e-6), "map_choice_n": 3}
    runs = [{"run": f"r{s}", "status": "complete", "env": "Tolman/Detour-v0", "kwargs": "{}", "split": "block_b",
             "recipe": "default", "schedule": "sparse", "stages": "sparse", "steps": 100, "num_timesteps": 100,
             "code_version": "v", "success_rate": 0.5, "map_choice_rate": rate}
            for s, rate in enumerate([0.2, 0.6, 0.8, None])]
    board = build_board(runs, reps=200)
    (row,) = [r for r in board.rows if r["metric"] == "map_choice_rate"]
    assert row["n_runs"] == 3 and row["ci_low"] <= row["iqm"] <= row["ci_high"]
