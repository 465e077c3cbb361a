"""A one-sided entropy bonus: the recipe's ``entropy_floor``, in nats.

PPO's entropy bonus ``ent_coef * mean(H(s))`` pushes every state's entropy up, at every update. In a rollout
without reward it is the one gradient with a consistent sign, and Adam divides each gradient by its own running
scale, so even ``ent_coef = 0.001`` moves the action head at the full learning rate: in the cross maze it undid
the forward ``action_prior`` (entropy 0.82 back to ln 3 = 1.10 by 100k steps; results/tuning-maze/README.md). With
no bonus at all (candidate H), the policy keeps the prior but can commit to one arm for good: nothing makes it try
the other once its entropy in the empty arm has fallen.

With ``entropy_floor: f`` the bonus becomes ``ent_coef * mean(min(H(s), f))``: a state whose entropy is above ``f``
gets no entropy gradient, one below it gets the usual one. The floor keeps some exploration in every state and
leaves a prior (or a learned policy) above it alone.

How: the policy's ``evaluate_actions`` (used only by the PPO update) returns ``min(H, f) + (H - min(H, f))`` with
the second term detached. Its value is the true entropy, so sb3's ``train/entropy_loss`` still logs ``-mean(H)``
over the real (unpadded) steps, while its gradient is that of ``min(H, f)``. It is an attribute of the live
policy, not of the saved model: the trainer installs it on every fresh or resumed model from the run's recipe.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from tolman.validation import discrete_action_count, is_finite_number

__all__ = ["check_entropy_floor", "floored_entropy", "install_entropy_floor", "parse_entropy_floor"]


def parse_entropy_floor(value: Any, where: str = "entropy_floor") -> float:
    """``value`` as a floor in nats: a finite number > 0.

    :raises ValueError: naming ``where``.
    """
    if not is_finite_number(value) or value <= 0:
        raise ValueError(f"{where} must be a number of nats > 0 (e.g. 0.5), got {value!r}")
    return float(value)


def check_entropy_floor(action_space: Any, floor: float) -> None:
    """:raises ValueError: ``action_space`` is ``Discrete(n)`` and ``floor >= ln n``, the largest entropy any policy
    over it has, so the floor would never bind and the bonus would be PPO's own: set ``entropy_floor: null``."""
    n = discrete_action_count(action_space)
    if n is not None and floor >= math.log(n):
        raise ValueError(f"entropy_floor {floor:g} is at least ln {n} = {math.log(n):.4g}, the largest "
                         "entropy of a policy over this action space, so it never binds; use entropy_floor: null")


def floored_entropy(entropy: torch.Tensor, floor: float) -> torch.Tensor:
    """``entropy``'s values with the gradient of ``min(entropy, floor)`` (zero where ``entropy > floor``)."""
    below = torch.clamp(entropy, max=floor)
    return below + (entropy - below).detach()


def install_entropy_floor(policy: Any, floor: float) -> None:
    """Make ``policy.evaluate_actions`` return :func:`floored_entropy` (an instance attribute; idempotent).

    :param policy: an SB3 / sb3-contrib actor-critic policy whose ``evaluate_actions`` returns ``(values,
        log_prob, entropy)``, entropy per sample.
    """
    stock = getattr(policy, "_evaluate_actions_unfloored", None) or policy.evaluate_actions

    def evaluate_actions(*args: Any, **kwargs: Any) -> tuple[Any, Any, Any]:
        values, log_prob, entropy = stock(*args, **kwargs)
        return values, log_prob, (None if entropy is None else floored_entropy(entropy, floor))

    policy._evaluate_actions_unfloored = stock
    policy.evaluate_actions = evaluate_actions
    policy.entropy_floor = floor
