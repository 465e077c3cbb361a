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
drawn at random, so the classes that matter are half of it. ``n_epochs`` (or ``steps``) gradient steps of ``coef *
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
from stable_baselines3.common.utils import obs_as_tensor
from torch import nn

from tolman.validation import is_finite_number, positive_int

__all__ = ["OUTCOMES", "OutcomeAux", "OutcomeReplay", "balanced_sample", "outcome_aux_update", "outcome_extractors",
           "outcome_labels", "outcome_loss", "reach_back"]

#: Class index -> what the step does to its episode (within the horizon).
OUTCOMES: tuple[str, ...] = ("continues", "success", "failure")


@dataclass(frozen=True)
class OutcomeAux:
    """The recipe's ``outcome_aux``: ``coef`` of the cross-entropy (> 0), the ``horizon`` in steps (>= 1),
    ``replay``: 0 trains on each rollout's own sample only; ``N > 0`` keeps the last ``N`` ending steps and ``N``
    others in memory and trains every gradient step on ``batch`` frames drawn from them, half of each (UNREAL's
    replayed reward prediction: early in training a rollout holds a handful of touches), and ``steps``: gradient
    steps per rollout (``None``: the learner's ``n_epochs``). With a replay, more steps than epochs are cheap (a
    batch of frames through the CNN only) and not confined to one rollout's few touches."""

    coef: float = 1.0
    horizon: int = 4
    replay: int = 0
    batch: int = 256
    steps: int | None = None

    @classmethod
    def parse(cls, value: Any, where: str = "outcome_aux") -> OutcomeAux:
        """From a recipe mapping (missing keys take the defaults) or an ``OutcomeAux``.

        :raises ValueError: naming ``where`` and the key.
        """
        if isinstance(value, OutcomeAux):
            return value
        keys = ["batch", "coef", "horizon", "replay", "steps"]
        if not isinstance(value, Mapping):
            raise ValueError(f"{where} must be a mapping {{coef, horizon, replay, batch, steps}}, e.g. {{coef: 1.0, "
                             f"horizon: 4}}, got {value!r}")
        unknown = sorted(set(value) - set(keys))
        if unknown:
            raise ValueError(f"{where}: unknown keys {unknown}; known: {keys}")
        coef = value.get("coef", cls.coef)
        if not is_finite_number(coef) or coef <= 0:
            raise ValueError(f"{where}.coef must be a number > 0 (the weight of the outcome cross-entropy), "
                             f"got {coef!r}")
        replay = value.get("replay", cls.replay)
        if isinstance(replay, bool) or not isinstance(replay, int) or replay < 0:
            raise ValueError(f"{where}.replay must be an int >= 0 (ending steps kept; 0: none), got {replay!r}")
        batch = positive_int(f"{where}.batch", value.get("batch", cls.batch))
        if batch < 2:
            raise ValueError(f"{where}.batch must be >= 2 (half ending steps, half others), got {batch!r}")
        steps = value.get("steps", cls.steps)
        if steps is not None:
            steps = positive_int(f"{where}.steps", steps)
        return cls(coef=float(coef), horizon=positive_int(f"{where}.horizon", value.get("horizon", cls.horizon)),
                   replay=replay, batch=batch, steps=steps)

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


def outcome_loss(policy: Any, observations: Any, labels: np.ndarray) -> tuple[torch.Tensor, float]:
    """The cross-entropy of the outcome heads (summed over :func:`outcome_extractors`) on a batch as the rollout
    buffer stores it (an array or a dict of arrays), and the heads' mean accuracy on it."""
    extractors = outcome_extractors(policy)
    obs = obs_as_tensor(observations, policy.device)  # extract_features scales images and one-hots goals
    target = torch.as_tensor(labels, dtype=torch.long, device=policy.device)
    loss = torch.zeros((), device=policy.device)
    correct = 0.0
    for extractor in extractors:
        logits = extractor.outcome_head(BaseModel.extract_features(policy, obs, extractor))
        loss = loss + nn.functional.cross_entropy(logits, target)
        correct += float((logits.argmax(dim=1) == target).float().mean())
    return loss, correct / len(extractors)


def _step(policy: Any, loss: torch.Tensor, coef: float, max_grad_norm: float | None) -> None:
    policy.optimizer.zero_grad()
    (coef * loss).backward()
    if max_grad_norm is not None:
        parameters = [p for group in policy.optimizer.param_groups for p in group["params"]]
        nn.utils.clip_grad_norm_(parameters, max_grad_norm)
    policy.optimizer.step()


