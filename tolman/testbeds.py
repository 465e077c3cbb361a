"""Potentials, success predicates and budgets of the paper's non-maze testbeds (tolman.wrappers.RewardSchedule).

Each potential is a plain ``(obs, info) -> float`` function, so ``tolman train --potential
tolman.testbeds:lunar_pad_distance`` names it; each success predicate is ``(obs, reward, terminated, truncated,
info) -> bool`` (``--success tolman.testbeds:terminated_with_reward``). Neither testbed is a dependency of tolman:
``pip install "tolman[box2d]"`` for LunarLander, ``"tolman[minigrid]"`` for the gridworld.

* **LunarLander-v3** (Gymnasium's, ``gymnasium[box2d]``): sparse = the env's own reward, as in the paper ("we
  utilized the environment's default rewards as the sparse reward structure"). :func:`lunar_pad_distance` is the
  paper's distance-based potential made exact: the paper grants a bonus per frame once the lander is within 0.3
  screen heights of the ground; ours is ``Φ = 50·(1 − min(d, R)/R)`` with ``d`` the Euclidean distance of the
  lander from the pad centre in the observation's coordinates (the pad is the origin; the screen is 2 units
  tall, so ``R = 0.6`` is the paper's 0.3 screen heights). It rises from 0 at ``R`` to 50 on the pad, and, being
  potential-based, pays for approaching what it takes back on leaving or at termination (Φ(terminal) = 0).
* **Testbed/MiniGrid-v0** (registered here; any MiniGrid map with a goal square, ``grid=`` kwarg, default
  ``MiniGrid-Empty-8x8-v0``): the map fully observed as a flat float vector (:class:`MiniGridVector`), with
  ``agent_pos`` and ``goal_pos`` in ``info``. :func:`minigrid_manhattan` is the paper's ``Φ = diam − ‖s − g‖₁``
  divided by ``diam`` (the interior's Manhattan diameter), so Φ ∈ [0, 1] and its shaping is on the scale of
  MiniGrid's own success reward (``1 − 0.9·steps/max_steps``).
* **CartPole-v1**: :func:`cartpole_upright`, a small potential for tests and examples.

:data:`TESTBED_BUDGETS` holds the paper's budgets (table "hyperparams") for the C1–C3 of ``s2d-cK`` schedules on
these ids; any other env under :class:`~tolman.wrappers.RewardSchedule` takes C1–C3 at
:data:`tolman.spec.DEFAULT_C_FRACTIONS` of ``--steps``.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tolman.spec import TransitionBudget

__all__ = ["LUNAR_RADIUS", "LUNAR_SCALE", "MINIGRID_ID", "TESTBED_BUDGETS", "MiniGridVector", "cartpole_upright",
           "lunar_pad_distance", "make_minigrid", "minigrid_manhattan", "terminated_with_reward", "paper_budget"]

#: The lander's shaping radius in observation units: 0.3 of the screen's height (2 units), the paper's.
LUNAR_RADIUS = 0.6
#: Φ on the pad centre; the env pays +100 for landing and −100 for a crash, so 50 is felt but does not dominate.
LUNAR_SCALE = 50.0
MINIGRID_ID = "Testbed/MiniGrid-v0"

#: The paper's budgets and C1/C2/C3 (table "hyperparams") by env id, in env steps. LunarLander's are frames = env
#: steps (1M, C at 100k/200k/400k). The paper's Gridworld counts *episodes* (25k, C at 3k/5k/7k); only their
#: fractions (12 %, 20 %, 28 %) are used, of ``--steps``, since C points always scale to the run's budget.
TESTBED_BUDGETS: dict[str, TransitionBudget] = {
    "LunarLander-v3": TransitionBudget(total_steps=1_000_000, c_points=(100_000, 200_000, 400_000)),
    MINIGRID_ID: TransitionBudget(total_steps=25_000, c_points=(3_000, 5_000, 7_000)),
}


def paper_budget(env_id: str) -> TransitionBudget | None:
    """The paper's budget of a testbed id (``module:Id`` accepted), or None (C1–C3 at the default fractions)."""
    return TESTBED_BUDGETS.get(env_id.rpartition(":")[2])


# ------------------------------------------------------------------------------------------------ potentials
def lunar_pad_distance(obs: Any, info: dict[str, Any]) -> float:
    """``Φ = LUNAR_SCALE·(1 − min(d, R)/R)``, ``d`` the lander's distance from the pad centre (``obs[0:2]``)."""
    d = math.hypot(float(obs[0]), float(obs[1]))
    return LUNAR_SCALE * (1.0 - min(d, LUNAR_RADIUS) / LUNAR_RADIUS)


