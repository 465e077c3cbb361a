"""Shuffled whole-sequence minibatches (agents/learners/sequence_buffer.py,
agents/learners/sequence_ppo.py, the recipe key).

Sampler: every valid step once per epoch, stored initial LSTM states, no loss on padding, resets at episode
starts inside a chunk, seeded orders. Equivalence: one minibatch of whole env sequences trains exactly as stock
sb3-contrib's whole-rollout batch (losses and gradients to 1e-5 relative), on vector and Dict observations.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from sb3_contrib import RecurrentPPO
from sb3_contrib.common.recurrent.type_aliases import RNNStates
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv

from tolman.agents.learners.sequence_buffer import (
    MinibatchSpec,
    SequenceDictRolloutBuffer,
    SequenceRolloutBuffer,
    SequenceSampler,
)
from tolman.agents.learners.sequence_ppo import SequencePPO, lstm_over_pieces
from tolman.agents.train.recipes import load_recipe
from tolman.testing import FakeMazeEnv

N_STEPS, N_ENVS = 16, 3
CHUNKS = {"sequences": "chunks", "length": 5, "count": 3}
ENVS_ONE_BATCH = {"sequences": "envs", "count": 1}
_LSTM = ("hidden_states_pi", "cell_states_pi", "hidden_states_vf", "cell_states_vf")
_ROLLOUT = ("observations", "actions", "rewards", "returns", "episode_starts", "values", "log_probs", "advantages",
            *_LSTM)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


class _DictObs(gym.ObservationWrapper):
    """FakeMazeEnv with the rooms' observation shape: a Dict of a vector and a Discrete goal."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.observation_space = spaces.Dict({"vec": env.observation_space, "goal": spaces.Discrete(2)})

    def observation(self, observation: np.ndarray) -> dict[str, Any]:
        return {"vec": observation, "goal": int(observation[0] > 0.5)}


def _venv(dict_obs: bool = False) -> DummyVecEnv:
    # Episodes of 3-9 steps: several episode starts inside every env's 16-step rollout and inside chunks.
    def make() -> gym.Env:
        env = FakeMazeEnv(episode_length=(3, 9))
        return _DictObs(env) if dict_obs else env

    venv = DummyVecEnv([make for _ in range(N_ENVS)])
    venv.seed(0)
    return venv


def _model(cls: type, dict_obs: bool = False, **kwargs: Any) -> Any:
    kwargs = {"n_steps": N_STEPS, "n_epochs": 2, "seed": 0, "device": "cpu", "max_grad_norm": 1e9,
              "policy_kwargs": {"lstm_hidden_size": 8, "net_arch": [8]}, **kwargs}
    return cls("MultiInputLstmPolicy" if dict_obs else "MlpLstmPolicy", _venv(dict_obs), **kwargs)


def _collect(model: Any) -> None:
    """One rollout into ``model.rollout_buffer``, as ``learn()`` collects it."""
    _, callback = model._setup_learn(model.n_steps * model.n_envs)
    assert model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)


def _copy_rollout(src: Any, dst: Any) -> None:
    """Give model ``dst`` the rollout ``src`` collected (and its step count, which keys the orders)."""
    for name in _ROLLOUT:
        value = getattr(src.rollout_buffer, name)
        copied = {k: v.copy() for k, v in value.items()} if isinstance(value, dict) else value.copy()
        setattr(dst.rollout_buffer, name, copied)
    dst.rollout_buffer.pos, dst.rollout_buffer.full = src.rollout_buffer.pos, src.rollout_buffer.full
    dst.rollout_buffer.generator_ready = False
    dst.num_timesteps = src.num_timesteps
    dst.set_logger(configure(None, []))


def _train_recording(model: Any) -> tuple[list[dict[str, torch.Tensor]], dict[str, float]]:
    """Run ``model.train()``; return the gradients each optimiser step saw and the logged losses."""
    grads: list[dict[str, torch.Tensor]] = []
    step = model.policy.optimizer.step

    def recording_step(*args: Any, **kwargs: Any) -> Any:
        grads.append({n: p.grad.detach().clone() for n, p in model.policy.named_parameters() if p.grad is not None})
        return step(*args, **kwargs)

    model.policy.optimizer.step = recording_step
    model.train()
    losses = {k: float(v) for k, v in model.logger.name_to_value.items()
              if k in ("train/policy_gradient_loss", "train/value_loss", "train/entropy_loss", "train/loss")}
    return grads, losses


