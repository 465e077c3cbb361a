"""Tolman's classic tests (issue #24): the detour's blocks block, the shortcut's phases, the latent maze's error
counter, and the reward-free mode ``none`` in the env, the schedule grammar and a real training run."""

from __future__ import annotations

import json
import math
from collections import deque
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from conftest import SMALL, drive
from stable_baselines3.common.callbacks import BaseCallback

from tolman.schedules import parse_schedule

Cell = tuple[int, int]


def bfs(lay: Any, start: Cell, goals: set[Cell], avoid: set[Cell] = frozenset()) -> list[Cell] | None:
    """Shortest 4-connected cell path from ``start`` to any of ``goals`` over open cells not in ``avoid``."""
    walls = lay.wall_mask()
    prev: dict[Cell, Cell | None] = {start: None}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        if cell in goals:
            path = []
            while cell is not None:
                path.append(cell)
                cell = prev[cell]
            return path[::-1]
        r, c = cell
        for nxt in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            if not walls[nxt] and nxt not in prev and nxt not in avoid:
                prev[nxt] = cell
                queue.append(nxt)
    return None


def follow(env: gym.Env, cells: list[Cell], max_steps: int = 3000) -> tuple[list[np.ndarray], dict, bool]:
    """Walk through the centres of ``cells`` with axis-aligned moves (the yaw snapped after reset, as conftest's
    ``drive``); returns the positions (reset's first), the last info and whether the episode terminated. A cell
    the agent cannot reach (a wall) stalls it until ``max_steps``."""
    u = env.unwrapped
    u._yaw = (round(u._yaw / (math.pi / 2)) % 4) * (math.pi / 2)
    waypoints = [u.layout.cell_center(*c) for c in cells]
    tol = u.motion.step_length / 2 + 1e-9
    positions = [np.array((u._x, u._y))]
    info: dict = {}
    for _ in range(max_steps):
        x, y = u._x, u._y
        while waypoints and abs(waypoints[0][0] - x) <= tol and abs(waypoints[0][1] - y) <= tol:
            waypoints.pop(0)
        if not waypoints:
            return positions, info, False
        tx, ty = waypoints[0]
        dx, dy = tx - x, ty - y
        desired = (0.0 if dx > 0 else math.pi) if abs(dx) >= abs(dy) else (math.pi / 2 if dy > 0 else -math.pi / 2)
        err = math.pi - (math.pi - (desired - u._yaw)) % (2 * math.pi)
        action = 0 if abs(err) <= 1e-6 else (1 if err > 0 else 2)
        _, _, terminated, truncated, info = env.step(action)
        positions.append(np.asarray(info["agent_pos"]))
        if terminated or truncated:
            return positions, info, terminated
    return positions, info, False


def spawn_cell(env: gym.Env) -> Cell:
    return env.unwrapped.layout.world_to_cell(*env.unwrapped.spawn_point)


def route_plan(env: gym.Env, path: str, lay: Any = None) -> list[Cell] | None:
    """Cells from the spawn to the goal through the detour's path ``path`` (the other entries avoided)."""
    u = env.unwrapped
    lay = lay or u.layout
    task = u.choice_task()
    avoid = set().union(*(cells for p, cells in task.options.items() if p != path))
    return bfs(lay, spawn_cell(env), set(lay.cells("0")), avoid)


@pytest.fixture(scope="module")
def detours() -> dict[str | None, gym.Env]:
    envs = {b: gym.make("Tolman/Detour-v0", block=b, **SMALL) for b in (None, "A", "B")}
    yield envs
    for env in envs.values():
        env.close()


# ------------------------------------------------------------------------------------------------- detour
def test_path_lengths_order(detours) -> None:
    env = detours[None]
    lengths = [len(route_plan(env, p)) for p in "123"]
    assert lengths[0] < lengths[1] < lengths[2]


@pytest.mark.parametrize("block, open_paths", [(None, "123"), ("A", "23"), ("B", "3")])
def test_each_block_blocks(detours, block: str | None, open_paths: str) -> None:
    env = detours[block]
    base = detours[None].unwrapped.layout
    for path in "123":
        plan = route_plan(env, path)
        assert (plan is not None) == (path in open_paths), (block, path)
        env.reset(seed=1)
        # Walk the open maze's plan of this path: it reaches the goal exactly when the path is open.
        _, info, terminated = follow(env, route_plan(env, path, base), max_steps=600)
        assert terminated == (path in open_paths), (block, path)
        assert bool(info.get("is_success")) == (path in open_paths)


def test_blocks_are_hidden_behind_curtains(detours) -> None:
    lay = detours[None].unwrapped.layout
    hub = lay.cells("h")[0]
    for letter in "ab":
        (r, c), = lay.cells(letter)
        between = [lay.rows[rr][c] for rr in range(r + 1, hub[0])]
        assert "C" in between, letter  # the block lies behind path 1's curtain, as seen from the choice point
    assert detours["A"].unwrapped.layout.hash != detours["B"].unwrapped.layout.hash != lay.hash


def test_block_argument_is_checked() -> None:
    with pytest.raises(ValueError, match="block"):
        gym.make("Tolman/Detour-v0", block="C")


