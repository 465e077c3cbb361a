"""The frozen probe batch and RecurrentPPO's loss on it, for the loss landscape and sharpness.

**The batch** is a rollout as sb3-contrib's ``collect_rollouts`` gathers it, by one *collector* checkpoint, frozen
to disk (``probes/probe_batch.npz``): ``n_envs`` sequences of ``n_steps``, each begun after ``warmup`` steps so it
starts mid-episode like a real rollout, stored **with the actor's and critic's LSTM states at its first step**.
Truncated episodes are bootstrapped with the critic's value of the final observation, as SB3 does. Advantages (GAE)
and returns are computed **once**, when the batch is frozen, from the collector's values; so are the old
log-probabilities. The loss coefficients (clip range, ``vf_coef``, ``ent_coef``, advantage normalisation) are the
collector's too, so every checkpoint is measured with one and the same function of θ.

**The loss** is sb3-contrib's clipped PPO objective, term for term (``ppo_recurrent.py``, ``train()``)::

    loss = policy_loss + ent_coef · entropy_loss + vf_coef · value_loss,   entropy_loss = −mean(entropy)

with the advantages normalised over the whole batch (PPO does it per minibatch; the batch is one minibatch).
``term`` selects ``loss`` (default), ``policy_loss``, ``value_loss`` or ``entropy``. Sequences are cut at episode
starts and evaluated as one padded batch by ``policy.evaluate_actions`` (no per-step loop), which a test checks
against sb3-contrib's own per-sequence evaluation.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from sb3_contrib.common.recurrent.type_aliases import RNNStates
from torch import nn

from tolman.atomic import write_bytes_atomic
from tolman.probes.defaults import TERMS
from tolman.probes.loader import Agent, ProbeRun
from tolman.probes.replay import obs_len, obs_slice, segment_layout
from tolman.validation import positive_int

__all__ = ["TERMS", "BatchLoss", "BatchSettings", "ProbeBatch", "collect_batch", "compute_gae", "frozen_batch",
           "sharpness"]


@dataclass
class ProbeBatch:
    """``n_envs`` rollout sequences of ``n_steps`` each; per-step arrays are ``(n_envs, n_steps, ...)``.

    ``initial_pi``/``initial_vf`` are the actor's/critic's ``(h, c)`` LSTM states, each ``(layers, n_envs,
    hidden)``, before each sequence's first step. ``meta`` holds the loss coefficients and provenance.
    """

    obs: np.ndarray | dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    episode_starts: np.ndarray
    values: np.ndarray
    log_probs: np.ndarray
    advantages: np.ndarray
    returns: np.ndarray
    initial_pi: tuple[np.ndarray, np.ndarray]
    initial_vf: tuple[np.ndarray, np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)

    _ARRAYS = ("actions", "rewards", "episode_starts", "values", "log_probs", "advantages", "returns")

    def save(self, path: Path) -> Path:
        arrays: dict[str, np.ndarray] = {name: getattr(self, name) for name in self._ARRAYS}
        if isinstance(self.obs, dict):
            arrays.update({f"obs__{k}": v for k, v in self.obs.items()})
        else:
            arrays["obs"] = self.obs
        arrays.update(pi_h=self.initial_pi[0], pi_c=self.initial_pi[1], vf_h=self.initial_vf[0],
                      vf_c=self.initial_vf[1], meta=np.array(json.dumps(self.meta)))
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)
        return write_bytes_atomic(path, buffer.getvalue())

    @classmethod
    def load(cls, path: Path) -> ProbeBatch:
        try:
            with np.load(Path(path), allow_pickle=False) as data:
                obs_keys = sorted(k for k in data.files if k.startswith("obs__"))
                obs: Any = {k.removeprefix("obs__"): data[k] for k in obs_keys} if obs_keys else data["obs"]
                return cls(obs=obs, initial_pi=(data["pi_h"], data["pi_c"]), initial_vf=(data["vf_h"], data["vf_c"]),
                           meta=json.loads(str(data["meta"])), **{n: data[n] for n in cls._ARRAYS})
        except (OSError, ValueError, KeyError, EOFError) as exc:
            raise ValueError(f"{path} is not a probe batch ({type(exc).__name__}: {exc})") from None


def compute_gae(rewards: np.ndarray, values: np.ndarray, episode_starts: np.ndarray, last_value: float,
                last_done: bool, gamma: float, gae_lambda: float) -> tuple[np.ndarray, np.ndarray]:
    """GAE(λ) advantages and returns of one sequence, as SB3's ``RolloutBuffer.compute_returns_and_advantage``."""
    n = len(rewards)
    advantages = np.zeros(n, dtype=np.float64)
    last_gae = 0.0
    for t in reversed(range(n)):
        if t == n - 1:
            not_done, next_value = 1.0 - float(last_done), float(last_value)
        else:
            not_done, next_value = 1.0 - float(episode_starts[t + 1]), float(values[t + 1])
        delta = rewards[t] + gamma * next_value * not_done - values[t]
        last_gae = delta + gamma * gae_lambda * not_done * last_gae
        advantages[t] = last_gae
    return advantages, advantages + values