def _rel(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).norm() / max(float(b.norm()), 1e-12))


def _tagged_buffer(minibatch: dict[str, Any], dict_obs: bool = False, seed: int = 0) -> Any:
    """A full buffer of random data whose ``returns`` hold each step's flat env-major index + 1 (0 = padding)."""
    rng = np.random.default_rng(seed)
    obs_space: spaces.Space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    if dict_obs:
        obs_space = spaces.Dict({"vec": obs_space, "goal": spaces.Discrete(2)})
    cls = SequenceDictRolloutBuffer if dict_obs else SequenceRolloutBuffer
    buf = cls(N_STEPS, obs_space, spaces.Discrete(3), (N_STEPS, 1, N_ENVS, 4), "cpu", gamma=0.99, gae_lambda=0.95,
              n_envs=N_ENVS, minibatch=minibatch, seed=seed)
    starts = rng.random((N_STEPS, N_ENVS)) < 0.25
    starts[0] = True
    for t in range(N_STEPS):
        states = RNNStates(*[tuple(torch.randn(1, N_ENVS, 4) for _ in range(2)) for _ in range(2)])
        obs = rng.standard_normal((N_ENVS, 2)).astype(np.float32)
        if dict_obs:
            obs = {"vec": obs, "goal": rng.integers(0, 2, (N_ENVS,))}
        buf.add(obs, rng.integers(0, 3, (N_ENVS, 1)), rng.standard_normal(N_ENVS), starts[t],
                torch.randn(N_ENVS, 1), torch.randn(N_ENVS), lstm_states=states)
    buf.compute_returns_and_advantage(last_values=torch.zeros(N_ENVS, 1), dones=np.zeros(N_ENVS))
    buf.returns[:] = np.arange(N_ENVS)[None, :] * N_STEPS + np.arange(N_STEPS)[:, None] + 1
    return buf


def _ids(sample: Any) -> np.ndarray:
    """(n_pieces, max_length) flat index + 1 of every padded position (0 where padding)."""
    n_pieces = sample.lstm_states.pi[0].shape[1]
    return sample.returns.numpy().astype(int).reshape(n_pieces, -1)


# ---------------------------------------------------------------------------------------------------- sampler


@pytest.mark.parametrize("minibatch", [CHUNKS, {"sequences": "chunks", "length": 4, "count": 12},
                                       {"sequences": "envs", "count": 2}], ids=["chunks5x3", "chunks4x12", "envs2"])
@pytest.mark.parametrize("dict_obs", [False, True], ids=["vector", "dict"])
def test_every_valid_step_appears_once_per_epoch(minibatch: dict[str, Any], dict_obs: bool) -> None:
    buf = _tagged_buffer(minibatch, dict_obs)
    for _ in range(2):  # two epochs, each a full pass
        batches = list(buf.get())
        assert len(batches) == minibatch["count"]
        seen = np.concatenate([s.returns[s.mask > 0].numpy().astype(int) for s in batches])
        np.testing.assert_array_equal(np.sort(seen), np.arange(1, N_STEPS * N_ENVS + 1))
        assert sum(int(s.mask.sum()) for s in batches) == N_STEPS * N_ENVS


