"""A floor under every action's probability: the recipe's ``action_floor``, a policy that mixes in a uniform walk.

With ``action_floor: e`` the policy acts from ``(1 - e) * softmax(logits) + e / n`` over its ``n`` discrete actions:
every action keeps a probability of at least ``e / n`` in every state, whatever the network learns. Rollouts,
the PPO update's log-probabilities and entropy, and evaluation all use this one distribution, so training stays
on-policy and a checkpoint evaluates as it trained; the argmax (``deterministic=True``) is the network's.

Why: without an entropy bonus (candidate H, results/tuning-maze/README.md) and with a bonus of 0.01 paid only below
0.5 nats (candidate I), the maze policies became near-deterministic (mean entropy 0.03 nats, an action at
p > 0.99), and a near-deterministic policy that is stuck stays stuck: in the cross maze it kept to one arm with the
goal in the other (3 of 8 H runs), in the playroom it stopped reaching the toys (H and I at seed 0: success 1.0 at
25k, 0.17-0.33 by 75-100k, goal arrivals stalled). A soft bonus cannot hold such a state: the entropy's gradient
vanishes as one action's probability goes to 1, the policy gradient's does not. The mixture is a hard floor (the
mixed entropy of 3 actions is at least 0.29 nats at ``e = 0.1``) that costs a learned policy a few steps per episode.

The floor is part of the policy class (``Floor*`` subclasses of SB3's and sb3-contrib's policies, with the keyword
``action_floor``), so a saved model loads with it: ``tolman evaluate`` and the probes see the policy that trained.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from sb3_contrib.common.recurrent.policies import (
    RecurrentActorCriticCnnPolicy,
    RecurrentActorCriticPolicy,
    RecurrentMultiInputActorCriticPolicy,
)
from stable_baselines3.common.distributions import CategoricalDistribution
from stable_baselines3.common.policies import ActorCriticCnnPolicy, ActorCriticPolicy, MultiInputActorCriticPolicy

from tolman.validation import is_finite_number, require_discrete

__all__ = ["FloorCnnLstmPolicy", "FloorCnnPolicy", "FloorMlpLstmPolicy", "FloorMlpPolicy", "FloorMultiInputLstmPolicy",
           "FloorMultiInputPolicy", "check_action_floor", "floored_policy_class", "mix_logits", "parse_action_floor"]


def parse_action_floor(value: Any, where: str = "action_floor") -> float:
    """``value`` as the mixed-in uniform share: a number with ``0 < value < 1``.

    :raises ValueError: naming ``where``.
    """
    if not is_finite_number(value) or not 0 < value < 1:
        raise ValueError(f"{where} must be the uniform share mixed into the policy, a number in (0, 1) such as 0.1, "
                         f"got {value!r}")
    return float(value)


def check_action_floor(action_space: Any) -> None:
    """:raises ValueError: ``action_space`` is not ``Discrete`` (the floor mixes a categorical distribution)."""
    require_discrete("action_floor", action_space, "the floor mixes a categorical distribution")


def mix_logits(logits: torch.Tensor, floor: float) -> torch.Tensor:
    """Log-probabilities of ``(1 - floor) * softmax(logits) + floor / n`` over the last axis (``n`` its size)."""
    log_probs = torch.log_softmax(logits, dim=-1)
    uniform = torch.full_like(log_probs, math.log(floor / logits.shape[-1]))
    return torch.logaddexp(log_probs + math.log1p(-floor), uniform)


class _ActionFloor:
    """Mixin over an SB3 actor-critic policy: its categorical action distribution mixed with a uniform one."""

    action_floor: float

    def __init__(self, *args: Any, action_floor: float = 0.1, **kwargs: Any) -> None:
        floor = parse_action_floor(action_floor)
        super().__init__(*args, **kwargs)
        check_action_floor(self.action_space)  # type: ignore[attr-defined]
        self.action_floor = floor

    def _get_constructor_parameters(self) -> dict[str, Any]:
        # What SB3 saves to rebuild the policy: the floor comes back with a loaded model.
        return {**super()._get_constructor_parameters(), "action_floor": self.action_floor}  # type: ignore[misc]

    def _get_action_dist_from_latent(self, latent_pi: torch.Tensor) -> Any:
        dist = super()._get_action_dist_from_latent(latent_pi)  # type: ignore[misc]
        if not isinstance(dist, CategoricalDistribution):  # check_action_floor keeps other spaces out
            raise TypeError(f"action_floor needs a categorical distribution, got {type(dist).__name__}")
        return dist.proba_distribution(action_logits=mix_logits(dist.distribution.logits, self.action_floor))


def _floored(base: type, name: str) -> type:
    # Module-level classes with their own names, so a saved model's policy class pickles by reference.
    return type(name, (_ActionFloor, base), {"__module__": __name__, "__qualname__": name,
                                             "__doc__": f"{base.__name__} with ``action_floor`` (see the module)."})


FloorMlpLstmPolicy = _floored(RecurrentActorCriticPolicy, "FloorMlpLstmPolicy")
FloorCnnLstmPolicy = _floored(RecurrentActorCriticCnnPolicy, "FloorCnnLstmPolicy")
FloorMultiInputLstmPolicy = _floored(RecurrentMultiInputActorCriticPolicy, "FloorMultiInputLstmPolicy")
FloorMlpPolicy = _floored(ActorCriticPolicy, "FloorMlpPolicy")
FloorCnnPolicy = _floored(ActorCriticCnnPolicy, "FloorCnnPolicy")
FloorMultiInputPolicy = _floored(MultiInputActorCriticPolicy, "FloorMultiInputPolicy")

_FLOORED: dict[str, type] = {
    "MlpLstmPolicy": FloorMlpLstmPolicy, "CnnLstmPolicy": FloorCnnLstmPolicy,
    "MultiInputLstmPolicy": FloorMultiInputLstmPolicy, "MlpPolicy": FloorMlpPolicy, "CnnPolicy": FloorCnnPolicy,
    "MultiInputPolicy": FloorMultiInputPolicy,
}


def floored_policy_class(policy: str) -> type:
    """The ``Floor*`` class of an SB3 / sb3-contrib policy name (``CnnLstmPolicy`` -> :data:`FloorCnnLstmPolicy`).

    :raises ValueError: a policy name without a floored class.
    """
    try:
        return _FLOORED[policy]
    except KeyError:
        known = ", ".join(_FLOORED)
        raise ValueError(f"action_floor: policy {policy!r} has no floored class; known: {known}") from None