def _coefficients(model: Any) -> dict[str, Any]:
    progress = float(getattr(model, "_current_progress_remaining", 1.0))
    clip_vf = model.clip_range_vf(progress) if callable(model.clip_range_vf) else model.clip_range_vf
    return {"gamma": float(model.gamma), "gae_lambda": float(model.gae_lambda),
            "clip_range": float(model.clip_range(progress)),
            "clip_range_vf": None if clip_vf is None else float(clip_vf),
            "ent_coef": float(model.ent_coef), "vf_coef": float(model.vf_coef),
            "normalize_advantage": bool(model.normalize_advantage)}


def collect_batch(agent: Agent, run: ProbeRun, *, n_envs: int = 2, n_steps: int = 256, warmup: int = 16,
                  seed: int = 0, reward: str = "sparse") -> ProbeBatch:
    """Roll the collector ``agent`` out in ``n_envs`` copies of ``run``'s env (reward mode ``reward``, env ``e``
    seeded ``seed + e``) and freeze the rollout; see the module docstring.

    This is not :func:`tolman.probes.trajectory.play_episodes`, the probes' other rollout loop, on purpose: a
    frozen batch is what sb3-contrib's ``collect_rollouts`` would gather, so each step runs the whole policy
    (``policy(...)``: actions *and* values, log-probs and the critic's LSTM state, which GAE and the time-out
    bootstrap need), samples through torch's global RNG as SB3 does (under ``fork_rng``; ``play_episodes`` samples
    the actor's distribution with a generator of its own, so sharing its loop would change every action and so
    every landscape and sharpness number), and steps fixed-length sequences across episode ends with the env
    reset as a VecEnv does, where ``play_episodes`` plays whole episodes. What the two loops do alike is shared:
    an observation becomes the policy's input by :meth:`Agent.obs_tensor`, a rollout starts from
    :meth:`Agent.zero_state`.
    """
    positive_int("--batch-envs", n_envs)
    if positive_int("--batch-steps", n_steps) < 2:
        raise ValueError(f"--batch-steps must be >= 2, got {n_steps!r}")
    positive_int("--warmup", warmup, allow_zero=True)
    model, policy = agent.model, agent.model.policy
    policy.set_training_mode(False)
    coef = _coefficients(model)
    seqs: list[dict[str, Any]] = []
    tensor = agent.obs_tensor

    with torch.random.fork_rng(devices=[]):  # policy(...) samples with torch's global RNG: seed it, restore it after
        torch.manual_seed(seed)
        for e in range(n_envs):
            env = run.make_env(reward=reward)
            try:
                obs, _ = env.reset(seed=seed + e)
                states = RNNStates(agent.zero_state(), agent.zero_state())
                start = True
                rec: dict[str, list[Any]] = {k: [] for k in ("obs", "actions", "rewards", "starts", "values",
                                                              "log_probs")}
                initial = states
                for t in range(warmup + n_steps):
                    if t == warmup:
                        initial = states
                    with torch.no_grad():
                        actions, values, log_probs, new_states = policy(
                            tensor(obs), states, torch.tensor([float(start)]))
                    action = int(actions.reshape(-1)[0])
                    next_obs, r, terminated, truncated, _ = env.step(action)
                    r = float(agent.normalize_reward(np.array([r], dtype=np.float64))[0])
                    if truncated and not terminated:  # bootstrap a time-out with V(final obs), as SB3 does
                        with torch.no_grad():
                            r += coef["gamma"] * float(policy.predict_values(
                                tensor(next_obs), new_states.vf, torch.tensor([0.0])).reshape(-1)[0])
                    if t >= warmup:
                        rec["obs"].append(obs)
                        rec["actions"].append(action)
                        rec["rewards"].append(r)
                        rec["starts"].append(start)
                        rec["values"].append(float(values.reshape(-1)[0]))
                        rec["log_probs"].append(float(log_probs.reshape(-1)[0]))
                    start = terminated or truncated
                    obs = env.reset()[0] if start else next_obs
                    states = new_states
                with torch.no_grad():
                    last_value = float(policy.predict_values(tensor(obs), states.vf,
                                                             torch.tensor([float(start)])).reshape(-1)[0])
            finally:
                env.close()
            values_arr = np.array(rec["values"])
            adv, ret = compute_gae(np.array(rec["rewards"]), values_arr, np.array(rec["starts"]), last_value, start,
                                   coef["gamma"], coef["gae_lambda"])
            seqs.append({**rec, "advantages": adv, "returns": ret, "initial": initial})

    def stack_obs(items: list[Any]) -> Any:
        if isinstance(items[0], dict):
            return {k: np.stack([np.asarray(o[k]) for o in items]) for k in items[0]}
        return np.stack([np.asarray(o) for o in items])

    per_env_obs = [stack_obs(s["obs"]) for s in seqs]
    obs_all = ({k: np.stack([o[k] for o in per_env_obs]) for k in per_env_obs[0]} if isinstance(per_env_obs[0], dict)
               else np.stack(per_env_obs))
    cat_state = lambda which, i: np.concatenate([s["initial"][which][i].numpy() for s in seqs], axis=1)  # noqa: E731
    env_id, kwargs = run.env_spec("train")
    meta = {**coef, "collector_step": agent.step, "collector_run": str(run.run_dir), "reward": reward,
            "n_envs": n_envs, "n_steps": n_steps, "warmup": warmup, "seed": seed, "env_id": env_id,
            "env_kwargs": kwargs}
    return ProbeBatch(
        obs=obs_all,
        actions=np.array([s["actions"] for s in seqs], dtype=np.int64),
        rewards=np.array([s["rewards"] for s in seqs]),
        episode_starts=np.array([s["starts"] for s in seqs], dtype=bool),
        values=np.array([s["values"] for s in seqs]),
        log_probs=np.array([s["log_probs"] for s in seqs]),
        advantages=np.array([s["advantages"] for s in seqs]),
        returns=np.array([s["returns"] for s in seqs]),
        initial_pi=(cat_state(0, 0), cat_state(0, 1)),
        initial_vf=(cat_state(1, 0), cat_state(1, 1)),
        meta=meta,
    )


