"""Fixed trajectories: episodes played by a checkpoint under a fixed seed, stored so every probe replays them exactly.

A :class:`Trajectory` is one or more whole episodes laid end to end, with ``episode_starts`` marking where each
begins (the flag SB3's recurrent policies reset their LSTM state on). It keeps the raw observations the agent
acted on, its actions, the ground truth from ``info`` (position, heading, goal) and per-episode success, so replaying
it through any checkpoint needs no env at all.

Episodes are sampled from π with a dedicated ``torch.Generator`` (never torch's global RNG), and the env is seeded
once at the first reset, so the same seed gives the same episodes whatever else the process does.
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.preprocessing import maybe_transpose
from tqdm import tqdm

from tolman.agents.rundir.files import json_default
from tolman.atomic import write_bytes_atomic
from tolman.probes.loader import Agent, ExternalAgent, ProbeRun, warn
from tolman.validation import positive_int

__all__ = ["Episode", "ExternalStepper", "PolicyStepper", "Trajectory", "check_compatible", "parse_steps_range",
           "play_episodes", "record_trajectory"]

#: Steps after which an episode is cut even without a TimeLimit (no registered env comes near it).
MAX_EPISODE_STEPS = 100_000


@dataclass
class Episode:
    """One played episode: per-step arrays aligned with the observation the agent acted on."""

    obs: list[Any]
    actions: list[int]
    positions: list[np.ndarray]
    yaws: list[float]
    goal_index: list[int]
    goal_pos: list[np.ndarray]
    end_position: np.ndarray
    success: bool
    #: The env's ``info`` at the episode's last step (e.g. the rooms' ``touched`` object).
    end_info: dict[str, Any] = field(default_factory=dict)

    @property
    def length(self) -> int:
        return len(self.actions)

    def add_step(self, obs: Any, action: int, info: dict[str, Any], *, keep_obs: bool = True) -> None:
        """Record one step: the observation acted on (a copy, if ``keep_obs``), the action, and the ground truth of
        the ``info`` that came with the observation."""
        if keep_obs:
            self.obs.append({k: np.array(v) for k, v in obs.items()} if isinstance(obs, dict) else np.array(obs))
        self.actions.append(action)
        self.positions.append(np.asarray(info["agent_pos"], dtype=np.float64))
        self.yaws.append(float(info.get("agent_yaw", np.nan)))
        self.goal_index.append(int(info.get("goal_index", -1)))
        self.goal_pos.append(np.asarray(info.get("goal_pos", (np.nan, np.nan)), dtype=np.float64))


def _stack_obs(items: Sequence[Any]) -> np.ndarray | dict[str, np.ndarray]:
    if isinstance(items[0], dict):
        return {k: np.stack([np.asarray(o[k]) for o in items]) for k in items[0]}
    return np.stack([np.asarray(o) for o in items])


@dataclass
class Trajectory:
    """Episodes end to end. Per-step arrays have length ``T``; per-episode arrays length ``E``.

    :ivar obs: raw observations (``(T, ...)``, or a dict of such arrays), None when not kept.
    :ivar actions: ``(T,)`` actions taken at ``obs``.
    :ivar episode_starts: ``(T,)`` True at each episode's first step.
    :ivar episode: ``(T,)`` index of the step's episode.
    :ivar positions: ``(T, 2)`` ``info["agent_pos"]`` at ``obs``; ``yaws`` ``(T,)`` the heading.
    :ivar goal_index: ``(T,)``; ``goal_pos`` ``(T, 2)``.
    :ivar end_positions: ``(E, 2)`` where each episode ended; ``success`` ``(E,)``; ``lengths`` ``(E,)``.
    :ivar meta: JSON-ready provenance: env, kwargs, seed, checkpoint, how the episodes were chosen.
    """

    obs: np.ndarray | dict[str, np.ndarray] | None
    actions: np.ndarray
    episode_starts: np.ndarray
    episode: np.ndarray
    positions: np.ndarray
    yaws: np.ndarray
    goal_index: np.ndarray
    goal_pos: np.ndarray
    end_positions: np.ndarray
    success: np.ndarray
    lengths: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return int(len(self.actions))

    @property
    def n_episodes(self) -> int:
        return int(len(self.lengths))

    @classmethod
    def from_episodes(cls, episodes: Sequence[Episode], meta: dict[str, Any] | None = None) -> Trajectory:
        if not episodes:
            raise ValueError("a trajectory needs at least one episode")
        keep_obs = all(e.obs for e in episodes)
        starts = np.concatenate([np.arange(e.length) == 0 for e in episodes])
        return cls(
            obs=_stack_obs([o for e in episodes for o in e.obs]) if keep_obs else None,
            actions=np.array([a for e in episodes for a in e.actions], dtype=np.int64),
            episode_starts=starts,
            episode=np.concatenate([np.full(e.length, i, dtype=np.int64) for i, e in enumerate(episodes)]),
            positions=np.array([p for e in episodes for p in e.positions], dtype=np.float64).reshape(-1, 2),
            yaws=np.array([y for e in episodes for y in e.yaws], dtype=np.float64),
            goal_index=np.array([g for e in episodes for g in e.goal_index], dtype=np.int64),
            goal_pos=np.array([p for e in episodes for p in e.goal_pos], dtype=np.float64).reshape(-1, 2),
            end_positions=np.array([e.end_position for e in episodes], dtype=np.float64).reshape(-1, 2),
            success=np.array([e.success for e in episodes], dtype=bool),
            lengths=np.array([e.length for e in episodes], dtype=np.int64),
            meta=dict(meta or {}),
        )

    def episode_slice(self, i: int) -> slice:
        start = int(self.lengths[:i].sum())
        return slice(start, start + int(self.lengths[i]))

    def episode_goals(self) -> np.ndarray:
        """``(E,)`` the goal of each episode (its first step's)."""
        return np.array([self.goal_index[self.episode_slice(i).start] for i in range(self.n_episodes)])

    # -------------------------------------------------------------------------------------------- files
    def save(self, path: Path) -> Path:
        """Write as a compressed ``.npz`` (atomically); ``meta`` goes in as a JSON string."""
        arrays: dict[str, np.ndarray] = {}
        if isinstance(self.obs, dict):
            arrays.update({f"obs__{k}": v for k, v in self.obs.items()})
        elif self.obs is not None:
            arrays["obs"] = self.obs
        for name in ("actions", "episode_starts", "episode", "positions", "yaws", "goal_index", "goal_pos",
                     "end_positions", "success", "lengths"):
            arrays[name] = getattr(self, name)
        arrays["meta"] = np.array(json.dumps(self.meta, default=json_default))
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)
        return write_bytes_atomic(path, buffer.getvalue())

    @classmethod
    def load(cls, path: Path) -> Trajectory:
        """:raises ValueError: not a trajectory file."""
        try:
            with np.load(Path(path), allow_pickle=False) as data:
                keys = set(data.files)
                obs_keys = sorted(k for k in keys if k.startswith("obs__"))
                obs: Any = ({k.removeprefix("obs__"): data[k] for k in obs_keys} if obs_keys
                            else (data["obs"] if "obs" in keys else None))
                fields = {name: data[name] for name in ("actions", "episode_starts", "episode", "positions", "yaws",
                                                        "goal_index", "goal_pos", "end_positions", "success",
                                                        "lengths")}
                meta = json.loads(str(data["meta"]))
        except (OSError, ValueError, KeyError, EOFError) as exc:
            raise ValueError(f"--trajectory: {path} is not a trajectory file ({type(exc).__name__}: {exc})") from None
        return cls(obs=obs, meta=meta, **fields)


