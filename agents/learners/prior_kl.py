"""A pull toward the action prior: the recipe's ``prior_kl``, a coefficient on ``KL(pi(.|s) || prior)``.

A reward-starved cross-maze run (candidate I, dense seed 1; results/tuning-maze/README.md) saw its last goal at
124k steps and none in the 126k after: its policy had left the forward-biased ``action_prior`` (0.82 nats) for a
walk at 0.47 nats that reached nothing. In a rollout without reward the advantages are the critic's noise, and
normalised per minibatch they move the policy at full size in no useful direction; nothing brought it back. An
entropy bonus is no restoring force: two-sided it pushes every state to the uniform walk (which reaches a goal
within 5,000 steps in 0.29 of episodes, the prior's walk in 0.83), one-sided (``entropy_floor``) it does not act
above the floor.

With ``prior_kl: beta`` the loss gains ``beta * mean(KL(pi(.|s) || p))``, ``p`` the recipe's ``action_prior``
(uniform without one). Its gradient is zero at the prior and grows with the distance from it, so a starved policy
drifts back to the walk that finds the goals, while a rollout with reward outweighs it: the regularised optimum of a
state whose best action has advantage ``A`` above the others is ``pi ∝ p * exp(A / beta)``.

How: the policy's ``evaluate_actions`` (used only by the PPO update, which adds ``-ent_coef * mean(entropy)`` to its
loss) returns ``entropy - (beta / ent_coef) * (KL - KL.detach())``: the value is the entropy it had (sb3's
``train/entropy_loss`` still logs it), the gradient gains ``beta * grad mean(KL)``. So it needs ``ent_coef > 0``.
Like ``entropy_floor`` (which it composes with) it is a patch of the live policy, installed by the trainer on every
fresh or resumed model from the run's recipe.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch

from tolman.validation import is_finite_number, require_discrete

__all__ = ["check_prior_kl", "install_prior_kl", "parse_prior_kl", "prior_kl_divergence"]


def parse_prior_kl(value: Any, where: str = "prior_kl") -> float:
    """``value`` as the KL coefficient: a finite number > 0.

    :raises ValueError: naming ``where``.
    """
    if not is_finite_number(value) or value <= 0:
        raise ValueError(f"{where} must be a number > 0 (the coefficient on KL to the action prior, e.g. 0.03), "
                         f"got {value!r}")
    return float(value)


def check_prior_kl(action_space: Any) -> int:
    """``n`` of a ``Discrete(n)`` ``action_space``; :raises ValueError: any other space (the prior is a probability
    per action)."""
    return require_discrete("prior_kl", action_space, "the prior is a probability per action")


def prior_kl_divergence(log_probs: torch.Tensor, log_prior: torch.Tensor) -> torch.Tensor:
    """``KL(pi || p)`` per row of ``log_probs`` (normalised log-probabilities, ``(batch, n)``) against ``log_prior``
    (``(n,)``), in nats."""
    return (log_probs.exp() * (log_probs - log_prior)).sum(dim=-1)


def install_prior_kl(policy: Any, coef: float, ent_coef: float, prior: Sequence[float] | None = None) -> None:
    """Add ``coef * mean(KL(pi || prior))`` to the PPO loss of ``policy`` through its ``evaluate_actions``
    (instance attributes; installing again replaces the previous pull).

    :param policy: an SB3 / sb3-contrib actor-critic policy over ``Discrete(n)`` whose ``evaluate_actions`` calls
        ``_get_action_dist_from_latent`` once and returns ``(values, log_prob, entropy)``, entropy per sample.
    :param coef: the KL coefficient (the recipe's ``prior_kl``).
    :param ent_coef: the learner's entropy coefficient, > 0: the loss weighs the returned entropy by it.
    :param prior: the prior's probabilities by action index; ``None`` for uniform.
    :raises ValueError: ``ent_coef <= 0``, a non-Discrete space, or a prior of the wrong length.
    """
    if not ent_coef > 0:
        raise ValueError(f"prior_kl needs ent_coef > 0 (the loss term it rides on), got {ent_coef!r}")
    n = check_prior_kl(policy.action_space)
    probs = [1.0 / n] * n if prior is None else [float(p) for p in prior]
    if len(probs) != n:
        raise ValueError(f"prior_kl: the prior has {len(probs)} probabilities but the action space has {n} actions")
    log_prior = torch.log(torch.as_tensor(probs, dtype=torch.float32))
    scale = coef / ent_coef
    stock_evaluate = getattr(policy, "_evaluate_actions_before_prior_kl", None) or policy.evaluate_actions
    stock_dist = getattr(policy, "_action_dist_before_prior_kl", None) or policy._get_action_dist_from_latent
    captured: list[Any] = []

    def action_dist(latent_pi: torch.Tensor) -> Any:
        dist = stock_dist(latent_pi)
        if captured:  # only inside evaluate_actions: rollouts build distributions too
            captured[0] = dist
        return dist

    def evaluate_actions(*args: Any, **kwargs: Any) -> tuple[Any, Any, Any]:
        captured[:] = [None]
        try:
            values, log_prob, entropy = stock_evaluate(*args, **kwargs)
            dist = captured[0]
        finally:
            captured.clear()
        if dist is None or entropy is None:
            raise RuntimeError("prior_kl: evaluate_actions built no action distribution to compare with the prior")
        log_probs = dist.distribution.logits  # torch's Categorical keeps them normalised
        kl = prior_kl_divergence(log_probs, log_prior.to(log_probs.device, log_probs.dtype))
        return values, log_prob, entropy - scale * (kl - kl.detach())

    policy._evaluate_actions_before_prior_kl = stock_evaluate
    policy._action_dist_before_prior_kl = stock_dist
    policy._get_action_dist_from_latent = action_dist
    policy.evaluate_actions = evaluate_actions
    policy.prior_kl = coef
