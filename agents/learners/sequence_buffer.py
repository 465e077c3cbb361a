"""Recurrent rollout buffers whose minibatches are random sets of whole sequences.

Why: sb3-contrib's ``RecurrentRolloutBuffer.get`` does not shuffle. It rotates the index array at one random
split and yields contiguous env-major slices, so a minibatch smaller than the rollout is one or two envs' few
episodes, and per-minibatch advantage normalisation inflates their noise (sb3-contrib issues #299 and #303; on
RoomSeen it collapsed learning, see docs/training.md). Here each epoch deals the rollout's *sequences* at random into
``count`` minibatches, as CleanRL's ``ppo_atari_lstm`` does with whole env rollouts and RLlib and Sample Factory
do with fixed-length chunks.

A sequence is one env's steps ``[t0, t0 + length)`` (``sequences: chunks``) or one env's whole rollout
(``sequences: envs``). The set of sequences is fixed by the rollout's shape; which minibatch each lands in, and in
what order, is redrawn every epoch from the buffer's own generator (never the global numpy state).

The samples are built by sb3-contrib's own ``_get_samples``: it splits a minibatch at every sequence start (passed
as its ``env_change`` flags) and at every episode start, starts each piece from the LSTM state stored at its first
step, and pads the pieces with a 0/1 mask. Splitting at an episode start is exact: the LSTM would multiply its
state by ``1 - episode_start = 0`` there anyway, which also cuts the gradient, so a piece that starts from the
stored state with ``episode_start = 1`` computes the same outputs and gradients as the unsplit sequence. The PPO
loss (sb3-contrib's ``train``, unchanged) averages over the mask and normalises advantages over the valid steps of
the minibatch.
"""

from __future__ import annotations

from collections.abc import Generator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from sb3_contrib.common.recurrent.buffers import RecurrentDictRolloutBuffer, RecurrentRolloutBuffer

from tolman.validation import positive_int

__all__ = [
    "SEQUENCE_KINDS",
    "MinibatchSpec",
    "SequenceDictRolloutBuffer",
    "SequenceRolloutBuffer",
    "SequenceSampler",
]

#: ``minibatch.sequences`` values: fixed-length chunks of one env's steps, or each env's whole rollout.
SEQUENCE_KINDS: tuple[str, ...] = ("chunks", "envs")
_LSTM_STATE_ARRAYS = ("hidden_states_pi", "cell_states_pi", "hidden_states_vf", "cell_states_vf")
_STEP_ARRAYS = ("actions", "values", "log_probs", "advantages", "returns", *_LSTM_STATE_ARRAYS, "episode_starts")


