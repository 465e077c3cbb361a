"""``SequencePPO``: sb3-contrib's RecurrentPPO whose minibatches are random sets of whole sequences.

Only the rollout buffer differs (:mod:`tolman.agents.learners.sequence_buffer`); rollouts, the loss, advantage
normalisation and the optimiser are sb3-contrib's ``RecurrentPPO`` unchanged, so ``minibatch: {sequences: envs,
count: 1}`` trains exactly as ``batch_size: rollout`` does (tested to 1e-5).

Its policy runs each minibatch's LSTMs as one fused ``nn.LSTM`` call per sequence set instead of sb3-contrib's
per-time-step loop (:func:`lstm_over_pieces`): exact, because the buffer splits sequences at every episode start,
and on RoomSeen chunked minibatches it cuts the update's time by about a quarter (measured in docs/training.md).

Orders are seeded by ``(seed, num_timesteps)`` at each update, so two epochs draw different orders, a fixed seed
gives the same orders, and a run resumed from a checkpoint draws the orders an uninterrupted run would have.

``rollout_switch`` (the recipe key of the same name) shortens the rollouts from a step on
(:mod:`tolman.agents.learners.rollout_switch`): after the update at the first rollout boundary at or after its
``at``, ``n_steps`` and the rollout buffer are replaced, and the step is kept in ``rollout_switched_at``.

``outcome_aux`` (the recipe key of the same name) adds an auxiliary update before each rollout's PPO epochs: the
features learn to tell a step that ends the episode in success from one that ends it otherwise
(:mod:`tolman.agents.learners.outcome_aux`). Its sample is drawn from the same ``(seed, num_timesteps)`` key.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch as th
from sb3_contrib import RecurrentPPO
from sb3_contrib.common.recurrent.buffers import RecurrentDictRolloutBuffer
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy

from tolman.agents.learners.outcome_aux import (
    OutcomeAux,
    OutcomeReplay,
    balanced_sample,
    outcome_aux_update,
    outcome_extractors,
    outcome_labels,
    reach_back,
)
from tolman.agents.learners.rollout_switch import RolloutSwitch
from tolman.agents.learners.sequence_buffer import MinibatchSpec, SequenceDictRolloutBuffer, SequenceRolloutBuffer

__all__ = ["SequencePPO", "lstm_over_pieces"]

_loop_over_steps = RecurrentActorCriticPolicy._process_sequence


def lstm_over_pieces(features: th.Tensor, lstm_states: tuple[th.Tensor, th.Tensor], episode_starts: th.Tensor,
                     lstm: th.nn.LSTM) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
    """sb3-contrib's ``_process_sequence`` (same arguments and results) with one fused LSTM call when episodes
    start only at the first step of each padded sequence, which is how ``_get_samples`` cuts minibatches.

    Resetting the state before the call is then the loop's ``(1 - episode_start) * state`` at step 0, and no later
    step resets, so the fused call computes the loop's outputs and gradients (padding sits at each sequence's end,
    after every valid step). Anything else (an episode start inside a sequence) takes sb3-contrib's loop.
    """
    n_seq = lstm_states[0].shape[1]
    steps = features.reshape((n_seq, -1, lstm.input_size)).swapaxes(0, 1)  # (max length, n_seq, features)
    starts = episode_starts.reshape((n_seq, -1)).swapaxes(0, 1)
    if steps.shape[0] > 1 and bool(th.any(starts[1:] != 0.0)):
        return _loop_over_steps(features, lstm_states, episode_starts, lstm)
    keep = (1.0 - starts[0]).view(1, n_seq, 1)
    output, states = lstm(steps, (keep * lstm_states[0], keep * lstm_states[1]))
    return th.flatten(output.transpose(0, 1), start_dim=0, end_dim=1), states


class SequencePPO(RecurrentPPO):
    """RecurrentPPO with shuffled whole-sequence minibatches.

    :param minibatch: a :class:`~tolman.agents.learners.sequence_buffer.MinibatchSpec` or its recipe mapping, e.g.
        ``{"sequences": "chunks", "length": 32, "count": 4}``. It replaces ``batch_size``, which must not be given.
        ``None`` only for :meth:`load`, which restores the saved one (or takes ``minibatch=`` as a load kwarg).
    :param outcome_aux: the auxiliary outcome task (an :class:`~tolman.agents.learners.outcome_aux.OutcomeAux` or
        its recipe mapping ``{coef, horizon}``), or None for none; it needs a features extractor with an
        ``outcome_head`` (``CompactCNN(outcome_classes=3)``).
    :param rollout_switch: shorter rollouts from a step on (a
        :class:`~tolman.agents.learners.rollout_switch.RolloutSwitch` or its mapping ``{at, n_steps}``), or None.
    :param kwargs: RecurrentPPO's own arguments.
    """

    def __init__(self, policy: Any, env: Any, minibatch: MinibatchSpec | Mapping[str, Any] | None = None,
                 _init_setup_model: bool = True, outcome_aux: OutcomeAux | Mapping[str, Any] | None = None,
                 rollout_switch: RolloutSwitch | Mapping[str, Any] | None = None, **kwargs: Any) -> None:
        if kwargs.pop("batch_size", None) is not None:
            raise ValueError("SequencePPO: batch_size is replaced by minibatch (sequences and count); drop it")
        super().__init__(policy, env, batch_size=None, _init_setup_model=False, **kwargs)
        self.minibatch = MinibatchSpec.parse(minibatch).to_dict() if minibatch is not None else None
        # Saved as a plain mapping (the zip's JSON-able data), parsed where it is used.
        self.outcome_aux = OutcomeAux.parse(outcome_aux).to_dict() if outcome_aux is not None else None
        self._outcome_spec: OutcomeAux | None = None  # outcome_aux parsed, in _setup_outcome_aux
        self._outcome_labels: np.ndarray | None = None
        self._outcome_replay: OutcomeReplay | None = None
        self.rollout_switch = (RolloutSwitch.parse(rollout_switch, base_n_steps=self.n_steps).to_dict()
                               if rollout_switch is not None else None)
        self.rollout_switched_at: int | None = None  # the step the switch landed at, once it has
        # Without a seed the orders still need a fixed key for the whole run (and its resumes): drawn once, saved.
        self.order_seed = int(self.seed) if self.seed is not None else int(np.random.SeedSequence().entropy)
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if self.minibatch is None:
            raise ValueError("SequencePPO needs minibatch, e.g. {'sequences': 'chunks', 'length': 32, 'count': 4}")
        super()._setup_model()
        # An instance attribute, not a policy subclass: checkpoints keep sb3-contrib's policy class (and load with it).
        self.policy._process_sequence = lstm_over_pieces  # type: ignore[method-assign]
        self.rollout_buffer = self._sequence_buffer(self.rollout_buffer)
        self._setup_outcome_aux()

    def _sequence_buffer(self, like: RecurrentDictRolloutBuffer | Any) -> SequenceRolloutBuffer:
        """A sequence buffer of ``n_steps`` rows with ``like``'s observation kind and hidden-state shape."""
        dict_obs = isinstance(like, RecurrentDictRolloutBuffer)
        buffer_cls = SequenceDictRolloutBuffer if dict_obs else SequenceRolloutBuffer
        return buffer_cls(
            self.n_steps, self.observation_space, self.action_space, like.hidden_state_shape, self.device,
            gamma=self.gamma, gae_lambda=self.gae_lambda, n_envs=self.n_envs,
            minibatch=MinibatchSpec.parse(self.minibatch), seed=self.order_seed,
        )

    def _setup_outcome_aux(self) -> None:
        # getattr: a checkpoint saved before outcome_aux existed loads without the attribute.
        self._outcome_replay = None
        if getattr(self, "outcome_aux", None) is None:
            self.outcome_aux = None
            self._outcome_spec = self._outcome_labels = None
            return
        outcome_extractors(self.policy)  # an extractor without the head fails here, before any rollout
        self._outcome_spec = OutcomeAux.parse(self.outcome_aux)
        self._outcome_labels = np.zeros((self.n_steps, self.n_envs), dtype=np.int64)
        if self._outcome_spec.replay:
            self._outcome_replay = OutcomeReplay(self._outcome_spec.replay, self.observation_space)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_outcome_spec", "_outcome_labels", "_outcome_replay"]

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        # RecurrentPPO.collect_rollouts calls this once per step, before rollout_buffer.add: pos is this step's row.
        super()._update_info_buffer(infos, dones)
        if self._outcome_labels is not None and dones is not None:
            self._outcome_labels[self.rollout_buffer.pos] = outcome_labels(infos, dones)

    def train(self) -> None:
        """sb3-contrib's update, with this update's orders keyed by ``(order_seed, num_timesteps)``; the outcome
        update first when ``outcome_aux`` is set."""
        if self._outcome_labels is not None:
            self._train_outcome_aux()
        self.rollout_buffer.reseed(self.order_seed, self.num_timesteps)
        super().train()
        self.logger.record("train/n_steps", self.n_steps)
        self._maybe_switch_rollouts()

    def _maybe_switch_rollouts(self) -> None:
        """Shorten the rollouts once ``num_timesteps`` (this update's boundary) reaches the switch's ``at``.

        Here, after the update and before the next collection, the buffer holds nothing that is still needed, and
        learn() reads ``n_steps`` and ``rollout_buffer`` afresh for every rollout. A checkpoint saved later keeps
        the short ``n_steps``, so a resumed run builds the short buffer from the start.
        """
        switch = getattr(self, "rollout_switch", None)  # a checkpoint saved before the key loads without it
        if switch is None or getattr(self, "rollout_switched_at", None) is not None:
            return
        if self.num_timesteps < int(switch["at"]):
            return
        self.n_steps = int(switch["n_steps"])
        self.rollout_buffer = self._sequence_buffer(self.rollout_buffer)
        if self._outcome_labels is not None:
            self._outcome_labels = np.zeros((self.n_steps, self.n_envs), dtype=np.int64)
        self.rollout_switched_at = int(self.num_timesteps)

    def _train_outcome_aux(self) -> None:
        assert self._outcome_labels is not None and self._outcome_spec is not None
        aux = self._outcome_spec
        self.policy.set_training_mode(True)
        labels = reach_back(self._outcome_labels, self.rollout_buffer.episode_starts, aux.horizon)
        rng = np.random.default_rng((self.order_seed, self.num_timesteps, 1))
        picked = balanced_sample(labels, rng)
        self.logger.record("train/outcome_aux_events", int((self._outcome_labels > 0).sum()))
        if picked.size == 0:  # no episode terminated in this rollout: nothing to learn from
            return
        rows, envs = np.unravel_index(picked, labels.shape)
        stored = self.rollout_buffer.observations  # (n_steps, n_envs, ...) until the PPO epochs flatten it
        batch = ({k: v[rows, envs] for k, v in stored.items()} if isinstance(stored, dict) else stored[rows, envs])
        steps = self.n_epochs if aux.steps is None else aux.steps
        result = outcome_aux_update(self.policy, batch, labels[rows, envs], coef=aux.coef, steps=steps,
                                    max_grad_norm=self.max_grad_norm, replay=self._outcome_replay, rng=rng,
                                    batch=aux.batch)
        self.logger.record("train/outcome_aux_loss", result["loss"])
        self.logger.record("train/outcome_aux_accuracy", result["accuracy"])