def minigrid_manhattan(obs: Any, info: dict[str, Any]) -> float:
    """``Φ = 1 − ‖agent − goal‖₁ / diam`` from ``info["agent_pos"]``, ``info["goal_pos"]`` and ``info["diameter"]``
    (what :class:`MiniGridVector`, i.e. ``Testbed/MiniGrid-v0``, reports).

    :raises ValueError: ``info`` lacks them (a MiniGrid id used directly: use ``Testbed/MiniGrid-v0``).
    """
    try:
        (ax, ay), (gx, gy), diameter = info["agent_pos"], info["goal_pos"], info["diameter"]
    except KeyError:
        raise ValueError(f"minigrid_manhattan needs info['agent_pos'], ['goal_pos'] and ['diameter'] "
                         f"(env {MINIGRID_ID!r} reports them); got info keys {sorted(info)}") from None
    return 1.0 - (abs(int(ax) - int(gx)) + abs(int(ay) - int(gy))) / float(diameter)


def cartpole_upright(obs: Any, info: dict[str, Any]) -> float:
    """``Φ = 1 − |θ|/θ_max`` (θ_max = 12°, where CartPole-v1 terminates): upright is worth 1."""
    return 1.0 - min(abs(float(obs[2])) / math.radians(12), 1.0)


def terminated_with_reward(obs: Any, reward: float, terminated: bool, truncated: bool, info: dict[str, Any]) -> bool:
    """Success = the env ended the episode with a positive reward: the lander came to rest (+100, a crash or
    flying off is −100), the MiniGrid agent stepped on the goal (its only positive reward)."""
    return bool(terminated) and float(reward) > 0.0


# ------------------------------------------------------------------------------------------------ MiniGrid
class MiniGridVector(gym.ObservationWrapper):
    """A MiniGrid env fully observed as a flat float vector, with the ground truth for a distance potential.

    The observation is the whole grid's MiniGrid encoding (object, colour, state per cell; the agent drawn at its
    cell with its direction as the state), divided by 10 into [0, 1], flattened: ``Box(0, 1, (W·H·3,), float32)``.
    ``info`` adds ``agent_pos`` and ``goal_pos`` (grid ``(x, y)``) and ``diameter`` (``W + H − 4``, the interior's
    Manhattan diameter).
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        u = env.unwrapped
        self._shape = (u.width, u.height, 3)
        self.observation_space = spaces.Box(0.0, 1.0, (u.width * u.height * 3,), dtype=np.float32)
        self._goal: tuple[int, int] | None = None

    def observation(self, observation: Any) -> np.ndarray:
        from minigrid.core.constants import COLOR_TO_IDX, OBJECT_TO_IDX

        u = self.env.unwrapped
        grid = u.grid.encode()
        grid[u.agent_pos[0], u.agent_pos[1]] = (OBJECT_TO_IDX["agent"], COLOR_TO_IDX["red"], u.agent_dir)
        return (grid.astype(np.float32) / 10.0).reshape(-1)

    def _truth(self, info: dict[str, Any]) -> dict[str, Any]:
        u = self.env.unwrapped
        if self._goal is None or u.grid.get(*self._goal) is None or u.grid.get(*self._goal).type != "goal":
            goals = [(x, y) for x in range(u.width) for y in range(u.height)
                     if u.grid.get(x, y) is not None and u.grid.get(x, y).type == "goal"]
            if not goals:
                raise ValueError(f"{u.spec.id if u.spec else type(u).__name__} has no goal square for a distance "
                                 "potential")
            self._goal = goals[0]
        return {**info, "agent_pos": np.array(u.agent_pos), "goal_pos": np.array(self._goal),
                "diameter": u.width + u.height - 4}

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = super().reset(**kwargs)
        self._goal = None  # a new map may move it
        return obs, self._truth(info)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = super().step(action)
        return obs, reward, terminated, truncated, self._truth(info)


def make_minigrid(grid: str = "MiniGrid-Empty-8x8-v0", **kwargs: Any) -> gym.Env:
    """The entry point of ``Testbed/MiniGrid-v0``: ``grid`` (any MiniGrid id with a goal square) in
    :class:`MiniGridVector`. MiniGrid truncates its own episodes (``max_steps``, 4·size² for the Empty maps).

    :raises ImportError: ``minigrid`` is not installed (``pip install "tolman[minigrid]"``).
    """
    try:
        import minigrid  # noqa: F401  (registers the MiniGrid-* ids)
    except ImportError as exc:
        raise ImportError(f"{MINIGRID_ID} needs minigrid: pip install \"tolman[minigrid]\" ({exc})") from None
    return MiniGridVector(gym.make(grid, disable_env_checker=True, **kwargs))


if MINIGRID_ID not in gym.registry:
    gym.register(MINIGRID_ID, entry_point="tolman.testbeds:make_minigrid", kwargs={"grid": "MiniGrid-Empty-8x8-v0"})