def outcome_aux_update(policy: Any, observations: Any, labels: np.ndarray, *, coef: float, steps: int,
                       max_grad_norm: float | None, replay: OutcomeReplay | None = None,
                       rng: np.random.Generator | None = None, batch: int = 256) -> dict[str, float]:
    """``steps`` gradient steps of ``coef * cross-entropy`` through the policy's optimiser and its clipping: on
    this sample, or (with ``replay``) on ``batch`` frames drawn from the replay after this sample joins it.

    :returns: ``loss`` and ``accuracy`` of the heads on this sample before any step (it is new to them: each rollout
        brings new episodes), and the sample's size ``n``.
    """
    with torch.no_grad():
        fresh_loss, accuracy = outcome_loss(policy, observations, labels)
    if replay is not None:
        if rng is None:
            raise ValueError("outcome_aux_update with a replay needs rng")
        replay.add(observations, labels)
    for _ in range(steps):
        if replay is None:
            loss, _ = outcome_loss(policy, observations, labels)
        else:
            loss, _ = outcome_loss(policy, *replay.sample(rng, batch))
        _step(policy, loss, coef, max_grad_norm)
    n_heads = len(outcome_extractors(policy))
    return {"loss": float(fresh_loss) / n_heads, "accuracy": accuracy, "n": float(len(labels))}


class OutcomeReplay:
    """The last ``capacity`` ending steps (label > 0) and the last ``capacity`` others, in two rings.

    Frames keep their observation space's dtype (uint8 images: a quarter of the rollout buffer's float32). Not
    saved with the model: a resumed run starts with an empty replay.
    """

    def __init__(self, capacity: int, observation_space: Any) -> None:
        self.capacity = positive_int("replay", capacity)
        self.space = observation_space
        self._rings: dict[bool, dict[str, Any]] = {}

    def _dtype(self, key: str | None) -> Any:
        space = self.space[key] if key is not None else self.space
        return getattr(space, "dtype", None) if getattr(space, "dtype", None) == np.uint8 else np.float32

    def __len__(self) -> int:
        return sum(ring["size"] for ring in self._rings.values())

    def size(self, events: bool) -> int:
        ring = self._rings.get(events)
        return 0 if ring is None else int(ring["size"])

    def add(self, observations: Any, labels: np.ndarray) -> None:
        labels = np.asarray(labels)
        for events in (True, False):
            chosen = np.flatnonzero((labels > 0) == events)
            if chosen.size == 0:
                continue
            ring = self._rings.get(events)
            if ring is None:
                ring = self._rings[events] = self._new_ring(observations)
            chosen = chosen[-self.capacity:]  # more than fit: the newest
            slots = (ring["next"] + np.arange(chosen.size)) % self.capacity
            if isinstance(observations, Mapping):
                for k, v in observations.items():
                    ring["obs"][k][slots] = np.asarray(v)[chosen]
            else:
                ring["obs"][slots] = np.asarray(observations)[chosen]
            ring["labels"][slots] = labels[chosen]
            ring["next"] = int((ring["next"] + chosen.size) % self.capacity)
            ring["size"] = min(ring["size"] + chosen.size, self.capacity)

    def _new_ring(self, observations: Any) -> dict[str, Any]:
        if isinstance(observations, Mapping):
            obs: Any = {k: np.zeros((self.capacity, *np.asarray(v).shape[1:]), dtype=self._dtype(k))
                        for k, v in observations.items()}
        else:
            obs = np.zeros((self.capacity, *np.asarray(observations).shape[1:]), dtype=self._dtype(None))
        return {"obs": obs, "labels": np.zeros(self.capacity, dtype=np.int64), "next": 0, "size": 0}

    def sample(self, rng: np.random.Generator, batch: int) -> tuple[Any, np.ndarray]:
        """Up to ``batch // 2`` ending steps and as many others, each drawn without replacement."""
        n = min(batch // 2, self.size(True), self.size(False))
        if n == 0:
            raise ValueError("the outcome replay holds no ending step and no other step to pair it with yet")
        parts = []
        for events in (True, False):
            ring = self._rings[events]
            picked = rng.choice(ring["size"], size=n, replace=False)
            obs = ({k: v[picked] for k, v in ring["obs"].items()} if isinstance(ring["obs"], dict)
                   else ring["obs"][picked])
            parts.append((obs, ring["labels"][picked]))
        (obs_a, lab_a), (obs_b, lab_b) = parts
        obs = ({k: np.concatenate([obs_a[k], obs_b[k]]) for k in obs_a} if isinstance(obs_a, dict)
               else np.concatenate([obs_a, obs_b]))
        return obs, np.concatenate([lab_a, lab_b])
