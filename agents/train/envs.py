"""Building training and evaluation envs: kwargs, the unshaped Monitor, vectorisation, held-out splits."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from tolman.agents.train.config import VEC_ENV_KINDS
from tolman.registry import default_env_kwargs, env_accepts
from tolman.spec import EvalSplit
from tolman.wrappers import RewardWrapperSpec

__all__ = [
    "EvalSplit",
    "UnshapedMonitor",
    "VEC_ENV_KINDS",
    "build_env",
    "check_env_id",
    "default_start_method",
    "default_env_kwargs",
    "env_accepts",
    "eval_split_for",
    "learner_env_kwargs",
    "make_vec_env",
]


def check_env_id(env_id: str) -> str:
    """The bare registered id of ``env_id``; Gymnasium's ``module:Id`` form imports ``module`` first, so a
    maze registered by the user's own module exists in this process.

    :raises ValueError: the module does not import, or the id is not registered (the message lists the tolman
        ids).
    """
    import tolman  # noqa: F401  (registers the Tolman/* ids)
    from tolman.registry import env_ids, resolve_env_id

    bare = resolve_env_id(env_id)
    if bare not in gym.registry:
        raise ValueError(f"unknown env {env_id!r}; known envs: {', '.join(env_ids())} (an id from your own "
                         "module is written module:Id)")
    return bare


def learner_env_kwargs(env_id: str, gamma: float, *layers: dict[str, Any]) -> dict[str, Any]:
    """The env kwargs a learner trains with: ``layers`` merged left to right, then ``shaping_gamma`` = the
    learner's ``gamma`` where the env takes it (PBRS preserves optimal policies only with the learner's γ)."""
    kwargs: dict[str, Any] = {}
    for layer in layers:
        kwargs.update(layer)
    if env_accepts(env_id, "shaping_gamma"):
        kwargs["shaping_gamma"] = gamma
    return kwargs


class UnshapedMonitor(Monitor):
    """SB3's Monitor, but the episode return it reports is the **unshaped** task reward.

    ``info["episode"]["r"]`` is the sum of ``info["sparse_reward"]`` (what the paper's tables compare),
    ``["shaped_r"]`` the sum of the rewards the learner actually got, and ``["is_success"]`` the final
    success flag, so every schedule logs the same quantity.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env, filename=None, allow_early_resets=True)
        self._shaped: list[float] = []

    def reset(self, **kwargs: Any) -> Any:
        self._shaped = []
        return super().reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self.needs_reset:
            raise RuntimeError("Tried to step environment that needs reset")
        observation, reward, terminated, truncated, info = self.env.step(action)
        self.rewards.append(float(info.get("sparse_reward", reward)))
        self._shaped.append(float(reward))
        if terminated or truncated:
            self.needs_reset = True
            ep_rew = sum(self.rewards)
            ep_len = len(self.rewards)
            elapsed = time.time() - self.t_start
            info["episode"] = {
                "r": round(ep_rew, 6),
                "l": ep_len,
                "t": round(elapsed, 6),
                "shaped_r": round(sum(self._shaped), 6),
                "is_success": bool(info.get("is_success", False)),
            }
            self.episode_returns.append(ep_rew)
            self.episode_lengths.append(ep_len)
            self.episode_times.append(elapsed)
        self.total_steps += 1
        return observation, reward, terminated, truncated, info


@dataclass(frozen=True)
class _EnvFactory:
    """A picklable env constructor (SubprocVecEnv ships it to spawned workers).

    It carries the parent's ``EnvSpec``, not just the id, so ids registered only in the parent (test fakes)
    also build in a fresh worker.
    """

    spec: Any
    kwargs: dict[str, Any]
    monitor: bool = True
    #: wrap the env in :class:`tolman.wrappers.RewardSchedule`, which then takes the ``reward`` kwarg
    wrapper: RewardWrapperSpec | None = None

    def __call__(self) -> gym.Env:
        if mp.parent_process() is not None:
            # Workers leave SIGINT/SIGTERM to the trainer, which checkpoints and then closes them; a
            # Ctrl-C to the process group must not kill them under it mid-step.
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
        import tolman  # noqa: F401  (registers the ids in a fresh worker)

        env = build_env(self.spec, self.kwargs, self.wrapper)
        return UnshapedMonitor(env) if self.monitor else env