# ------------------------------------------------------------------------------------------------ playing
class PolicyStepper:
    """Steps a checkpoint's policy one observation at a time, sampling actions with its own generator.

    The distribution comes from ``policy.get_distribution`` with the actor's LSTM state and the episode-start
    flag, exactly what ``model.predict`` computes; only the sampling uses ``generator`` instead of torch's
    global RNG. A model without an LSTM (a PPO zip an external run evaluated) gets ``get_distribution(obs)``.
    """

    def __init__(self, agent: Agent, seed: int, deterministic: bool = False) -> None:
        if not isinstance(agent.model.action_space, spaces.Discrete):
            raise ValueError(f"probes need a Discrete action space, got {agent.model.action_space}")
        self.agent = agent
        self.policy = agent.model.policy
        self.deterministic = deterministic
        self.generator = torch.Generator().manual_seed(int(seed))
        self.state: tuple[torch.Tensor, torch.Tensor] | None = None
        self.policy.set_training_mode(False)

    def act(self, obs: Any, episode_start: bool, info: dict[str, Any] | None = None) -> int:
        obs_t = self.agent.obs_tensor(obs)
        recurrent = hasattr(self.policy, "lstm_hidden_state_shape")
        if self.state is None and recurrent:
            self.state = self.agent.zero_state()
        with torch.no_grad():
            if recurrent:
                dist, self.state = self.policy.get_distribution(
                    obs_t, self.state, torch.tensor([float(episode_start)], dtype=torch.float32))
            else:
                dist = self.policy.get_distribution(obs_t)
            probs = dist.distribution.probs.reshape(-1)
            if self.deterministic:
                return int(torch.argmax(probs))
            return int(torch.multinomial(probs, 1, generator=self.generator))


