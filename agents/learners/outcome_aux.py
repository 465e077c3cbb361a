"""An auxiliary task for the features: does this step end the episode, and how? (the recipe's ``outcome_aux``).

Why: at 150k steps no room policy uses its goal. Its critic is goal-blind too: ``V`` one step before touching the
target (+10) equals ``V`` one step before touching the other object (-1), both near the goal-blind 4.5
(``tolman probe goal-use``'s value columns), with a critic CNN of its own as well. Yet the same CNN, trained
supervised on frames of a scripted approach, tells the target from the other object at 0.99 within 2 m
(``scripts/room_discrimination.py``). The touches are about one step in 25: in the value regression their
gradient is diluted by the other 24, and PPO sees each rollout for only a few epochs. UNREAL (Jaderberg et al.
2017, "Reinforcement Learning with Unsupervised Auxiliary Tasks") met the same rarity with *reward prediction*
on a rebalanced sample: half the frames before a reward, half others.

Here, after each rollout (before its PPO epochs), a linear head on the features extractor's output (the features
both LSTMs read) is trained to classify each step as one of :data:`OUTCOMES`: the episode goes on (or hits its
time limit) for at least ``horizon`` more steps, it terminates within them in success (``info["is_success"]``), or
it terminates within them otherwise (the rooms' wrong object). ``horizon`` 4 labels the last four frames of an
approach (about 1.3 m at the rooms' 0.33 m steps), where the object is large in view; the label never reaches back
past the episode's first step. The sample is every labelled-terminating step of the rollout plus as many others
drawn at random, so the classes that matter are half of it. ``n_epochs`` gradient steps of ``coef *
cross-entropy`` on that sample, through the policy's optimiser and gradient clipping. Only the agent's own signals
are used: termination, and the success flag every episode's end already reports.

The head lives in the extractor (``CompactCNN(outcome_classes=3)``), so checkpoints save and load it like any
other weight; the trainer adds that kwarg when the recipe sets ``outcome_aux``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.policies import BaseModel
from torch import nn

from tolman.validation import is_finite_number, positive_int

__all__ = ["OUTCOMES", "OutcomeAux", "balanced_sample", "outcome_aux_update", "outcome_extractors", "outcome_labels",
           "reach_back"]

#: Class index -> what the step does to its episode (within the horizon).
OUTCOMES: tuple[str, ...] = ("continues", "success", "failure")


@dataclass(frozen=True)
class OutcomeAux:
    """The recipe's ``outcome_aux``: ``coef`` of the cross-entropy (> 0) and the ``horizon`` in steps (>= 1)."""

    coef: float = 1.0
    horizon: int = 4

    @classmethod
    def parse(cls, value: Any, where: str = "outcome_aux") -> OutcomeAux:
        """From a recipe mapping (missing keys take the defaults) or an ``OutcomeAux``.

        :raises ValueError: naming ``where`` and the key.
        """
        if isinstance(value, OutcomeAux):
            return value
        if not isinstance(value, Mapping):
            raise ValueError(f"{where} must be a mapping {{coef, horizon}}, e.g. {{coef: 1.0, horizon: 4}}, "
                             f"got {value!r}")
        unknown = sorted(set(value) - {"coef", "horizon"})
        if unknown:
            raise ValueError(f"{where}: unknown keys {unknown}; known: ['coef', 'horizon']")
        coef = value.get("coef", cls.coef)
        if not is_finite_number(coef) or coef <= 0:
            raise ValueError(f"{where}.coef must be a number > 0 (the weight of the outcome cross-entropy), "
                             f"got {coef!r}")
        return cls(coef=float(coef), horizon=positive_int(f"{where}.horizon", value.get("horizon", cls.horizon)))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def outcome_labels(infos: Sequence[Mapping[str, Any]], dones: Sequence[bool] | np.ndarray) -> np.ndarray:
    """One :data:`OUTCOMES` index per env of a vector-env step (SB3's ``dones`` and ``infos``): a done step whose
    ``info["TimeLimit.truncated"]`` is false terminated, in success when its ``info["is_success"]`` is true."""
    labels = np.zeros(len(infos), dtype=np.int64)
    for i, (info, done) in enumerate(zip(infos, dones, strict=True)):
        if done and not info.get("TimeLimit.truncated", False):
            labels[i] = 1 if info.get("is_success", False) else 2
    return labels


