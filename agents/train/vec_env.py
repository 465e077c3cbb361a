"""``SharedMemoryVecEnv``: the envs in one contiguous block per core, each block stepped back to back by one process.

Why not SB3's ``SubprocVecEnv`` (one process per env): on a 2-core machine its 8 workers contend for 2 cores, and
every step pickles 8 observations through 8 pipes and wakes 8 processes. Here ``workers`` blocks (by default one
per core) each step their envs back to back: the first block in the trainer's own process (``in_process``, the
default: it would otherwise sit idle waiting), every other block in a worker process that writes its observations
into a shared-memory buffer it created and sends only rewards, dones and infos through its pipe. Figures:
docs/benchmarks.md, "tolman bench train".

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


class _Block:
    """A contiguous block of envs stepped back to back, writing observations into ``views`` (in a worker process
    they live in shared memory; the trainer's own block uses plain arrays). SB3's ``SubprocVecEnv`` worker loop,
    one env after another."""

    def __init__(self, envs: list[gym.Env], views: dict[str | None, np.ndarray]) -> None:
        self.envs = envs
        self.views = views

    def step(self, actions: Sequence[Any]) -> tuple[list[Any], list[bool], list[dict[str, Any]], list[Any]]:
        """Rewards, dones, infos and ``(j, reset_info)`` of the envs that ended an episode and were reset."""
        rewards, dones, infos, resets = [], [], [], []
        for j, (env, action) in enumerate(zip(self.envs, actions, strict=True)):
            observation, reward, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated
            if done:
                info["terminal_observation"] = observation
                observation, reset_info = env.reset()
                resets.append((j, reset_info))
            self._write(j, observation)
            rewards.append(reward)
            dones.append(done)
            infos.append(info)
        return rewards, dones, infos, resets

    def reset(self, seeds: Sequence[int | None], options: Sequence[dict[str, Any]]) -> list[Any]:
        resets = []
        for j, (env, seed, option) in enumerate(zip(self.envs, seeds, options, strict=True)):
            observation, reset_info = env.reset(seed=seed, **({"options": option} if option else {}))
            self._write(j, observation)
            resets.append((j, reset_info))
        return resets

    def call(self, cmd: str, name: str, args: Any, local: Sequence[int]) -> list[Any] | None:
        """A per-env request (env_method, get_attr, has_attr, set_attr, is_wrapped, render) on envs ``local``."""
        from stable_baselines3.common.env_util import is_wrapped

        targets = [self.envs[j] for j in local]
        if cmd == "env_method":
            return [env.get_wrapper_attr(name)(*args[0], **args[1]) for env in targets]
        if cmd == "get_attr":
            return [env.get_wrapper_attr(name) for env in targets]
        if cmd == "has_attr":
            return [_has_attr(env, name) for env in targets]
        if cmd == "set_attr":
            for env in targets:
                setattr(env, name, args)
            return None
        if cmd == "is_wrapped":
            return [is_wrapped(env, args) for env in targets]
        if cmd == "render":
            return [env.render() for env in targets]
        raise NotImplementedError(f"`{cmd}` is not implemented in the worker")

    def close(self) -> None:
        for env in self.envs:
            env.close()
        self.views.clear()

    def _write(self, j: int, observation: Any) -> None:
        for key, view in self.views.items():
            view[j] = observation if key is None else observation[key]


def _make_envs(env_fns: Sequence[Callable[[], gym.Env]]) -> list[gym.Env]:
    from stable_baselines3.common.vec_env.patch_gym import _patch_env

    return [_patch_env(fn()) for fn in env_fns]


def _worker(remote: Any, parent_remote: Any, env_fns: CloudpickleWrapper) -> None:
    parent_remote.close()
    envs = _make_envs(env_fns.var)
    fields = _fields(envs[0].observation_space)
    shm = shared_memory.SharedMemory(create=True, size=max(1, _nbytes(fields, len(envs))))
    block = _Block(envs, _views(shm.buf, fields, len(envs)))
    remote.send((shm.name, fields, envs[0].observation_space, envs[0].action_space))
    try:
        while True:
            try:
                cmd, data = remote.recv()
            except (EOFError, KeyboardInterrupt):
                break
            if cmd == "step":
                remote.send(block.step(data))
            elif cmd == "reset":
                remote.send(block.reset(*data))
            elif cmd == "close":
                break
            else:
                remote.send(block.call(cmd, *data))
    finally:
        block.close()
        try:
            shm.close()  # the parent unlinks it: it may still be reading the last step's observations
        except BufferError:  # a view is still alive somewhere; the mapping goes with the process
            pass
        remote.close()


def _has_attr(env: gym.Env, name: str) -> bool:
    try:
        env.get_wrapper_attr(name)
    except AttributeError:
        return False
    return True


class SharedMemoryVecEnv(VecEnv):
    """``len(env_fns)`` envs in ``workers`` contiguous blocks, each stepped back to back by one process.

    :param env_fns: picklable env constructors, one per env (env ``i`` goes to the block that holds ``i``).
    :param workers: blocks, i.e. processes stepping envs at once (one per core is the point); more than
        ``len(env_fns)`` is capped to one env each.
    :param in_process: the first block is stepped by this process itself while the worker processes step theirs,
        instead of by a worker of its own. On 2 cores, 2 worker processes plus the trainer are 3 runnable processes
        for 2 cores at every step; measured with 8 CrossMaze envs, stepping 4 here and 4 in one worker took 2.16 ms
        per step of all 8 against 2.55-2.77 ms with two workers (docs/benchmarks.md, "tolman bench train").
    :param start_method: multiprocessing start method (default forkserver where available, else spawn).
    """

    def __init__(self, env_fns: list[Callable[[], gym.Env]], workers: int, *, in_process: bool = True,
                 start_method: str | None = None) -> None:
        self.waiting = False
        self.closed = False
        self.blocks = split_envs(len(env_fns), workers)
        self._local: _Block | None = None
        # The blocks stepped by worker processes, in order; remotes/processes/_shms are theirs, index for index.
        self.worker_blocks = self.blocks[1:] if in_process else list(self.blocks)
        if start_method is None:
            start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(start_method)
        self.remotes: list[Any] = []
        self.processes: list[Any] = []
        self._shms: list[shared_memory.SharedMemory] = []
        views: list[dict[str | None, np.ndarray]] = []
        try:
            for block in self.worker_blocks:
                remote, work_remote = ctx.Pipe()
                fns = CloudpickleWrapper([env_fns[i] for i in block])
                # daemon: a crashed trainer must not leave workers behind
                process = ctx.Process(target=_worker, args=(work_remote, remote, fns), daemon=True)
                process.start()
                work_remote.close()
                self.remotes.append(remote)
                self.processes.append(process)
            if in_process:  # built while the workers build theirs
                envs = _make_envs([env_fns[i] for i in self.blocks[0]])
                observation_space, action_space = envs[0].observation_space, envs[0].action_space
                fields = _fields(observation_space)
                self._local = _Block(envs, {key: np.empty((len(envs), *shape), dtype=dtype)
                                            for key, shape, dtype in fields})
                views.append(self._local.views)
            for remote, block in zip(self.remotes, self.worker_blocks, strict=True):
                name, fields, observation_space, action_space = remote.recv()
                shm = shared_memory.SharedMemory(name=name)
                self._shms.append(shm)
                views.append(_views(shm.buf, fields, len(block)))
        except BaseException:
            self.close()
            raise
        self._views = views  # in block order: the local block (if any) is block 0
        self._keys = list(views[0])
        super().__init__(len(env_fns), observation_space, action_space)

    # ----------------------------------------------------------------- stepping
    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions
        for remote, block in zip(self.remotes, self.worker_blocks, strict=True):
            remote.send(("step", actions[block.start:block.stop]))
        self.waiting = True

    def step_wait(self) -> VecEnvStepReturn:
        replies = []
        if self._local is not None:  # while the workers step theirs
            replies.append((self.blocks[0], self._local.step(self._actions[self.blocks[0].start:self.blocks[0].stop])))
        replies += [(block, remote.recv()) for remote, block in zip(self.remotes, self.worker_blocks, strict=True)]
        self.waiting = False
        rewards: list[Any] = []
        dones: list[Any] = []
        infos: list[dict[str, Any]] = []
        for block, (r, d, i, resets) in replies:
            rewards += r
            dones += d
            infos += i
            for j, reset_info in resets:
                self.reset_infos[block.start + j] = reset_info
        return self._observations(), np.stack(rewards), np.stack(dones), infos

    def reset(self) -> VecEnvObs:
        for remote, block in zip(self.remotes, self.worker_blocks, strict=True):
            remote.send(("reset", ([self._seeds[i] for i in block], [self._options[i] for i in block])))
        replies = []
        if self._local is not None:
            first = self.blocks[0]
            replies.append((first, self._local.reset([self._seeds[i] for i in first],
                                                     [self._options[i] for i in first])))
        replies += [(block, remote.recv()) for remote, block in zip(self.remotes, self.worker_blocks, strict=True)]
        for block, resets in replies:
            for j, reset_info in resets:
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
        """Send ``cmd`` to the blocks holding ``indices``; results in the order of ``indices``."""
        wanted = list(self._get_indices(indices))
        asked = []
        for w, block in enumerate(self.worker_blocks):
            local = [i - block.start for i in wanted if i in block]
            if local:
                self.remotes[w].send((cmd, (name, args, local)))
                asked.append((w, block, local))
        by_index: dict[int, Any] = {}
        replies = []
        if self._local is not None:
            local = [i - self.blocks[0].start for i in wanted if i in self.blocks[0]]
            if local:
                replies.append((self.blocks[0], local, self._local.call(cmd, name, args, local)))
        replies += [(block, local, self.remotes[w].recv()) for w, block, local in asked]
        for block, local, reply in replies:
            for k, j in enumerate(local):
                by_index[block.start + j] = None if reply is None else reply[k]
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
        if self._local is not None:
            self._local.close()
            self._local = None
        for shm in self._shms:
            shm.close()
            try:
                shm.unlink()
            except FileNotFoundError:
                pass
        self._shms = []
        self.closed = True

    def worker_label(self, w: int) -> str:
        """How :func:`~tolman.agents.train.vec_env_guard.worker_failure` names worker process ``w``."""
        block = self.worker_blocks[w]
        envs = f"envs {block.start}-{block.stop - 1}" if len(block) > 1 else f"env {block.start}"
        return f"env worker {w} ({envs})"