class BatchLoss:
    """``loss(policy)`` → the PPO loss terms of ``policy`` on the frozen ``batch`` (see the module docstring).

    Built once per batch: the padded segment layout and the observation tensor are reused for every θ.
    """

    def __init__(self, batch: ProbeBatch, agent: Agent) -> None:
        self.batch = batch
        self.meta = batch.meta
        n_envs, n_steps = batch.actions.shape
        self.layout = segment_layout(batch.episode_starts)
        slots = np.where(self.layout.valid, self.layout.padded, 0)  # padding repeats a real step; it is masked
        flat_obs = (
            {k: v.reshape(n_envs * n_steps, *v.shape[2:]) for k, v in batch.obs.items()} if isinstance(batch.obs, dict)
            else batch.obs.reshape(n_envs * n_steps, *batch.obs.shape[2:]))
        padded = obs_slice(flat_obs, slots)
        self.obs = agent.obs_tensor(padded)
        assert obs_len(padded) == len(slots)
        self.actions = torch.as_tensor(batch.actions.reshape(-1)[slots], dtype=torch.long)
        self.index = torch.as_tensor(self.layout.flat_to_padded)
        layers, _, hidden = batch.initial_pi[0].shape
        as_t = lambda pair: (torch.as_tensor(pair[0]), torch.as_tensor(pair[1]))  # noqa: E731
        self.states = RNNStates(self.layout.initial_state(as_t(batch.initial_pi), layers, hidden),
                                self.layout.initial_state(as_t(batch.initial_vf), layers, hidden))
        self.starts = torch.zeros(len(slots))  # resets are the zero initial states of the segments
        adv = torch.as_tensor(batch.advantages.reshape(-1), dtype=torch.float32)
        if self.meta["normalize_advantage"] and len(adv) > 1:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        self.advantages = adv
        self.old_log_probs = torch.as_tensor(batch.log_probs.reshape(-1), dtype=torch.float32)
        self.old_values = torch.as_tensor(batch.values.reshape(-1), dtype=torch.float32)
        self.returns = torch.as_tensor(batch.returns.reshape(-1), dtype=torch.float32)

    def __call__(self, policy: nn.Module) -> dict[str, torch.Tensor]:
        values, log_prob, entropy = policy.evaluate_actions(self.obs, self.actions, self.states, self.starts)
        values, log_prob = values.flatten()[self.index], log_prob.flatten()[self.index]
        entropy = entropy.flatten()[self.index] if entropy is not None else -log_prob
        clip = self.meta["clip_range"]
        ratio = torch.exp(log_prob - self.old_log_probs)
        clipped = torch.clamp(ratio, 1 - clip, 1 + clip)
        policy_loss = -torch.min(self.advantages * ratio, self.advantages * clipped).mean()
        clip_vf = self.meta.get("clip_range_vf")
        pred = values if clip_vf is None else self.old_values + torch.clamp(values - self.old_values, -clip_vf, clip_vf)
        value_loss = ((self.returns - pred) ** 2).mean()
        entropy_mean = entropy.mean()
        loss = policy_loss - self.meta["ent_coef"] * entropy_mean + self.meta["vf_coef"] * value_loss
        return {"loss": loss, "policy_loss": policy_loss, "value_loss": value_loss, "entropy": entropy_mean}


