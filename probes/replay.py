"""Replaying stored observations through a checkpoint, fast: the CNN once over the whole trajectory, the LSTM once.

SB3's recurrent policies reset the LSTM state to zero at a step whose ``episode_start`` is set, before processing
it. Here each episode becomes one padded sequence of a batch that starts from a zero state (or from a stored
state when the data begin mid-episode), so one ``nn.LSTM`` call covers every episode; padding sits after each
sequence's end, so it never reaches a real step. That is the same state each step gets under step-by-step
``model.predict`` (a test checks it).

``nn.LSTM`` returns every step's hidden state ``h_t`` but only the last cell state; the cell states ``c_t``
are recovered exactly from the gates, which are one batched matrix product once ``h_{t-1}`` is known:
``c_t = σ(f_t)·c_{t-1} + σ(i_t)·tanh(g_t)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.preprocessing import preprocess_obs
from torch import nn

from tolman.probes.loader import Agent

__all__ = ["SegmentLayout", "actor_states", "critic_values", "extract_features", "lstm_states", "obs_slice",
           "segment_layout"]

#: Observations per CNN call: bounds memory on long trajectories without costing speed.
CHUNK = 1024


def obs_slice(obs: np.ndarray | dict[str, np.ndarray], index: Any) -> Any:
    """``obs[index]`` for array or dict observations."""
    if isinstance(obs, dict):
        return {k: v[index] for k, v in obs.items()}
    return obs[index]


def obs_len(obs: np.ndarray | dict[str, np.ndarray]) -> int:
    return len(next(iter(obs.values()))) if isinstance(obs, dict) else len(obs)


def obs_tensor(agent: Agent, obs: np.ndarray | dict[str, np.ndarray]) -> Any:
    """A batch of raw observations as the policy's preprocessed input tensor (channel-first, scaled, one-hot)."""
    policy = agent.model.policy
    return preprocess_obs(agent.obs_tensor(obs), policy.observation_space, normalize_images=policy.normalize_images)


def extract_features(agent: Agent, obs: np.ndarray | dict[str, np.ndarray], *, critic: bool = False) -> torch.Tensor:
    """``(T, features_dim)`` features of the actor's (or the critic's) extractor, ``CHUNK`` observations a call."""
    policy = agent.model.policy
    extractor = policy.vf_features_extractor if critic else policy.pi_features_extractor
    parts = []
    with torch.no_grad():
        for start in range(0, obs_len(obs), CHUNK):
            parts.append(extractor(obs_tensor(agent, obs_slice(obs, slice(start, start + CHUNK)))))
    return torch.cat(parts)


@dataclass(frozen=True)
class SegmentLayout:
    """Sequences cut at episode starts into segments, padded to ``max_len``, segment-major.

    :ivar padded: ``(n_segments * max_len,)`` the flat data index at each padded slot, -1 for padding.
    :ivar flat_to_padded: ``(N,)`` the padded slot of each flat data index.
    :ivar carry: ``(sequence, segment)`` of every segment that starts a sequence mid-episode: it begins from
        the sequence's stored initial state; every other segment begins from zeros.
    """

    n_segments: int
    max_len: int
    padded: np.ndarray
    flat_to_padded: np.ndarray
    carry: tuple[tuple[int, int], ...]

    @property
    def valid(self) -> np.ndarray:
        return self.padded >= 0

    def initial_state(self, states: tuple[torch.Tensor, torch.Tensor] | None, layers: int,
                      hidden: int) -> tuple[torch.Tensor, torch.Tensor]:
        """``(layers, n_segments, hidden)`` zero states, with ``states[:, sequence]`` where a segment carries."""
        h = torch.zeros((layers, self.n_segments, hidden))
        c = torch.zeros((layers, self.n_segments, hidden))
        if states is not None:
            for seq, seg in self.carry:
                h[:, seg] = states[0][:, seq]
                c[:, seg] = states[1][:, seq]
        return h, c


def segment_layout(episode_starts: np.ndarray) -> SegmentLayout:
    """Layout of ``(E, T)`` (or ``(T,)``) episode-start flags; flat data order is sequence-major."""
    starts = np.atleast_2d(np.asarray(episode_starts, dtype=bool))
    n_seq, length = starts.shape
    segments: list[tuple[int, int, int]] = []  # (flat start, length, sequence)
    carry = []
    for e in range(n_seq):
        cuts = sorted(set(np.flatnonzero(starts[e]).tolist()) | {0})
        if not starts[e, 0]:
            carry.append((e, len(segments)))
        for a, b in zip(cuts, [*cuts[1:], length], strict=True):
            segments.append((e * length + a, b - a, e))
    max_len = max(n for _, n, _ in segments)
    padded = np.full(len(segments) * max_len, -1, dtype=np.int64)
    flat_to_padded = np.empty(n_seq * length, dtype=np.int64)
    for s, (start, n, _) in enumerate(segments):
        padded[s * max_len: s * max_len + n] = np.arange(start, start + n)
        flat_to_padded[start: start + n] = np.arange(s * max_len, s * max_len + n)
    return SegmentLayout(len(segments), max_len, padded, flat_to_padded, tuple(carry))