def build_env(spec: Any, kwargs: dict[str, Any], wrapper: RewardWrapperSpec | None = None) -> gym.Env:
    """``gym.make(spec, **kwargs)``; with ``wrapper``, the env is made without ``reward`` and wrapped in
    :class:`tolman.wrappers.RewardSchedule` in that mode (the env's own reward is its sparse reward)."""
    if wrapper is None:
        return gym.make(spec, **kwargs)
    kwargs = dict(kwargs)
    reward = kwargs.pop("reward", "sparse")
    return wrapper.wrap(gym.make(spec, **kwargs), reward)


def default_start_method() -> str:
    """forkserver where available (fast and safe with torch threads), else spawn; never fork."""
    return "forkserver" if sys.platform.startswith("linux") else "spawn"


def make_vec_env(
    env_id: str,
    kwargs: dict[str, Any],
    n_envs: int,
    *,
    vec_env: str = "shared",
    workers: int | None = None,
    in_process: bool = True,
    start_method: str | None = None,
    monitor: bool = True,
    wrapper: RewardWrapperSpec | None = None,
) -> VecEnv:
    """``n_envs`` copies of ``env_id`` with ``kwargs``, each in an :class:`UnshapedMonitor`.

    :param wrapper: build each env in :class:`tolman.wrappers.RewardSchedule` (:func:`build_env`): an env that does
        not shape its own rewards.

    :param vec_env: one of :data:`VEC_ENV_KINDS`: ``"shared"`` (``workers`` processes, each stepping a block of
        envs, observations in shared memory: :class:`~tolman.agents.train.vec_env.SharedMemoryVecEnv`),
        ``"subproc"`` (SB3's one process per env) or ``"dummy"`` (in-process, for tests and eval). A dead worker
        cannot hang ``close()`` of either multi-process kind (:mod:`tolman.agents.train.vec_env_guard`).
    :param workers: blocks of envs of ``"shared"``, each stepped by one process; default the CPU count (capped at
        ``n_envs``).
    :param in_process: ``"shared"`` steps its first block in this process (the others in worker processes).
    """
    if vec_env not in VEC_ENV_KINDS:
        raise ValueError(f"vec_env must be one of {', '.join(VEC_ENV_KINDS)}, got {vec_env!r}")
    spec = gym.spec(env_id)
    factories: list[Callable[[], gym.Env]] = [_EnvFactory(spec, dict(kwargs), monitor, wrapper) for _ in range(n_envs)]
    if vec_env == "dummy":
        return DummyVecEnv(factories)
    method = start_method or default_start_method()
    if method == "forkserver":
        # The server imports torch/SB3/pybullet once; each worker forks from it instead of importing them again
        # (seconds per worker on a small CPU, and shared pages instead of ~300 MB each).
        mp.set_forkserver_preload(["tolman.agents.train.envs", "tolman.agents.train.vec_env",
                                   "tolman.mazes.cross_maze"])
    if vec_env == "shared":
        from tolman.agents.train.vec_env import SharedMemoryVecEnv

        return SharedMemoryVecEnv(factories, workers=workers or cpu_count(), in_process=in_process,
                                  start_method=method)
    from tolman.agents.train.vec_env_guard import GuardedSubprocVecEnv

    return GuardedSubprocVecEnv(factories, start_method=method)


def eval_split_for(env_id: str) -> EvalSplit:
    """The held-out split of ``env_id`` from its :class:`~tolman.spec.MazeSpec`, with ``env_id`` filled in.

    Ids registered only with Gymnasium (test fakes) have no spec and are evaluated on themselves, as is a spec
    registered with ``EvalSplit.training_env()``; the split label ``"train"`` says so, and the trainer records
    and warns about it.
    """
    from tolman.registry import get_spec, resolve_env_id

    spec = get_spec(env_id)
    split = spec.eval_split if spec is not None else EvalSplit.training_env()
    return split.resolved(resolve_env_id(env_id))


def spec_less_observation_space(env_id: str, env_kwargs: dict[str, Any]) -> Any:
    """The observation space of an env without a tolman spec (for the recipe's ``vector`` section), or None: a
    tolman env (its family picks its section) or one that does not build (the trainer's ``check_env_builds`` and
    the sweep's env check say why, with the final kwargs)."""
    from tolman.registry import get_spec

    if get_spec(env_id) is not None:
        return None
    try:
        env = gym.make(env_id, **{k: v for k, v in env_kwargs.items() if k != "reward"})
    except Exception:  # reported by the callers' own build check
        return None
    try:
        return env.observation_space
    finally:
        env.close()


def cpu_count() -> int:
    """CPUs this process may use (the affinity mask, not the machine's total)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1
