"""An initial action distribution for a discrete policy: the recipe's ``action_prior``.

SB3 builds the action head (``policy.action_net``) with orthogonal weights of gain 0.01 and a zero bias, so an
untrained policy acts uniformly at random whatever it sees. ``action_prior`` sets that head's bias to the log of
the given probabilities (centred), leaving the weights alone, so the untrained policy acts with those
probabilities instead and learning starts from there. Why it matters in the cross maze: a uniform walk over
forward / left / right reaches a trained goal within 5,000 steps in 0.29 of episodes, a walk that goes forward
with probability 0.7 in 0.83 (24 episodes each, ``scripts/forward_walk.py``; results/tuning-maze/README.md), so
a reward-starved learner sees several times as many goal arrivals per rollout.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch

from tolman.validation import require_discrete

__all__ = ["apply_action_prior", "check_action_prior", "parse_action_prior"]

_TOLERANCE = 1e-6


def parse_action_prior(value: Any, where: str = "action_prior") -> tuple[float, ...]:
    """``value`` as a probability vector: a list of at least two numbers, each > 0, summing to 1.

    :raises ValueError: naming ``where``.
    """
    if isinstance(value, str | bytes) or not isinstance(value, Sequence) or len(value) < 2:
        raise ValueError(f"{where} must be a list of at least two action probabilities, got {value!r}")
    probs = []
    for p in value:
        if isinstance(p, bool) or not isinstance(p, int | float) or not math.isfinite(p) or p <= 0:
            raise ValueError(f"{where}: each probability must be a number > 0, got {p!r}")
        probs.append(float(p))
    if abs(sum(probs) - 1.0) > _TOLERANCE:
        raise ValueError(f"{where}: probabilities must sum to 1, got {sum(probs):.6g}")
    return tuple(probs)


def check_action_prior(action_space: Any, probs: Sequence[float]) -> None:
    """:raises ValueError: ``action_space`` is not ``Discrete`` or has a different number of actions than ``probs``."""
    n = require_discrete("action_prior", action_space, "the prior is a probability per action")
    if len(probs) != n:
        raise ValueError(f"action_prior has {len(probs)} probabilities but the action space has {n} actions")


def apply_action_prior(policy: Any, probs: Sequence[float]) -> None:
    """Set ``policy``'s untrained action distribution to ``probs`` (by action index) through its action head's bias.

    :param policy: an SB3 actor-critic policy over a ``Discrete`` action space (``policy.action_net`` a Linear).
    :raises ValueError: see :func:`check_action_prior`.
    """
    check_action_prior(policy.action_space, probs)
    bias = policy.action_net.bias
    logits = torch.log(torch.as_tensor(probs, dtype=bias.dtype, device=bias.device))
    with torch.no_grad():
        bias.copy_(logits - logits.mean())