def reach_back(labels: np.ndarray, episode_starts: np.ndarray, horizon: int) -> np.ndarray:
    """``(n_steps, n_envs)`` step labels of terminations (at the terminating step only) spread back to the
    ``horizon - 1`` steps before each, within its episode: a step at or after an episode's first step
    (``episode_starts`` 1) keeps the label of its own episode's end."""
    out = labels.copy()
    for t, env in zip(*np.nonzero(labels), strict=True):
        for back in range(1, horizon):
            row = t - back
            if row < 0 or episode_starts[row + 1, env]:  # row + 1 began this episode: row belongs to the last one
                break
            out[row, env] = labels[t, env]
    return out


def balanced_sample(labels: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Flat indices into ``labels``: every terminating step (label > 0) and as many others drawn without
    replacement (all of them if there are fewer); empty when no step terminated."""
    flat = labels.reshape(-1)
    events = np.flatnonzero(flat > 0)
    if events.size == 0:
        return events
    others = np.flatnonzero(flat == 0)
    drawn = rng.choice(others, size=min(events.size, others.size), replace=False)
    return np.sort(np.concatenate([events, drawn]))


def outcome_extractors(policy: Any) -> list[nn.Module]:
    """The features extractors the auxiliary task trains: the shared one, or the actor's and the critic's.

    :raises ValueError: an extractor without an ``outcome_head`` (``CompactCNN(outcome_classes=3)``)."""
    if getattr(policy, "share_features_extractor", True):
        extractors = [policy.features_extractor]
    else:
        extractors = [policy.pi_features_extractor, policy.vf_features_extractor]
    for extractor in extractors:
        head = getattr(extractor, "outcome_head", None)
        if head is None or head.out_features != len(OUTCOMES):
            raise ValueError(f"outcome_aux needs a features extractor with an outcome_head of {len(OUTCOMES)} "
                             f"classes (CompactCNN(outcome_classes={len(OUTCOMES)})), got "
                             f"{type(extractor).__name__}")
    return extractors


def outcome_aux_update(policy: Any, observations: Any, labels: np.ndarray, *, coef: float, n_epochs: int,
                       max_grad_norm: float | None) -> dict[str, float]:
    """``n_epochs`` gradient steps of ``coef * cross-entropy(head(features(observations)), labels)`` through the
    policy's optimiser, summed over :func:`outcome_extractors`.

    :param observations: a batch as the rollout buffer stores it (an array, or a dict of arrays).
    :returns: the loss of the first step and the heads' accuracy before any step (on this sample, which they have
        not been trained on: each rollout brings new episodes), and the sample's size.
    """
    extractors = outcome_extractors(policy)
    obs = {k: torch.as_tensor(v, device=policy.device) for k, v in observations.items()} \
        if isinstance(observations, Mapping) else torch.as_tensor(observations, device=policy.device)
    target = torch.as_tensor(labels, dtype=torch.long, device=policy.device)
    parameters = [p for group in policy.optimizer.param_groups for p in group["params"]]
    first_loss, accuracy = float("nan"), float("nan")
    for epoch in range(n_epochs):
        loss = torch.zeros((), device=policy.device)
        correct = 0.0
        for extractor in extractors:
            logits = extractor.outcome_head(BaseModel.extract_features(policy, obs, extractor))
            loss = loss + nn.functional.cross_entropy(logits, target)
            correct += float((logits.argmax(dim=1) == target).float().mean())
        if epoch == 0:
            first_loss, accuracy = float(loss.detach()) / len(extractors), correct / len(extractors)
        policy.optimizer.zero_grad()
        (coef * loss).backward()
        if max_grad_norm is not None:
            nn.utils.clip_grad_norm_(parameters, max_grad_norm)
        policy.optimizer.step()
    return {"loss": first_loss, "accuracy": accuracy, "n": float(len(labels))}
