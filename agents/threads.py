"""Torch intra-op threads per phase: one while env workers step, all cores while they idle in ``train()``.

Why: during rollouts the :class:`~stable_baselines3.common.vec_env.SubprocVecEnv` workers render on the other
cores, and intra-op threads would spin against them (the trainer's ``TrainConfig.torch_threads`` note: 105 ->
9 steps/s on 2 cores). During ``model.train()`` the workers wait on their pipes, so the update can use every core
(issue 12: one 8 x 128 CrossMaze update took 1.6 s on 1 thread and 1.1 s on 2).
"""

from __future__ import annotations

from typing import Any

import torch
from stable_baselines3.common.callbacks import BaseCallback

from tolman.agents.envs import cpu_count

__all__ = ["ALL_CORES", "ThreadSwitch", "resolve_threads"]

#: Recipe value meaning "every core this process may use" (the affinity mask).
ALL_CORES = "all"


def resolve_threads(value: Any, name: str = "threads") -> int:
    """``"all"`` -> :func:`~tolman.agents.envs.cpu_count`; a positive int -> itself.

    :raises ValueError: anything else, naming ``name``.
    """
    if value == ALL_CORES:
        return cpu_count()
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive int or {ALL_CORES!r}, got {value!r}")
    return value


class ThreadSwitch(BaseCallback):
    """Set torch's intra-op threads to ``rollout_threads`` at each rollout's start and to ``update_threads`` at its
    end (``train()`` follows); restore the previous count when ``learn()`` ends.

    :param rollout_threads: threads while collecting rollouts (and evaluating from rollout callbacks).
    :param update_threads: threads in ``train()``; ``None`` or ``"all"`` for every core of the affinity mask.
    """

    def __init__(self, rollout_threads: int | str = 1, update_threads: int | str | None = ALL_CORES) -> None:
        super().__init__()
        self.rollout_threads = resolve_threads(rollout_threads, "rollout_threads")
        self.update_threads = resolve_threads(ALL_CORES if update_threads is None else update_threads,
                                              "update_threads")
        self._before: int | None = None
        self._seen = {"rollout_threads": self.rollout_threads, "update_threads": self.update_threads}

    @property
    def used(self) -> dict[str, int]:
        """``{"rollout_threads": R, "update_threads": U}`` as torch reported them after each switch (before the
        first switch: the configured counts), for the run manifest."""
        return dict(self._seen)

    def _switch(self, phase: str, n: int) -> None:
        torch.set_num_threads(n)
        self._seen[phase] = torch.get_num_threads()

    def _on_training_start(self) -> None:
        self._before = torch.get_num_threads()
        self._switch("rollout_threads", self.rollout_threads)

    def _on_rollout_start(self) -> None:
        self._switch("rollout_threads", self.rollout_threads)

    def _on_rollout_end(self) -> None:
        self._switch("update_threads", self.update_threads)

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        if self._before is not None:
            torch.set_num_threads(self._before)
