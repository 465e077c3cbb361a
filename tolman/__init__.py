"""tolman: Tolman-maze cognitive-map experiments for reinforcement learning.

Importing the package registers every maze with Gymnasium, so ``gym.make("Tolman/CrossMaze-v0")`` works
after ``import tolman``. :func:`register` adds a maze from your own module (README, *Extending*).
"""

from __future__ import annotations

from tolman.registry import env_ids, get_spec, register, register_envs, specs
from tolman.spec import EvalSplit, MazeSpec, TransitionBudget

__version__ = "0.1.0"

register_envs()

__all__ = ["EvalSplit", "MazeSpec", "TransitionBudget", "__version__", "env_ids", "get_spec", "register",
           "register_envs", "specs"]
