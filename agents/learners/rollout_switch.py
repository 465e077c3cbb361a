"""Shorter rollouts from a step on: the recipe key ``rollout_switch: {at: 50000, n_steps: 32}``.

Why: on the rooms, 32-step rollouts (twice the updates per env step of the 64-step default) lifted Only Dense at
all four seeds tried, but one Only Sparse run collapsed at 15k, while touches were still rare
(results/tuning-maze/README.md, "K-room-auxr-n32"). Switching the rollout length once the policy touches objects
keeps the early, fragile phase on long rollouts and gives the later phase the extra updates.

The switch lands at the first rollout boundary at or after ``at`` (the learner's ``num_timesteps`` after that
rollout's update), where no collected data is pending; the step it actually landed at is kept on the learner
(``rollout_switched_at``, saved with every checkpoint) and recorded in the manifest. ``n_steps`` must divide the
section's ``n_steps``, so that every rollout boundary after the switch is a multiple of the shorter rollout and a
run ends at the first boundary >= its budget, resumed or not (:func:`budget_with_switch`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from tolman.agents.train.config import budget_timesteps
from tolman.validation import positive_int

__all__ = ["RolloutSwitch", "budget_with_switch"]


@dataclass(frozen=True)
class RolloutSwitch:
    """From the first rollout boundary ``>= at`` (global env steps) on, rollouts of ``n_steps`` steps per env."""

    at: int
    n_steps: int

    @classmethod
    def parse(cls, value: Any, where: str = "rollout_switch", *, base_n_steps: int | None = None) -> RolloutSwitch:
        """From a recipe mapping ``{at, n_steps}`` (or a ``RolloutSwitch``); ``base_n_steps`` is the section's own
        ``n_steps``, which the new one must divide and be smaller than.

        :raises ValueError: naming ``where`` and the key.
        """
        if isinstance(value, RolloutSwitch):
            switch = value
        else:
            if not isinstance(value, Mapping) or sorted(value) != ["at", "n_steps"]:
                raise ValueError(f"{where} must be a mapping with exactly the keys at and n_steps, e.g. "
                                 f"{{at: 50000, n_steps: 32}}, got {value!r}")
            switch = cls(at=positive_int(f"{where}.at", value["at"]),
                         n_steps=positive_int(f"{where}.n_steps", value["n_steps"]))
        if base_n_steps is not None and (switch.n_steps >= base_n_steps or base_n_steps % switch.n_steps):
            raise ValueError(f"{where}.n_steps must be smaller than the section's n_steps ({base_n_steps}) and "
                             f"divide it, so every later rollout boundary stays on the budget's grid; got "
                             f"{switch.n_steps}")
        return switch

    def to_dict(self) -> dict[str, int]:
        return {"at": self.at, "n_steps": self.n_steps}

    def landing_step(self, rollout: int) -> int:
        """The global step the switch lands at when rollouts before it are ``rollout`` env steps (all envs)."""
        return budget_timesteps(self.at, rollout)


def budget_with_switch(steps: int, rollout: int, switch: RolloutSwitch | None, n_envs: int) -> int:
    """The ``num_timesteps`` a run of budget ``steps`` ends at: the first rollout boundary ``>= steps``, counting
    the shorter rollouts after a switch that lands before ``steps`` (``rollout``: the first rollouts' env steps)."""
    if switch is not None and switch.landing_step(rollout) < steps:
        rollout = switch.n_steps * int(n_envs)
    return budget_timesteps(steps, rollout)
