"""``SequencePPO``: sb3-contrib's RecurrentPPO whose minibatches are random sets of whole sequences.

Only the rollout buffer differs (:mod:`tolman.agents.sequence_buffer`); rollouts, the loss, advantage
normalisation and the optimiser are sb3-contrib's ``RecurrentPPO`` unchanged, so ``minibatch: {sequences: envs,
count: 1}`` trains exactly as ``batch_size: rollout`` does (tested to 1e-5).

Orders are seeded by ``(seed, num_timesteps)`` at each update, so two epochs draw different orders, a fixed seed
gives the same orders, and a run resumed from a checkpoint draws the orders an uninterrupted run would have.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from sb3_contrib import RecurrentPPO
from sb3_contrib.common.recurrent.buffers import RecurrentDictRolloutBuffer

from tolman.agents.sequence_buffer import MinibatchSpec, SequenceDictRolloutBuffer, SequenceRolloutBuffer

__all__ = ["SequencePPO"]


class SequencePPO(RecurrentPPO):
    """RecurrentPPO with shuffled whole-sequence minibatches.

    :param minibatch: a :class:`~tolman.agents.sequence_buffer.MinibatchSpec` or its recipe mapping, e.g.
        ``{"sequences": "chunks", "length": 32, "count": 4}``. It replaces ``batch_size``, which must not be given.
        ``None`` only for :meth:`load`, which restores the saved one (or takes ``minibatch=`` as a load kwarg).
    :param kwargs: RecurrentPPO's own arguments.
    """

    def __init__(self, policy: Any, env: Any, minibatch: MinibatchSpec | Mapping[str, Any] | None = None,
                 _init_setup_model: bool = True, **kwargs: Any) -> None:
        if kwargs.pop("batch_size", None) is not None:
            raise ValueError("SequencePPO: batch_size is replaced by minibatch (sequences and count); drop it")
        super().__init__(policy, env, batch_size=None, _init_setup_model=False, **kwargs)
        self.minibatch = MinibatchSpec.parse(minibatch).to_dict() if minibatch is not None else None
        # Without a seed the orders still need a fixed key for the whole run (and its resumes): drawn once, saved.
        self.order_seed = int(self.seed) if self.seed is not None else int(np.random.SeedSequence().entropy)
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if self.minibatch is None:
            raise ValueError("SequencePPO needs minibatch, e.g. {'sequences': 'chunks', 'length': 32, 'count': 4}")
        super()._setup_model()
        stock = self.rollout_buffer
        dict_obs = isinstance(stock, RecurrentDictRolloutBuffer)
        buffer_cls = SequenceDictRolloutBuffer if dict_obs else SequenceRolloutBuffer
        self.rollout_buffer = buffer_cls(
            self.n_steps, self.observation_space, self.action_space, stock.hidden_state_shape, self.device,
            gamma=self.gamma, gae_lambda=self.gae_lambda, n_envs=self.n_envs,
            minibatch=MinibatchSpec.parse(self.minibatch), seed=self.order_seed,
        )

    def train(self) -> None:
        """sb3-contrib's update, with this update's orders keyed by ``(order_seed, num_timesteps)``."""
        self.rollout_buffer.reseed(self.order_seed, self.num_timesteps)
        super().train()