@dataclass(frozen=True)
class MinibatchSpec:
    """How each epoch cuts a rollout into minibatches of whole sequences.

    :ivar sequences: ``"chunks"`` (``length`` consecutive steps of one env; the last chunk of an env is shorter
        when ``length`` does not divide ``n_steps``) or ``"envs"`` (one env's whole rollout).
    :ivar count: minibatches per epoch, i.e. gradient steps per epoch (CleanRL's ``num_minibatches``). The
        sequences are dealt evenly, so a minibatch holds ``n_sequences / count`` of them (sizes differ by at most
        one sequence), and the number of gradient steps does not change with ``--n-envs``.
    :ivar length: chunk length in steps (``"chunks"`` only).
    """

    sequences: str
    count: int
    length: int | None = None

    @classmethod
    def parse(cls, value: Mapping[str, Any] | MinibatchSpec, where: str = "minibatch") -> MinibatchSpec:
        """Validate a recipe's ``minibatch`` mapping; :raises ValueError: naming ``where``'s bad key."""
        if isinstance(value, MinibatchSpec):
            return value
        if not isinstance(value, Mapping):
            raise ValueError(f"{where} must be a mapping such as {{sequences: chunks, length: 32, count: 4}}, "
                             f"got {value!r}")
        unknown = sorted(set(value) - {"sequences", "count", "length"})
        if unknown:
            raise ValueError(f"{where}: unknown keys {unknown}; known: ['count', 'length', 'sequences']")
        sequences = value.get("sequences")
        if sequences not in SEQUENCE_KINDS:
            raise ValueError(f"{where}.sequences must be one of {list(SEQUENCE_KINDS)}, got {sequences!r}")
        if "count" not in value:
            raise ValueError(f"{where}.count (minibatches per epoch) is missing")
        count = positive_int(f"{where}.count", value["count"])
        length = value.get("length")
        if sequences == "chunks":
            if length is None:
                raise ValueError(f"{where}.length (steps per chunk) is missing; sequences: chunks needs it")
            length = positive_int(f"{where}.length", length)
        elif length is not None:
            raise ValueError(f"{where}.length is only for sequences: chunks (an env sequence is the whole rollout)")
        return cls(str(sequences), count, length)

    def to_dict(self) -> dict[str, Any]:
        """The recipe form (JSON-ready; also what a saved model keeps)."""
        out: dict[str, Any] = {"sequences": self.sequences, "count": self.count}
        if self.length is not None:
            out["length"] = self.length
        return out

    def label(self) -> str:
        """Short name for tables: ``chunks:32:4`` or ``envs:4`` (the ``tolman bench train --variants`` syntax)."""
        return f"chunks:{self.length}:{self.count}" if self.sequences == "chunks" else f"envs:{self.count}"

    def n_sequences(self, n_steps: int, n_envs: int) -> int:
        """Sequences in a rollout of ``n_steps`` x ``n_envs``."""
        per_env = -(-int(n_steps) // int(self.length)) if self.sequences == "chunks" else 1
        return per_env * int(n_envs)

    def check_fits(self, n_steps: int, n_envs: int, where: str = "minibatch") -> None:
        """:raises ValueError: ``count`` exceeds the rollout's sequences, so some minibatch would be empty, or a
            minibatch could hold a single step (advantage normalisation divides by the std of its steps)."""
        n = self.n_sequences(n_steps, n_envs)
        if self.count > n:
            raise ValueError(f"{where}.count={self.count} minibatches per epoch, but a rollout of {n_envs} envs x "
                             f"{n_steps} steps has only {n} {self.sequences} sequences")
        length = int(self.length) if self.sequences == "chunks" else int(n_steps)
        per_env = [min(length, int(n_steps) - t0) for t0 in range(0, int(n_steps), length)]
        fewest = n // self.count  # sequences in the smallest minibatch
        if sum(sorted(per_env * int(n_envs))[:fewest]) < 2:
            raise ValueError(f"{where}: count={self.count} can leave a minibatch of 1 step ({n_envs} envs x "
                             f"{n_steps} steps in {self.sequences} of {length}); advantage normalisation needs 2")


class SequenceSampler:
    """The fixed sequences of a rollout's shape, dealt into random minibatches once per epoch.

    Indices are flat positions in the buffer's env-major order after ``swap_and_flatten``:
    ``env * n_steps + t``.
    """

    def __init__(self, spec: MinibatchSpec, n_steps: int, n_envs: int) -> None:
        self.spec = spec
        self.n_steps, self.n_envs = int(n_steps), int(n_envs)
        length = spec.length if spec.sequences == "chunks" else self.n_steps
        assert length is not None
        t0 = np.arange(0, self.n_steps, length)
        #: Flat index of each sequence's first step, and its number of steps.
        self.starts = (np.arange(self.n_envs)[:, None] * self.n_steps + t0[None, :]).ravel()
        self.lengths = np.tile(np.minimum(length, self.n_steps - t0), self.n_envs)
        #: 1.0 at every sequence's first step: the ``env_change`` flags of sb3-contrib's ``_get_samples``, shaped
        #: (N, 1) like the flattened ``episode_starts`` it is or-ed with.
        self.is_start = np.zeros((self.n_steps * self.n_envs, 1), dtype=np.float32)
        self.is_start[self.starts] = 1.0

    def epoch(self, rng: np.random.Generator) -> list[np.ndarray]:
        """One epoch's minibatches: flat indices of whole sequences, every step of the rollout exactly once.

        :raises ValueError: more minibatches than sequences (an empty minibatch has no loss).
        """
        self.spec.check_fits(self.n_steps, self.n_envs)
        order = rng.permutation(len(self.starts))
        return [np.concatenate([np.arange(s, s + n) for s, n in zip(self.starts[group], self.lengths[group],
                                                                    strict=True)])
                for group in np.array_split(order, self.spec.count)]


class _SequenceMinibatches:
    """What the two buffers add to sb3-contrib's: a :class:`SequenceSampler` and a seeded generator.

    A mixin rather than a fork: sb3-contrib's ``add``, ``compute_returns_and_advantage`` and ``_get_samples`` are
    used unchanged; only ``get`` (which minibatches, in what order) differs.
    """

    def __init__(self, *args: Any, minibatch: MinibatchSpec | Mapping[str, Any], seed: int | None = None,
                 **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.sampler = SequenceSampler(MinibatchSpec.parse(minibatch), self.buffer_size, self.n_envs)
        self.rng = np.random.default_rng(seed)

    def reseed(self, *key: int) -> None:
        """Draw the following epochs' orders from a generator seeded by ``key`` (e.g. model seed, update step)."""
        self.rng = np.random.default_rng([int(k) for k in key])

    def _flatten_once(self) -> None:
        # The same preparation as sb3-contrib's get() (which does it inside its generator, so it cannot be called
        # on its own): (n_steps, n_envs, ...) -> env-major (n_envs * n_steps, ...), keeping each env's time order.
        if self.generator_ready:
            return
        for name in _LSTM_STATE_ARRAYS:
            # (n_steps, n_layers, n_envs, dim) -> (n_steps, n_envs, n_layers, dim)
            setattr(self, name, getattr(self, name).swapaxes(1, 2))
        if isinstance(self.observations, dict):
            for key, obs in self.observations.items():
                self.observations[key] = self.swap_and_flatten(obs)
            names: tuple[str, ...] = _STEP_ARRAYS
        else:
            names = ("observations", *_STEP_ARRAYS)
        for name in names:
            setattr(self, name, self.swap_and_flatten(getattr(self, name)))
        self.generator_ready = True

    def get(self, batch_size: int | None = None) -> Generator[Any, None, None]:
        """One epoch of minibatches (``batch_size`` is ignored: ``minibatch.count`` sets how many there are)."""
        assert self.full, "Rollout buffer must be full before sampling from it"
        self._flatten_once()
        for batch_inds in self.sampler.epoch(self.rng):
            yield self._get_samples(batch_inds, self.sampler.is_start)


class SequenceRolloutBuffer(_SequenceMinibatches, RecurrentRolloutBuffer):
    """sb3-contrib's ``RecurrentRolloutBuffer`` with shuffled whole-sequence minibatches.

    Takes sb3-contrib's arguments plus ``minibatch`` (a :class:`MinibatchSpec` or its recipe mapping) and
    ``seed`` (of the order generator; see :meth:`reseed`). ``get`` yields ``RecurrentRolloutBufferSamples``.
    """


class SequenceDictRolloutBuffer(_SequenceMinibatches, RecurrentDictRolloutBuffer):
    """sb3-contrib's ``RecurrentDictRolloutBuffer`` (Dict observations) with shuffled whole-sequence minibatches;
    ``get`` yields ``RecurrentDictRolloutBufferSamples``."""