def sharpness(policy: nn.Module, loss_fn: BatchLoss, rho: float = 0.02, term: str = "loss") -> dict[str, float]:
    """SAM's sharpness ``max_{‖ε‖₂ ≤ ρ} L(θ+ε) − L(θ)`` with the first-order maximiser ``ε̂ = ρ·g/‖g‖₂``
    (Foret et al. 2021, p = q = 2), on a private copy of ``policy``.

    ``ε = 0`` lies in the ball, so the estimate is ``max(L(θ+ε̂), L(θ)) − L(θ)``: never negative, 0 at ρ = 0.
    """
    import copy

    if not rho >= 0:
        raise ValueError(f"--rho must be >= 0, got {rho!r}")
    if term not in TERMS:
        raise ValueError(f"--term must be one of {', '.join(TERMS)}, got {term!r}")
    scratch = copy.deepcopy(policy)
    scratch.set_training_mode(False)
    params = [p for p in scratch.parameters() if p.requires_grad]
    loss = loss_fn(scratch)[term]
    grads = torch.autograd.grad(loss, params, allow_unused=True)
    grads = [torch.zeros_like(p) if g is None else g for p, g in zip(params, grads, strict=True)]
    grad_norm = float(torch.sqrt(sum((g.double() ** 2).sum() for g in grads)))
    base = float(loss.detach())
    if rho == 0 or grad_norm == 0:
        return {"sharpness": 0.0, "loss": base, "loss_perturbed": base, "grad_norm": grad_norm}
    with torch.no_grad():
        for p, g in zip(params, grads, strict=True):
            p.add_(g, alpha=rho / grad_norm)
        perturbed = float(loss_fn(scratch)[term])
    return {"sharpness": max(perturbed - base, 0.0), "loss": base, "loss_perturbed": perturbed,
            "grad_norm": grad_norm}


@dataclass(frozen=True)
class BatchSettings:
    """How a frozen batch is collected (``--batch-envs``, ``--batch-steps``, ``--warmup``, ``--seed``, ``--reward``)."""

    n_envs: int = 2
    n_steps: int = 256
    warmup: int = 16
    seed: int = 0
    reward: str = "sparse"


def frozen_batch(run: ProbeRun, collector: Agent, settings: BatchSettings, path: Path | None = None) -> ProbeBatch:
    """The batch stored at ``path`` (default ``RUN_DIR/probes/probe_batch.npz``) if it was collected by this
    collector with these settings, else a new one, collected and stored there."""
    path = path or run.probe_dir / "probe_batch.npz"
    wanted = {"collector_step": collector.step, "collector_run": str(run.run_dir), "reward": settings.reward,
              "n_envs": settings.n_envs, "n_steps": settings.n_steps, "warmup": settings.warmup, "seed": settings.seed}
    if path.is_file():
        try:
            stored = ProbeBatch.load(path)
        except ValueError:
            stored = None
        if stored is not None and all(stored.meta.get(k) == v for k, v in wanted.items()):
            return stored
    batch = collect_batch(collector, run, n_envs=settings.n_envs, n_steps=settings.n_steps, warmup=settings.warmup,
                          seed=settings.seed, reward=settings.reward)
    batch.save(path)
    return batch


#: The CLI's defaults (``--batch-envs 2 --batch-steps 256 --warmup 16 --seed 0 --reward sparse``).
DEFAULT_BATCH = BatchSettings()
