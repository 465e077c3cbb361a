"""Env worker processes that die: fail the run at once, say which worker died, and leave no processes behind.

SB3's ``SubprocVecEnv.close()`` assumes healthy workers. After one dies mid-step it first ``recv()``-s a reply
from every worker, and a live worker whose reply was already consumed never sends another: the trainer blocks
forever. :class:`GuardedSubprocVecEnv` and :class:`~tolman.agents.train.vec_env.SharedMemoryVecEnv` close by PID
instead (:func:`close_workers`: ask each live worker to close, wait a bounded time, then SIGKILL the rest; the
workers ignore SIGTERM, see :class:`tolman.agents.train.envs._EnvFactory`).
:func:`worker_failure` turns the ``EOFError`` / ``BrokenPipeError`` / ``ConnectionResetError`` that a dead worker
surfaces as into a sentence naming the worker.
"""

from __future__ import annotations

import signal
import time
from typing import Any

from stable_baselines3.common.vec_env import SubprocVecEnv, VecEnv, VecEnvWrapper

__all__ = ["EnvWorkerDied", "GuardedSubprocVecEnv", "base_vec_env", "close_workers", "worker_failure"]

#: Seconds a worker gets to finish its current step and exit after ``close`` is asked of it.
CLOSE_TIMEOUT_S = 5.0
#: Seconds to wait for a worker's exit status after its pipe broke.
DEATH_REPORT_S = 3.0


class EnvWorkerDied(RuntimeError):
    """An env worker process died during training (the run is marked ``failed`` and stays resumable)."""


def base_vec_env(venv: VecEnv) -> VecEnv:
    """The innermost VecEnv under any VecEnvWrappers (VecNormalize, RND...)."""
    while isinstance(venv, VecEnvWrapper):
        venv = venv.venv
    return venv


def _describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with code {code}"


def worker_failure(venv: VecEnv | None, exc: BaseException | None = None) -> str | None:
    """A sentence naming every dead worker of ``venv`` (``None`` if it has no worker processes or all live).

    :param exc: the exception that ended training. When it is what a dead worker's pipe raises (``EOFError``,
        ``BrokenPipeError``, ``ConnectionResetError``), wait up to :data:`DEATH_REPORT_S` for the worker's exit
        to be reported: the pipe breaks the instant it dies, its exit status comes a moment later (from the
        forkserver, which reaps it).
    """
    base = base_vec_env(venv) if venv is not None else None
    # SubprocVecEnv and SharedMemoryVecEnv keep their worker processes in ``processes``
    processes = getattr(base, "processes", None)
    if not processes:
        return None
    label = getattr(base, "worker_label", lambda i: f"env worker {i}")
    deadline = time.monotonic() + (DEATH_REPORT_S if isinstance(exc, EOFError | ConnectionError) else 0.0)
    while True:
        dead = [f"{label(i)} (PID {p.pid}) {_describe_exit(p.exitcode)}"
                for i, p in enumerate(processes) if not p.is_alive() and p.exitcode is not None]
        if dead or time.monotonic() >= deadline:
            return "; ".join(dead) or None
        time.sleep(0.02)


class GuardedSubprocVecEnv(SubprocVecEnv):
    """``SubprocVecEnv`` whose ``close()`` returns within about :data:`CLOSE_TIMEOUT_S` whatever state the
    workers are in, and leaves none of them running (also when a worker dies while the envs are built)."""

    def __init__(self, env_fns: list[Any], start_method: str | None = None) -> None:
        try:
            super().__init__(env_fns, start_method=start_method)
        except BaseException:
            if getattr(self, "processes", None):
                self.close()
            raise

    def close(self) -> None:
        if self.closed:
            return
        close_workers(self.remotes, self.processes, self.waiting)
        self.waiting = False
        self.closed = True


def close_workers(remotes: list[Any], processes: list[Any], waiting: bool) -> None:
    """Close env worker processes within about :data:`CLOSE_TIMEOUT_S`, whatever state they are in.

    :param waiting: a step was sent and its replies not all read (the trainer failed mid-step).
    """
    deadline = time.monotonic() + CLOSE_TIMEOUT_S
    # Not strict: a failed __init__ may have started fewer processes than it made pipes.
    live = [(remote, process) for remote, process in zip(remotes, processes, strict=False) if process.is_alive()]
    if waiting:
        # Replies of a step still in flight, already sent: read them, so that a worker blocked sending a large
        # one can go on to read "close". Not waiting for more: a worker whose reply was consumed before the
        # failure sends none.
        for remote, _ in live:
            _drain(remote)
    for remote, _ in live:
        try:
            remote.send(("close", None))
        except OSError:  # its pipe is gone: the worker is dead or dying
            pass
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
    for process in processes:
        if process.is_alive():
            process.kill()
            process.join(1.0)
    for remote in remotes:
        remote.close()


def _drain(remote: Any) -> None:
    try:
        while remote.poll(0):
            remote.recv()
    except (EOFError, OSError):
        pass