class ExternalStepper:
    """Steps an external run's policy (:class:`~tolman.probes.loader.ExternalAgent`) one observation at a time,
    through ``tolman evaluate``'s own actor (:class:`~tolman.agents.evaluate.policies.LaneActor`, one lane): a fresh
    policy object, ``reset(seed + k)`` before the ``k``-th episode's first ``act(obs, info)``, its actions checked
    against the action space."""

    def __init__(self, agent: ExternalAgent, env: gym.Env, seed: int) -> None:
        from tolman.agents.evaluate.policies import LaneActor

        if not isinstance(env.action_space, spaces.Discrete):
            raise ValueError(f"probes need a Discrete action space, got {env.action_space}")
        source = agent.source
        policies = source.policies(1, env.observation_space, env.action_space)
        self.actor = LaneActor(policies, env.action_space, seed, source.spec)

    def act(self, obs: Any, episode_start: bool, info: dict[str, Any] | None = None) -> int:
        batch = {k: np.asarray(v)[None] for k, v in obs.items()} if isinstance(obs, dict) else np.asarray(obs)[None]
        return int(self.actor.act(batch, np.array([episode_start]), [dict(info or {})])[0])


def play_episodes(agent: Agent | ExternalAgent, env: gym.Env, n_episodes: int, seed: int, *,
                  deterministic: bool = False, keep_obs: bool = True,
                  stop: Callable[[list[Episode]], bool] | None = None) -> list[Episode]:
    """Play ``n_episodes`` (fewer if ``stop(episodes)`` says so) from ``env`` seeded once with ``seed``; the
    policy samples with a generator seeded with ``seed`` too. An external run's policy
    (:class:`ExternalStepper`) is reset with ``seed + k`` before episode ``k`` and gets each step's ``info``."""
    stepper: PolicyStepper | ExternalStepper
    if isinstance(agent, ExternalAgent):
        stepper = ExternalStepper(agent, env, seed)
    else:
        stepper = PolicyStepper(agent, seed, deterministic)
    episodes: list[Episode] = []
    for i in range(n_episodes):
        obs, info = env.reset(seed=seed) if i == 0 else env.reset()
        ep = Episode([], [], [], [], [], [], np.zeros(2), False)
        for t in range(MAX_EPISODE_STEPS):
            action = stepper.act(obs, t == 0, info)
            ep.add_step(obs, action, info, keep_obs=keep_obs)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        ep.end_position = np.asarray(info["agent_pos"], dtype=np.float64)
        ep.success = bool(info.get("is_success", False))
        ep.end_info = info
        episodes.append(ep)
        if stop is not None and stop(episodes):
            break
    return episodes


