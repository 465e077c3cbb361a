"""Shared fixtures and helpers of the environment tests.

* ``make_env``: a factory fixture around ``gym.make`` that closes every env it made.
* :data:`SMALL`: small observation kwargs for tests that don't need the default sizes.
* :func:`drive`: walks the agent to its goal through the public ``step`` API (a BFS over free grid cells for the
  90° mazes, pursuit of the goal point for the rooms), so episode-end and PBRS tests see real trajectories.
* :func:`teleport`: moves the agent by the env internals, keeping the stored potential consistent.

* The **user maze** of the README's *Extending → A maze* recipe: both of its code blocks are copied into a temp
  folder put on ``sys.path`` and imported here, so ``User/MyMaze-v0`` is registered from outside the package and
  :data:`ENV_IDS` (every registered id) runs it through every parametrized env test; :data:`BUILTIN_IDS` are the
  package's own.

Test modules import the helpers with ``from conftest import ...`` (pytest puts ``tests/`` on ``sys.path``).
"""

from __future__ import annotations

import atexit
import importlib
import math
import re
import shutil
import sys
import tempfile
import textwrap
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import tolman  # noqa: F401  (registers the ids)
from tolman.registry import BUILTIN_SPECS, env_ids

ROOT = Path(__file__).resolve().parents[1]
USER_MODULE = "mymaze"
USER_ID = "User/MyMaze-v0"


def readme_user_maze() -> tuple[str, str]:
    """(layout text, module source) of the README's *Extending → A maze* recipe."""
    section = (ROOT / "README.md").read_text().split("## Extending", 1)[1]
    layout = re.search(r"```text\n(.*?)```", section, re.S)
    module = re.search(r"```python\n(.*?)```", section, re.S)
    assert layout and module, "README's Extending section lost its layout or module block"
    return textwrap.dedent(layout.group(1)), textwrap.dedent(module.group(1))


