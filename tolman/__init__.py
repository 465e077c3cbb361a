"""tolman: Tolman-maze cognitive-map experiments for reinforcement learning.

Importing the package registers every maze with Gymnasium, so ``gym.make("Tolman/CrossMaze-v0")`` works
after ``import tolman``. :func:`register` adds a maze from your own module (README, *Extending*).
"""

from __future__ import annotations

from pkgutil import extend_path

# tolman.mazes, .agents and .probes live beside this folder in a clone (package-dir in pyproject.toml). Imported from
# the clone's own root (`python -m pytest` there puts it first on sys.path), this folder lacks them; extend_path adds
# the installed copy (the editable install's link tree, or site-packages), where they are.
__path__ = extend_path(__path__, __name__)

from tolman.registry import env_ids, get_spec, register, register_envs, specs
from tolman.spec import EvalSplit, MazeSpec, TransitionBudget

__version__ = "0.1.0"

register_envs()

__all__ = ["EvalSplit", "MazeSpec", "TransitionBudget", "__version__", "env_ids", "get_spec", "register",
           "register_envs", "specs"]