def parse_steps_range(text: str | None) -> tuple[int, int] | None:
    """``"2000:3000"`` → ``(2000, 3000)`` (episode lengths, inclusive)."""
    if text is None:
        return None
    low, sep, high = text.partition(":")
    if not sep or not low.isdigit() or not high.isdigit() or not 1 <= int(low) <= int(high):
        raise ValueError(f"--steps-range must be A:B with 1 <= A <= B, got {text!r}")
    return int(low), int(high)


def record_trajectory(run: ProbeRun, *, seed: int = 0, episodes: int = 1, steps_range: tuple[int, int] | None = None,
                      max_episodes: int = 100, split: str = "train", progress: bool = True) -> Trajectory:
    """The trajectory every other probe replays: ``episodes`` successful episodes of the newest valid checkpoint
    (with a length in ``steps_range`` if given), from the env seeded with ``seed``.

    When fewer succeed within ``max_episodes``, it takes the first episodes instead (those in the length range if
    any) and says so, on stderr and in ``meta["fallback"]``.
    """
    positive_int("--episodes", episodes)
    if max_episodes < episodes:
        raise ValueError(f"--episodes must be <= --max-episodes, got {episodes} and {max_episodes}")
    agent = run.load_newest()
    env = run.make_env(split)

    def fits(e: Episode) -> bool:
        return steps_range is None or steps_range[0] <= e.length <= steps_range[1]

    bar = tqdm(total=max_episodes, desc=f"record {run.name}", unit="ep", disable=not progress, leave=False)

    def enough(played: list[Episode]) -> bool:
        bar.update(1)
        return sum(e.success and fits(e) for e in played) >= episodes

    try:
        played = play_episodes(agent, env, max_episodes, seed, stop=enough)
    finally:
        env.close()
        bar.close()
    chosen = [i for i, e in enumerate(played) if e.success and fits(e)][:episodes]
    fallback = None
    if len(chosen) < episodes:
        in_range = [i for i, e in enumerate(played) if fits(e)] or list(range(len(played)))
        chosen = sorted(set(chosen) | set(in_range[: episodes - len(chosen)]))[:episodes]
        fallback = (f"only {sum(e.success and fits(e) for e in played)} of {len(played)} episodes succeeded"
                    f"{'' if steps_range is None else f' with {steps_range[0]}-{steps_range[1]} steps'}; "
                    f"took episode(s) {chosen} instead")
        warn(f"{run.name}: {fallback}")
    env_id, kwargs = run.env_spec(split)
    meta = {"kind": "trajectory", "run": str(run.run_dir), "checkpoint_step": agent.step, "env_id": env_id,
            "env_kwargs": kwargs, "split": split, "seed": seed, "episode_indices": chosen,
            "steps_range": list(steps_range) if steps_range else None, "episodes_played": len(played),
            "fallback": fallback}
    return Trajectory.from_episodes([played[i] for i in chosen], meta)


def check_compatible(traj: Trajectory, run: ProbeRun) -> None:
    """:raises ValueError: the trajectory's observations do not fit the run's observation space."""
    if traj.obs is None:
        raise ValueError("--trajectory: the trajectory holds no observations")
    obs_space, _ = run.spaces
    sample = {k: v[0] for k, v in traj.obs.items()} if isinstance(traj.obs, dict) else traj.obs[0]

    def fits(space: gym.Space, value: np.ndarray) -> bool:
        return space.contains(maybe_transpose(np.asarray(value), space).astype(space.dtype, copy=False)) if \
            isinstance(space, spaces.Box) else space.contains(np.asarray(value).item())

    if isinstance(obs_space, spaces.Dict):
        ok = isinstance(sample, dict) and set(sample) == set(obs_space.spaces) and all(
            fits(obs_space.spaces[k], sample[k]) for k in sample)
    else:
        ok = not isinstance(sample, dict) and fits(obs_space, sample)
    if not ok:
        raise ValueError(f"--trajectory ({traj.meta.get('env_id')}) does not fit {run.name}'s observation space "
                         f"{obs_space}")