def _install_user_maze() -> Path:
    folder = Path(tempfile.mkdtemp(prefix="tolman-user-maze-"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    layout, module = readme_user_maze()
    (folder / f"{USER_MODULE}.txt").write_text(layout)
    (folder / f"{USER_MODULE}.py").write_text(module)
    sys.path.insert(0, str(folder))
    importlib.import_module(USER_MODULE)
    return folder


#: The temp folder holding the user maze (put it on PYTHONPATH for subprocesses).
USER_DIR = _install_user_maze()
BUILTIN_IDS = [spec.id for spec in BUILTIN_SPECS]
#: Every registered id: the built-ins and the user maze.
ENV_IDS = env_ids()
#: A tiny MLP-LSTM recipe for :class:`tolman.testing.FakeMazeEnv`'s vector observations: the pipeline, not
#: learning, is under test (train, run-integrity and sweep tests).
FAKE_LSTM_RECIPE = """
"*":
  policy: MlpLstmPolicy
  n_steps: 32
  batch_size: 64
  n_epochs: 1
  gamma: 0.9
  policy_kwargs: {lstm_hidden_size: 8, shared_lstm: true, enable_critic_lstm: false, net_arch: []}
  eval: {episodes: 2}
"""
#: Small observations: fast, and still larger than every maze's features need for the checks here.
SMALL: dict[str, int] = {"obs_width": 24, "obs_height": 16}


@pytest.fixture
def one_torch_thread() -> Iterator[None]:
    """torch on one intra-op thread for the test, restored after (learner tests compare runs bit for bit)."""
    import torch  # here, not at the top: most tests never load torch

    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture
def make_env() -> Iterator[Callable[..., gym.Env]]:
    """``make_env(env_id, **kwargs)``: ``gym.make`` whose envs are closed at teardown."""
    envs: list[gym.Env] = []

    def make(env_id: str, **kwargs: Any) -> gym.Env:
        env = gym.make(env_id, **kwargs)
        envs.append(env)
        return env

    yield make
    for env in envs:
        env.close()


def image(obs: Any) -> np.ndarray:
    """The image part of an observation (the rooms' observations are dicts)."""
    return obs["image"] if isinstance(obs, dict) else obs


def teleport(env: gym.Env, x: float, y: float, yaw: float | None = None) -> None:
    """Move the agent; Φ is re-read at the new pose, as if the episode had started there."""
    u = env.unwrapped
    u._x, u._y = float(x), float(y)
    if yaw is not None:
        u._yaw = float(yaw) % (2 * math.pi)
    u._phi = u.potential()


@dataclass
class Step:
    action: int
    reward: float
    terminated: bool
    truncated: bool
    info: dict[str, Any]


def _wrap(angle: float) -> float:
    """Angle in (-π, π]."""
    return math.pi - (math.pi - angle) % (2 * math.pi)


def _grid_plan(u: Any) -> list[tuple[float, float]]:
    """Cell centres of a shortest 4-connected path from the agent's cell to a cell that ends the episode with
    success, avoiding walls and every cell holding an obstacle."""
    lay = u.layout
    blocked = lay.wall_mask().copy()
    for ox, oy, _ in u.motion.obstacles:
        blocked[lay.world_to_cell(ox, oy)] = True
    start = lay.world_to_cell(u._x, u._y)
    prev: dict[tuple[int, int], tuple[int, int] | None] = {start: None}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        _, terminated, success = u._task(*lay.cell_center(*cell))
        if terminated and success:
            path = []
            while cell is not None:
                path.append(lay.cell_center(*cell))
                cell = prev[cell]
            return path[::-1]
        r, c = cell
        for nxt in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            if not blocked[nxt] and nxt not in prev:
                prev[nxt] = cell
                queue.append(nxt)
    raise AssertionError("no free path from the agent to the goal")


def drive(env: gym.Env, seed: int | None = None, *, reset: bool = True,
          stop: Callable[[dict[str, Any]], bool] | None = None) -> tuple[dict[str, Any] | None, list[Step]]:
    """Reset (optionally) and walk towards the goal until the episode ends or ``stop(info)`` holds.

    The 90° mazes follow a BFS path through cell centres with axis-aligned moves; their yaw is snapped to an
    axis after reset (Φ does not depend on yaw). The rooms, with 14° turns and no obstacles, turn towards the
    target point and walk. Returns the reset info (None without reset) and every step taken.
    """
    u = env.unwrapped
    info0 = None
    if reset:
        _, info0 = env.reset(seed=seed)
    grid = math.isclose(u.motion.turn, math.pi / 2)
    if grid:
        u._yaw = (round(u._yaw / (math.pi / 2)) % 4) * (math.pi / 2)
        waypoints = _grid_plan(u)
    tol = u.motion.step_length / 2 + 1e-9
    steps: list[Step] = []
    for _ in range(5000):
        x, y = u._x, u._y
        if grid:
            while waypoints and abs(waypoints[0][0] - x) <= tol and abs(waypoints[0][1] - y) <= tol:
                waypoints.pop(0)
            tx, ty = waypoints[0] if waypoints else u._episode.goal_xy
            dx, dy = tx - x, ty - y
            desired = (0.0 if dx > 0 else math.pi) if abs(dx) >= abs(dy) else (math.pi / 2 if dy > 0 else -math.pi / 2)
            err, slack = _wrap(desired - u._yaw), 1e-6
        else:
            gx, gy = u._episode.goal_xy
            err, slack = _wrap(math.atan2(gy - y, gx - x) - u._yaw), u.motion.turn / 2
        action = 0 if abs(err) <= slack else (1 if err > 0 else 2)
        _, reward, terminated, truncated, info = env.step(action)
        steps.append(Step(action, float(reward), terminated, truncated, info))
        if terminated or truncated or (stop is not None and stop(info)):
            return info0, steps
    raise AssertionError("drive did not end the episode")