def test_each_sequence_starts_from_its_stored_lstm_state() -> None:
    buf = _tagged_buffer(CHUNKS)
    length = CHUNKS["length"]
    piece_firsts: set[int] = set()
    for sample in buf.get():
        ids = _ids(sample)
        mask = sample.mask.numpy().reshape(ids.shape) > 0
        assert (ids[:, 0] > 0).all()  # a piece never starts with padding
        first = ids[:, 0] - 1
        piece_firsts.update(int(i) for i in first)
        for row, valid in zip(ids, mask, strict=True):
            steps = row[valid] - 1
            np.testing.assert_array_equal(steps, np.arange(steps[0], steps[0] + len(steps)))  # consecutive
            assert len({(s // N_STEPS, (s % N_STEPS) // length) for s in steps}) == 1  # inside one env's chunk
        stored = [getattr(buf, name)[first] for name in _LSTM]  # (n_pieces, n_layers, dim) each
        given = [*sample.lstm_states.pi, *sample.lstm_states.vf]  # (n_layers, n_pieces, dim) each
        for want, got in zip(stored, given, strict=True):
            np.testing.assert_array_equal(got.numpy(), want.swapaxes(0, 1))
    # Every chunk starts a piece (with its stored state), and so does every episode start (where the policy resets).
    episode_firsts = {int(i) for i in np.flatnonzero(buf.episode_starts)}
    assert set(map(int, buf.sampler.starts)) | episode_firsts == piece_firsts


def test_sampler_orders_are_seeded() -> None:
    sampler = SequenceSampler(MinibatchSpec.parse(CHUNKS), N_STEPS, N_ENVS)
    rng = np.random.default_rng(7)
    first, second = sampler.epoch(rng), sampler.epoch(rng)
    assert any(not np.array_equal(a, b) for a, b in zip(first, second, strict=True))  # epochs differ
    again = sampler.epoch(np.random.default_rng(7))
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))  # same seed, same order
    other = sampler.epoch(np.random.default_rng(8))
    assert any(not np.array_equal(a, b) for a, b in zip(first, other, strict=True))


def test_model_orders_depend_on_seed_and_step_only() -> None:
    def orders(seed: int) -> list[list[np.ndarray]]:
        model = _model(SequencePPO, minibatch=CHUNKS, seed=seed)
        drawn: list[list[np.ndarray]] = []
        epoch = model.rollout_buffer.sampler.epoch
        model.rollout_buffer.sampler.epoch = lambda rng: drawn.append(epoch(rng)) or drawn[-1]
        model.learn(2 * N_STEPS * N_ENVS)
        return drawn

    a, b, c = orders(0), orders(0), orders(1)
    assert len(a) == 4  # 2 updates x 2 epochs
    same = [all(np.array_equal(x, y) for x, y in zip(p, q, strict=True)) for p, q in zip(a, b, strict=True)]
    assert all(same)
    assert not all(np.array_equal(x, y) for x, y in zip(a[0], a[1], strict=True))  # the two epochs differ
    assert not all(all(np.array_equal(x, y) for x, y in zip(p, q, strict=True)) for p, q in zip(a, c, strict=True))


def test_resumed_model_draws_the_orders_of_an_uninterrupted_one(tmp_path: Path) -> None:
    def recorder(model: Any) -> list[list[np.ndarray]]:
        drawn: list[list[np.ndarray]] = []
        epoch = model.rollout_buffer.sampler.epoch
        model.rollout_buffer.sampler.epoch = lambda rng: drawn.append(epoch(rng)) or drawn[-1]
        return drawn

    whole = _model(SequencePPO, minibatch=CHUNKS)
    whole_orders = recorder(whole)
    whole.learn(2 * N_STEPS * N_ENVS)
    first = _model(SequencePPO, minibatch=CHUNKS)
    first.learn(N_STEPS * N_ENVS)
    first.save(tmp_path / "half.zip")
    resumed = SequencePPO.load(tmp_path / "half.zip", env=_venv(), device="cpu")
    resumed_orders = recorder(resumed)
    resumed.learn(N_STEPS * N_ENVS, reset_num_timesteps=False)
    assert len(resumed_orders) == 2 and len(whole_orders) == 4
    for p, q in zip(whole_orders[2:], resumed_orders, strict=True):
        assert all(np.array_equal(x, y) for x, y in zip(p, q, strict=True))


def test_episode_start_inside_a_chunk_resets_the_state() -> None:
    """At the rollout's parameters, re-evaluating the minibatches gives back the log-probs and values the rollout
    computed step by step, with its resets; that fails when the resets inside chunks are dropped."""
    model = _model(SequencePPO, minibatch={"sequences": "chunks", "length": 8, "count": 2})
    _collect(model)
    buf = model.rollout_buffer
    starts = buf.episode_starts.copy()  # (n_steps, n_envs), before get() flattens it
    assert starts[1:8].any() and starts[9:16].any()  # episode starts strictly inside chunks [0, 8) and [8, 16)
    inner, mismatched = 0, 0
    for sample in buf.get():
        with torch.no_grad():
            values, log_prob, _ = model.policy.evaluate_actions(
                sample.observations, sample.actions.long().flatten(), sample.lstm_states, sample.episode_starts)
            _, no_reset, _ = model.policy.evaluate_actions(
                sample.observations, sample.actions.long().flatten(), sample.lstm_states,
                torch.zeros_like(sample.episode_starts))
        mask = sample.mask > 0
        torch.testing.assert_close(log_prob[mask], sample.old_log_prob[mask], rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(values.flatten()[mask], sample.old_values[mask], rtol=1e-5, atol=1e-5)
        # A piece that starts at an inner episode start: without the reset it continues the old episode's state.
        inner_pieces = (sample.episode_starts.reshape(sample.lstm_states.pi[0].shape[1], -1)[:, 0] > 0)
        inner += int(inner_pieces.sum())
        mismatched += int(((no_reset - sample.old_log_prob).abs()[mask] > 1e-4).sum())
    assert inner > 0 and mismatched > 0


def test_padded_steps_carry_no_loss(monkeypatch: pytest.MonkeyPatch) -> None:
    """Overwriting every padded position with noise changes neither the losses nor the gradients."""
    model = _model(SequencePPO, minibatch=CHUNKS)
    _collect(model)
    twin = _model(SequencePPO, minibatch=CHUNKS)
    _copy_rollout(model, twin)
    clean_grads, clean_losses = _train_recording(model)

    buf, get_samples = twin.rollout_buffer, twin.rollout_buffer._get_samples
    padded = []

    def noisy_samples(*args: Any, **kwargs: Any) -> Any:
        sample = get_samples(*args, **kwargs)
        pad = sample.mask == 0
        padded.append(int(pad.sum()))
        noise = torch.Generator().manual_seed(len(padded))

        def fill(t: torch.Tensor, scale: float = 3.0) -> torch.Tensor:
            t = t.clone()
            rows = pad.reshape(pad.shape[0], *([1] * (t.dim() - 1))).expand_as(t)
            t[rows] = (scale * torch.randn(t.shape, generator=noise))[rows]
            return t

        return sample._replace(observations=fill(sample.observations), old_values=fill(sample.old_values),
                               old_log_prob=fill(sample.old_log_prob, 1.0), advantages=fill(sample.advantages),
                               returns=fill(sample.returns), actions=torch.where(pad[:, None], 2.0, sample.actions))

    monkeypatch.setattr(buf, "_get_samples", noisy_samples)
    noisy_grads, noisy_losses = _train_recording(twin)
    assert sum(padded) > 0  # the chunks and episode splits did leave padding to corrupt
    for key, value in clean_losses.items():
        assert noisy_losses[key] == pytest.approx(value, rel=1e-6, abs=1e-9), key
    for clean, noisy in zip(clean_grads, noisy_grads, strict=True):
        for name in clean:
            assert _rel(noisy[name], clean[name]) < 1e-6, name


# ---------------------------------------------------------------------------------------------------- equivalence


@pytest.mark.parametrize("dict_obs", [False, True], ids=["vector", "dict"])
def test_one_set_of_whole_env_sequences_equals_stock_whole_rollout(
    dict_obs: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    # One epoch: one optimiser step on the same rollout at the same parameters. (After a step, Adam's g / |g|
    # turns float-rounding differences of near-zero gradient elements into parameter differences.)
    stock = _model(RecurrentPPO, dict_obs, batch_size=N_STEPS * N_ENVS, n_epochs=1)
    ours = _model(SequencePPO, dict_obs, minibatch=ENVS_ONE_BATCH, n_epochs=1)
    for a, b in zip(stock.policy.state_dict().values(), ours.policy.state_dict().values(), strict=True):
        assert torch.equal(a, b)  # same seed, same initial network
    _collect(stock)
    _copy_rollout(stock, ours)
    # Stock get() rotates the rollout at a random split, which cuts one sequence in two (truncating its gradient);
    # split 0 is the plain env-major order.
    monkeypatch.setattr(np.random, "randint", lambda *args, **kwargs: 0)
    stock_grads, stock_losses = _train_recording(stock)
    our_grads, our_losses = _train_recording(ours)
    assert len(stock_grads) == len(our_grads) == 1
    assert set(stock_losses) == set(our_losses) and len(stock_losses) == 4
    for key, value in stock_losses.items():
        # The policy loss at ratio 1 is minus the mean of the normalised (unit-scale) advantages: 0 up to rounding,
        # which the order of the sequences changes, so it and the total are compared on that unit scale.
        scale = 1.0 if key in ("train/policy_gradient_loss", "train/loss") else abs(value)
        assert abs(our_losses[key] - value) <= 1e-5 * scale, key
    for want, got in zip(stock_grads, our_grads, strict=True):
        assert set(want) == set(got)
        for name in want:
            assert _rel(got[name], want[name]) < 1e-5, name


def test_chunks_truncate_gradients_unlike_the_whole_rollout(monkeypatch: pytest.MonkeyPatch) -> None:
    """Negative control for the equivalence test: short chunks in one minibatch give a measurably different
    gradient (backpropagation through time stops at chunk starts), so 1e-5 is a real bar."""
    stock = _model(RecurrentPPO, batch_size=N_STEPS * N_ENVS)
    chunks = _model(SequencePPO, minibatch={"sequences": "chunks", "length": 2, "count": 1})
    _collect(stock)
    _copy_rollout(stock, chunks)
    monkeypatch.setattr(np.random, "randint", lambda *args, **kwargs: 0)
    stock_grads, _ = _train_recording(stock)
    chunk_grads, _ = _train_recording(chunks)
    assert max(_rel(chunk_grads[0][n], stock_grads[0][n]) for n in stock_grads[0] if "lstm" in n) > 1e-3


# ---------------------------------------------------------------------------------------------------- model, recipe


def test_save_and_load_keep_the_minibatches(tmp_path: Path) -> None:
    model = _model(SequencePPO, dict_obs=True, minibatch=CHUNKS, seed=None)
    model.learn(N_STEPS * N_ENVS)
    model.save(tmp_path / "m.zip")
    loaded = SequencePPO.load(tmp_path / "m.zip", env=_venv(dict_obs=True), device="cpu")
    assert isinstance(loaded.rollout_buffer, SequenceDictRolloutBuffer)
    assert loaded.minibatch == MinibatchSpec.parse(CHUNKS).to_dict() and loaded.batch_size is None
    assert loaded.order_seed == model.order_seed  # drawn once without a seed, then kept
    assert loaded.policy._process_sequence is lstm_over_pieces
    loaded.learn(N_STEPS * N_ENVS, reset_num_timesteps=False)


class _CountingLSTM(torch.nn.LSTM):
    calls = 0

    def forward(self, *args: Any, **kwargs: Any) -> Any:
        type(self).calls += 1
        return super().forward(*args, **kwargs)


@pytest.mark.parametrize("inner_start", [False, True], ids=["starts-at-first-steps", "start-inside-a-sequence"])
def test_fused_lstm_equals_the_per_step_loop(inner_start: bool) -> None:
    from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy

    torch.manual_seed(0)
    n_seq, length, dim, hidden = 5, 7, 6, 4
    lstm = _CountingLSTM(dim, hidden)
    features = torch.randn(n_seq * length, dim, requires_grad=True)
    states = (torch.randn(1, n_seq, hidden), torch.randn(1, n_seq, hidden))
    starts = torch.zeros(n_seq, length)
    starts[[0, 3], 0] = 1.0  # two pieces begin an episode, the others continue from their stored state
    if inner_start:
        starts[2, 4] = 1.0
    results = []
    for fn in (RecurrentActorCriticPolicy._process_sequence, lstm_over_pieces):
        _CountingLSTM.calls = 0
        lstm.zero_grad()
        features.grad = None
        out, (h, c) = fn(features, states, starts.flatten(), lstm)
        (out.square().sum() + h.sum() + c.sum()).backward()
        results.append((out.detach(), h.detach(), c.detach(), features.grad.clone(),
                        [p.grad.clone() for p in lstm.parameters()], _CountingLSTM.calls))
    (loop_out, loop_h, loop_c, loop_fg, loop_pg, loop_calls), (out, h, c, fg, pg, calls) = results
    assert loop_calls == length and calls == (length if inner_start else 1)
    for got, want in ((out, loop_out), (h, loop_h), (c, loop_c), (fg, loop_fg), *zip(pg, loop_pg, strict=True)):
        torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6)


def test_sequence_ppo_rejects_batch_size_and_a_missing_minibatch() -> None:
    with pytest.raises(ValueError, match="batch_size"):
        _model(SequencePPO, minibatch=CHUNKS, batch_size=32)
    with pytest.raises(ValueError, match="minibatch"):
        _model(SequencePPO)


def _recipe(tmp_path: Path, extra: str) -> Path:
    path = tmp_path / "r.yaml"
    path.write_text(f'"*": {{policy: MlpLstmPolicy, n_steps: 16, {extra}}}\n')
    return path


def test_recipe_minibatch_key(tmp_path: Path) -> None:
    recipe = load_recipe(str(_recipe(tmp_path, "minibatch: {sequences: chunks, length: 5, count: 3}")), "Fake/x")
    assert recipe.algo_class() is SequencePPO
    assert recipe.learner_kwargs(N_ENVS)["minibatch"] == {"sequences": "chunks", "length": 5, "count": 3}
    assert "batch_size" not in recipe.learner_kwargs(N_ENVS)
    assert recipe.to_dict()["minibatch"] == {"sequences": "chunks", "length": 5, "count": 3}
    model = recipe.algo_class()(recipe.policy, _venv(), seed=0, device="cpu", **recipe.learner_kwargs(N_ENVS))
    assert isinstance(model.rollout_buffer, SequenceRolloutBuffer)
    # 1 env x 4 chunks of 5 cannot fill 5 minibatches: caught when the kwargs are made, before any env starts.
    too_many = load_recipe(str(_recipe(tmp_path, "minibatch: {sequences: chunks, length: 5, count: 5}")), "Fake/x")
    with pytest.raises(ValueError, match=r"minibatch\.count"):
        too_many.learner_kwargs(1)
    # 16 steps in chunks of 5 end with a 1-step chunk; 6 minibatches of 8 chunks put it alone in one.
    lone = load_recipe(str(_recipe(tmp_path, "minibatch: {sequences: chunks, length: 5, count: 6}")), "Fake/x")
    with pytest.raises(ValueError, match="minibatch of 1 step"):
        lone.learner_kwargs(2)
    lone.learner_kwargs(4)  # 16 chunks in 6 minibatches: at least 2 chunks each


def test_paper_recipe_stays_stock_and_default_deals_chunks() -> None:
    for env_id in ("Tolman/CrossMaze-v0", "Tolman/RoomSeen-v0"):
        paper = load_recipe("paper", env_id)  # the paper's learner: sb3-contrib's own minibatches
        assert paper.minibatch is None and paper.algo_class() is RecurrentPPO
        assert "minibatch" not in paper.learner_kwargs(8)
        default = load_recipe("default", env_id)  # the re-tuned default (docs/training.md, "Re-tuning the default")
        assert default.algo_class() is SequencePPO and "batch_size" not in default.learner_kwargs(8)
        assert default.learner_kwargs(8)["minibatch"] == {"sequences": "chunks", "length": 32, "count": 4}
    maze = load_recipe("default", "Tolman/CrossMaze-v0").hyperparams
    assert maze["n_epochs"] == 4
    room = load_recipe("default", "Tolman/RoomSeen-v0").hyperparams
    # eight epochs per room rollout: K-room-auxr-e8 (results/tuning-maze/README.md)
    assert (room["learning_rate"], room["ent_coef"], room["n_epochs"]) == (5e-4, 0.03, 8)


@pytest.mark.parametrize(("extra", "match"), [
    ("minibatch: {sequences: steps, count: 2}", r"minibatch\.sequences"),
    ("minibatch: {sequences: chunks, count: 2}", r"minibatch\.length"),
    ("minibatch: {sequences: envs, length: 8, count: 2}", r"minibatch\.length"),
    ("minibatch: {sequences: envs}", r"minibatch\.count"),
    ("minibatch: {sequences: envs, count: 0}", r"minibatch\.count"),
    ("minibatch: {sequences: chunks, length: 2.5, count: 2}", r"minibatch\.length"),
    ("minibatch: {sequences: envs, count: 2, shuffle: true}", r"minibatch: unknown keys \['shuffle'\]"),
    ("minibatch: chunks", "minibatch must be a mapping"),
    ("batch_size: 32, minibatch: {sequences: envs, count: 2}", "minibatch replaces batch_size"),
])
def test_bad_minibatch_rejected(tmp_path: Path, extra: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        load_recipe(str(_recipe(tmp_path, extra)), "Fake/x")
