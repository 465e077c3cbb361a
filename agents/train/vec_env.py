"""``SharedMemoryVecEnv``: several envs per worker process, observations in shared memory.

Why not SB3's ``SubprocVecEnv`` (one process per env): on a 2-core machine its 8 workers contend for 2 cores, and
every step pickles 8 observations through 8 pipes and wakes 8 processes. Measured with ``tolman bench train``
(docs/benchmarks.md), that overhead cost more than the envs' own rendering. Here ``workers`` processes (by default
one per core) each own a contiguous block of envs and step them back to back; each worker writes its block's
observations into a shared-memory buffer it created, and sends only rewards, dones and infos through its pipe.

Why not gymnasium's ``AsyncVectorEnv(shared_memory=True)``: it is one env per process as well, it autoresets
under gymnasium's own rule (the reset comes one step *after* the terminal step, and the final observation lives
in ``info``'s ``final_obs``), and SB3's learners need SB3's ``VecEnv`` API, so it would need an adapter that turns
one autoreset rule into the other on every step.

It follows SB3's ``VecEnv`` contract to the letter, the same as ``SubprocVecEnv``: an env that ends an episode is
reset in the same step, the returned observation is the reset's, ``info["terminal_observation"]`` holds the last
one and ``info["TimeLimit.truncated"]`` says whether it was a time limit; ``reset()`` consumes the seeds and options
given by ``seed()`` / ``set_options()``; ``reset_infos`` holds each env's latest reset info. Env ``i`` gets the
same seed and the same actions as env ``i`` of a ``SubprocVecEnv``, so a seeded run is bit-identical on either
(tested).

A worker that dies makes the next ``step_wait`` raise what a broken pipe raises (``EOFError``);
:func:`~tolman.agents.train.vec_env_guard.worker_failure` names the worker and its envs, and ``close()`` returns
within about :data:`~tolman.agents.train.vec_env_guard.CLOSE_TIMEOUT_S` whatever state the workers are in.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from multiprocessing import shared_memory
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import (
    CloudpickleWrapper,
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

__all__ = ["SharedMemoryVecEnv", "split_envs"]

#: Layout of one observation in a worker's buffer: (key or None for a non-Dict space, shape, dtype string).
_Field = tuple[str | None, tuple[int, ...], str]


def split_envs(n_envs: int, workers: int) -> list[range]:
    """Contiguous blocks of env indices, one per worker, sizes differing by at most one (``10, 3`` → 4, 3, 3).

    :raises ValueError: ``n_envs`` or ``workers`` is not a positive int.
    """
    for name, value in (("n_envs", n_envs), ("workers", workers)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive int, got {value!r}")
    workers = min(workers, n_envs)
    base, extra = divmod(n_envs, workers)
    blocks, start = [], 0
    for w in range(workers):
        size = base + (1 if w < extra else 0)
        blocks.append(range(start, start + size))
        start += size
    return blocks


def _fields(space: gym.Space) -> list[_Field]:
    """What one observation of ``space`` stores, key by key (shape and dtype from a sample: a Discrete entry is a
    0-d int64, as ``np.stack`` of the env's ints gives)."""
    if isinstance(space, spaces.Dict):
        return [(key, *_shape_dtype(sub)) for key, sub in space.spaces.items()]
    if isinstance(space, spaces.Tuple):
        raise ValueError("SharedMemoryVecEnv does not take Tuple observation spaces; use vec_env kind 'subproc'")
    return [(None, *_shape_dtype(space))]


def _shape_dtype(space: gym.Space) -> tuple[tuple[int, ...], str]:
    if isinstance(space, spaces.Dict | spaces.Tuple):
        raise ValueError("SharedMemoryVecEnv takes flat Dict observations only; use vec_env kind 'subproc'")
    sample = np.asarray(space.sample())
    return tuple(sample.shape), sample.dtype.str


def _views(buf: memoryview, fields: Sequence[_Field], n: int) -> dict[str | None, np.ndarray]:
    """Arrays of shape ``(n, *shape)`` per field, laid out back to back in ``buf``."""
    views, offset = {}, 0
    for key, shape, dtype in fields:
        dt = np.dtype(dtype)
        count = n * int(np.prod(shape, dtype=np.int64))
        views[key] = np.frombuffer(buf, dtype=dt, count=count, offset=offset).reshape((n, *shape))
        offset += count * dt.itemsize
    return views


def _nbytes(fields: Sequence[_Field], n: int) -> int:
    return sum(n * int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize for _, shape, dtype in fields)


def _worker(remote: Any, parent_remote: Any, env_fns: CloudpickleWrapper) -> None:
    # Import here, as SB3's own worker does: the forkserver preloads this module
    from stable_baselines3.common.env_util import is_wrapped
    from stable_baselines3.common.vec_env.patch_gym import _patch_env

    parent_remote.close()
    envs = [_patch_env(fn()) for fn in env_fns.var]
    fields = _fields(envs[0].observation_space)
    shm = shared_memory.SharedMemory(create=True, size=max(1, _nbytes(fields, len(envs))))
    views = _views(shm.buf, fields, len(envs))
    remote.send((shm.name, fields, envs[0].observation_space, envs[0].action_space))
    try:
        while True:
            try:
                cmd, data = remote.recv()
            except (EOFError, KeyboardInterrupt):
                break
            if cmd == "step":
                rewards, dones, infos, resets = [], [], [], []
                for j, (env, action) in enumerate(zip(envs, data, strict=True)):
                    observation, reward, terminated, truncated, info = env.step(action)
                    done = terminated or truncated
                    info["TimeLimit.truncated"] = truncated and not terminated
                    if done:
                        info["terminal_observation"] = observation
                        observation, reset_info = env.reset()
                        resets.append((j, reset_info))
                    _write(views, j, observation)
                    rewards.append(reward)
                    dones.append(done)
                    infos.append(info)
                remote.send((rewards, dones, infos, resets))
            elif cmd == "reset":
                resets = []
                for j, (env, seed, options) in enumerate(zip(envs, *data, strict=True)):
                    observation, reset_info = env.reset(seed=seed, **({"options": options} if options else {}))
                    _write(views, j, observation)
                    resets.append((j, reset_info))
                remote.send(resets)
            elif cmd == "close":
                break
            else:
                name, args, local = data
                targets = [envs[j] for j in local]
                if cmd == "env_method":
                    remote.send([env.get_wrapper_attr(name)(*args[0], **args[1]) for env in targets])
                elif cmd == "get_attr":
                    remote.send([env.get_wrapper_attr(name) for env in targets])
                elif cmd == "has_attr":
                    remote.send([_has_attr(env, name) for env in targets])
                elif cmd == "set_attr":
                    for env in targets:
                        setattr(env, name, args)
                    remote.send(None)
                elif cmd == "is_wrapped":
                    remote.send([is_wrapped(env, args) for env in targets])
                elif cmd == "render":
                    remote.send([env.render() for env in targets])
                else:
                    raise NotImplementedError(f"`{cmd}` is not implemented in the worker")
    finally:
        for env in envs:
            env.close()
        views.clear()
        try:
            shm.close()  # the parent unlinks it: it may still be reading the last step's observations
        except BufferError:  # a view is still alive somewhere; the mapping goes with the process
            pass
        remote.close()


def _write(views: dict[str | None, np.ndarray], j: int, observation: Any) -> None:
    for key, view in views.items():
        view[j] = observation if key is None else observation[key]


def _has_attr(env: gym.Env, name: str) -> bool:
    try:
        env.get_wrapper_attr(name)
    except AttributeError:
        return False
    return True


class SharedMemoryVecEnv(VecEnv):
    """``len(env_fns)`` envs in ``workers`` processes, each stepping a contiguous block of envs.

    :param env_fns: picklable env constructors, one per env (env ``i`` goes to the worker whose block holds ``i``).
    :param workers: worker processes; more than ``len(env_fns)`` is capped to one env each.
    :param start_method: multiprocessing start method (default forkserver where available, else spawn).
    """

    def __init__(self, env_fns: list[Callable[[], gym.Env]], workers: int,
                 start_method: str | None = None) -> None:
        self.waiting = False
        self.closed = False
        self.blocks = split_envs(len(env_fns), workers)
        if start_method is None:
            start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(start_method)
        self.remotes: list[Any] = []
        self.processes: list[Any] = []
        self._shms: list[shared_memory.SharedMemory] = []
        self._views: list[dict[str | None, np.ndarray]] = []
        try:
            for block in self.blocks:
                remote, work_remote = ctx.Pipe()
                fns = CloudpickleWrapper([env_fns[i] for i in block])
                # daemon: a crashed trainer must not leave workers behind
                process = ctx.Process(target=_worker, args=(work_remote, remote, fns), daemon=True)
                process.start()
                work_remote.close()
                self.remotes.append(remote)
                self.processes.append(process)
            observation_space = action_space = None
            for remote, block in zip(self.remotes, self.blocks, strict=True):
                name, fields, observation_space, action_space = remote.recv()
                shm = shared_memory.SharedMemory(name=name)
                self._shms.append(shm)
                self._views.append(_views(shm.buf, fields, len(block)))
        except BaseException:
            self.close()
            raise
        self._keys = list(self._views[0])
        super().__init__(len(env_fns), observation_space, action_space)

    # ----------------------------------------------------------------- stepping
    def step_async(self, actions: np.ndarray) -> None:
        for remote, block in zip(self.remotes, self.blocks, strict=True):
            remote.send(("step", actions[block.start:block.stop]))
        self.waiting = True

    def step_wait(self) -> VecEnvStepReturn:
        rewards: list[Any] = []
        dones: list[Any] = []
        infos: list[dict[str, Any]] = []
        for remote, block in zip(self.remotes, self.blocks, strict=True):
            r, d, i, resets = remote.recv()
            rewards += r
            dones += d
            infos += i
            for j, reset_info in resets:
                self.reset_infos[block.start + j] = reset_info
        self.waiting = False
        return self._observations(), np.stack(rewards), np.stack(dones), infos

    def reset(self) -> VecEnvObs:
        for remote, block in zip(self.remotes, self.blocks, strict=True):
            remote.send(("reset", ([self._seeds[i] for i in block], [self._options[i] for i in block])))
        for remote, block in zip(self.remotes, self.blocks, strict=True):
            for j, reset_info in remote.recv():
                self.reset_infos[block.start + j] = reset_info
        self._reset_seeds()
        self._reset_options()
        return self._observations()

    def _observations(self) -> VecEnvObs:
        """A fresh copy (SB3 keeps the previous observation while the next step overwrites the buffers)."""
        stacked = {key: np.concatenate([views[key] for views in self._views]) for key in self._keys}
        return stacked[None] if self._keys == [None] else stacked

    # ----------------------------------------------------------------- per-env calls
    def _call(self, cmd: str, name: str, args: Any, indices: VecEnvIndices) -> list[Any]:
        """Send ``cmd`` to the workers holding ``indices``; results in the order of ``indices``."""
        wanted = list(self._get_indices(indices))
        asked = []
        for w, block in enumerate(self.blocks):
            local = [i - block.start for i in wanted if i in block]
            if local:
                self.remotes[w].send((cmd, (name, args, local)))
                asked.append((w, local))
        by_index: dict[int, Any] = {}
        for w, local in asked:
            reply = self.remotes[w].recv()
            for k, j in enumerate(local):
                by_index[self.blocks[w].start + j] = None if reply is None else reply[k]
        return [by_index[i] for i in wanted]

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        return self._call("env_method", method_name, (method_args, method_kwargs), indices)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._call("get_attr", attr_name, None, indices)

    def has_attr(self, attr_name: str) -> bool:
        return all(self._call("has_attr", attr_name, None, None))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._call("set_attr", attr_name, value, indices)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self._call("is_wrapped", "", wrapper_class, indices)

    def get_images(self) -> Sequence[np.ndarray | None]:
        return self._call("render", "", None, None)

    # ----------------------------------------------------------------- closing
    def close(self) -> None:
        if self.closed:
            return
        from tolman.agents.train.vec_env_guard import close_workers

        close_workers(self.remotes, self.processes, self.waiting)
        self.waiting = False
        self._views = []
        for shm in self._shms:
            shm.close()
            try:
                shm.unlink()
            except FileNotFoundError:
                pass
        self._shms = []
        self.closed = True

    def worker_label(self, w: int) -> str:
        """How :func:`~tolman.agents.train.vec_env_guard.worker_failure` names worker ``w``."""
        block = self.blocks[w]
        return f"env worker {w} (envs {block.start}-{block.stop - 1})"