# ------------------------------------------------------------------------------------------------- shortcut
def test_shortcut_phases() -> None:
    train = gym.make("Tolman/Shortcut-v0", **SMALL)
    test = gym.make("Tolman/Shortcut-v0", phase="test", **SMALL)
    try:
        assert list(train.unwrapped.choice_task().options) == ["+0"]
        task = test.unwrapped.choice_task()
        assert list(task.options) == ["-90", "-60", "-30", "+0", "+30", "+60", "+90"]
        assert all(abs(task.bearings[k] - int(k)) < 2 for k in task.options)
        assert (task.map_choice, task.response_choice) == ("+60", "+0") and task.chance == pytest.approx(1 / 7)
        assert abs(test.unwrapped.goal_bearing - 60.9) < 0.1
        # Training: the route reaches the goal; test: it is closed, the 60° arm is the shortcut.
        lay_train, lay_test = train.unwrapped.layout, test.unwrapped.layout
        start, goal = spawn_cell(train), set(lay_train.cells("0"))
        assert bfs(lay_train, start, goal) is not None
        route = bfs(lay_train, start, goal)
        test.reset(seed=0)
        assert not follow(test, route, max_steps=800)[2]
        shortcut = bfs(lay_test, start, goal)
        assert len(shortcut) < 0.6 * len(route)  # 21 cells against 41
        assert set(shortcut) & task.options["+60"]
        test.reset(seed=0)
        assert follow(test, shortcut)[2]
    finally:
        train.close()
        test.close()


# ------------------------------------------------------------------------------------------------- latent maze
def test_latent_error_counter_counts_a_scripted_walk_exactly() -> None:
    env = gym.make("Tolman/LatentMaze-v0", **SMALL)
    try:
        u = env.unwrapped
        lay = u.layout
        _, info = env.reset(seed=0)
        assert info["blind_alley_entries"] == 0 and info["episode_steps"] == 0
        best = bfs(lay, spawn_cell(env), set(lay.cells("0")))
        assert not set(best) & u.blind_cells  # the correct path enters no blind alley
        # Detours into blind alleys: into unit 1's twice in a row (2 entries), to the end of unit 3's (1 entry).
        plan: list[Cell] = []
        visits = {0: 2, 2: 1}
        junctions = [cell for cell in best if any((cell[0], cell[1] + d) in u.blind_cells for d in (-1, 1))]
        assert len(junctions) == 6
        for cell in best:
            plan.append(cell)
            if cell in junctions and junctions.index(cell) in visits:
                side = 1 if (cell[0], cell[1] + 1) in u.blind_cells else -1
                alley = [(cell[0], cell[1] + side), (cell[0], cell[1] + 2 * side)]
                for _ in range(visits[junctions.index(cell)]):
                    plan += [*alley, alley[0], cell]
        _, info, terminated = follow(env, plan)
        assert terminated and info["is_success"]
        assert info["blind_alley_entries"] == 3
        assert info["episode_steps"] == u._steps
    finally:
        env.close()


# ------------------------------------------------------------------------------------------------- reward-free
def test_reward_free_mode_pays_nothing_but_reports_the_task(make_env) -> None:
    env = make_env("Tolman/LatentMaze-v0", reward="none", **SMALL)
    info0, steps = drive(env, seed=0)
    assert info0["reward_mode"] == "none"
    assert steps[-1].terminated and steps[-1].info["is_success"]
    assert all(s.reward == 0.0 and s.info["shaping"] == 0.0 for s in steps)
    assert steps[-1].info["sparse_reward"] == pytest.approx(1.0 - 1e-4)
    env.unwrapped.set_reward("sparse")
    _, steps = drive(env)
    assert steps[-1].reward == pytest.approx(1.0 - 1e-4)


def test_schedule_grammar_has_none() -> None:
    assert parse_schedule("none", total_steps=100).stages == ("none",)
    sched = parse_schedule("none>sparse@40", total_steps=100)
    assert (sched.stages, sched.switch_steps, sched.is_sparse_to_dense) == (("none", "sparse"), (40,), False)
    with pytest.raises(ValueError, match="unknown stage mode"):
        parse_schedule("nothing>sparse@40", total_steps=100)


class _Rewards(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.steps: list[tuple[list[float], list[str]]] = []

    def _on_step(self) -> bool:
        self.steps.append(([float(r) for r in self.locals["rewards"]],
                           [i["reward_mode"] for i in self.locals["infos"]]))
        return True


TINY = """
"*":
  policy: CnnLstmPolicy
  n_steps: 32
  batch_size: 64
  n_epochs: 1
  policy_kwargs:
    features_extractor_class: tolman.agents.learners.networks:CompactCNN
    features_extractor_kwargs: {features_dim: 16, convs: [[8, 3, 2], [8, 3, 2]]}
    lstm_hidden_size: 16
    shared_lstm: true
    enable_critic_lstm: false
    net_arch: []
  env_kwargs: {"obs_width": 24, "obs_height": 16, "max_episode_steps": 20}
  eval: {episodes: 2}
"""


def test_reward_free_switch_is_recorded_in_a_real_run(tmp_path: Path) -> None:
    from tolman.agents.train import TrainConfig, train

    recipe = tmp_path / "tiny.yaml"
    recipe.write_text(TINY)
    rec = _Rewards()
    out = tmp_path / "run"
    cfg = TrainConfig(env_id="Tolman/LatentMaze-v0", schedule="none>sparse@96", steps=192, out=out,
                      recipe=str(recipe), n_envs=2, vec_env="dummy", eval_every=0, progress=False)
    assert train(cfg, callbacks=[rec]).status == "complete"
    m = json.loads((out / "manifest.json").read_text())
    assert m["schedule"]["stages"] == ["none", "sparse"] and m["schedule"]["switch_steps"] == [96]
    switches = m["stage_switches"]
    assert {s["env"] for s in switches} == {0, 1}
    assert all(s["mode"] == "sparse" and s["step"] >= 96 for s in switches)
    free = [r for rewards, modes in rec.steps for r, mode in zip(rewards, modes, strict=True) if mode == "none"]
    paid = [r for rewards, modes in rec.steps for r, mode in zip(rewards, modes, strict=True) if mode == "sparse"]
    assert free and all(r == 0.0 for r in free)
    assert paid and all(r != 0.0 for r in paid)  # the living penalty at least