def _layer(lstm: nn.LSTM, k: int) -> nn.LSTM:
    """Layer ``k`` of a stacked LSTM as a one-layer LSTM sharing its weights' values."""
    if lstm.num_layers == 1:
        return lstm
    size = lstm.input_size if k == 0 else lstm.hidden_size
    layer = nn.LSTM(size, lstm.hidden_size, 1, bias=lstm.bias)
    with torch.no_grad():
        for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"):
            if hasattr(lstm, f"{name}_l{k}"):
                getattr(layer, f"{name}_l0").copy_(getattr(lstm, f"{name}_l{k}"))
    return layer


def lstm_states(lstm: nn.LSTM, features: torch.Tensor, episode_starts: np.ndarray,
                initial: tuple[torch.Tensor, torch.Tensor] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Hidden and cell states ``(T, layers, hidden)`` after each of ``T`` steps of one sequence.

    :param features: ``(T, input_size)`` LSTM inputs.
    :param episode_starts: ``(T,)``: the state is zeroed before a step that starts an episode.
    :param initial: ``(layers, 1, hidden)`` states before step 0 (used unless step 0 starts an episode).
    """
    if lstm.bidirectional or getattr(lstm, "proj_size", 0):
        raise ValueError("probes support unidirectional LSTMs without projections (what sb3-contrib builds)")
    layout = segment_layout(np.asarray(episode_starts, dtype=bool)[None])
    n_seg, max_len, hidden, layers = layout.n_segments, layout.max_len, lstm.hidden_size, lstm.num_layers
    x = torch.zeros((n_seg * max_len, features.shape[1]), dtype=features.dtype)
    x[torch.as_tensor(layout.flat_to_padded)] = features
    x = x.reshape(n_seg, max_len, -1).transpose(0, 1)  # (time, segment, features), as nn.LSTM takes it
    h0, c0 = layout.initial_state(initial, layers, hidden)
    hs, cs = [], []
    with torch.no_grad():
        for k in range(layers):
            out, _ = _layer(lstm, k)(x, (h0[k: k + 1], c0[k: k + 1]))
            w_ih, w_hh = getattr(lstm, f"weight_ih_l{k}"), getattr(lstm, f"weight_hh_l{k}")
            gates = x @ w_ih.T + torch.cat([h0[k][None], out[:-1]]) @ w_hh.T
            if lstm.bias:
                gates = gates + getattr(lstm, f"bias_ih_l{k}") + getattr(lstm, f"bias_hh_l{k}")
            i, f, g, _ = gates.chunk(4, dim=-1)
            update = torch.sigmoid(i) * torch.tanh(g)
            forget = torch.sigmoid(f)
            c = torch.empty_like(out)
            prev = c0[k]
            for t in range(max_len):
                prev = forget[t] * prev + update[t]
                c[t] = prev
            hs.append(out)
            cs.append(c)
            x = out
    def unpad(per_layer: list[torch.Tensor]) -> torch.Tensor:
        stacked = torch.stack(per_layer, dim=2)  # (time, segment, layers, hidden)
        flat = stacked.transpose(0, 1).reshape(n_seg * max_len, layers, hidden)
        return flat[torch.as_tensor(layout.flat_to_padded)]

    return unpad(hs), unpad(cs)


def actor_states(agent: Agent, obs: np.ndarray | dict[str, np.ndarray],
                 episode_starts: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """The actor LSTM's ``(h, c)``, each ``(T, layers, hidden)``, over a stored trajectory."""
    agent.model.policy.set_training_mode(False)
    return lstm_states(agent.model.policy.lstm_actor, extract_features(agent, obs), episode_starts)


def critic_values(agent: Agent, obs: np.ndarray | dict[str, np.ndarray], episode_starts: np.ndarray) -> np.ndarray:
    """The critic's ``V(s)`` ``(T,)`` at every step of a stored trajectory, in the critic's own units (a
    reward-normalised run's are normalised), as the policy's ``forward`` computes them step by step.

    sb3-contrib's critic takes one of three paths: an LSTM of its own (``enable_critic_lstm``), the actor's LSTM
    output (``shared_lstm``), or no LSTM (a feed-forward ``critic`` layer on the features); each is replayed here.
    """
    policy = agent.model.policy
    policy.set_training_mode(False)
    with torch.no_grad():
        if policy.shared_lstm:  # the value head reads the actor's LSTM output, run on the actor's features
            latent = lstm_states(policy.lstm_actor, extract_features(agent, obs), episode_starts)[0][:, -1]
        elif policy.lstm_critic is not None:
            features = extract_features(agent, obs, critic=True)
            latent = lstm_states(policy.lstm_critic, features, episode_starts)[0][:, -1]
        else:
            latent = policy.critic(extract_features(agent, obs, critic=True))
        values = policy.value_net(policy.mlp_extractor.forward_critic(latent))
    return values.reshape(-1).numpy().astype(np.float64)
