"""Who may run what: trial claims and CPU claims, both OS file locks that the kernel drops when their holder dies.

* **Trial claim** — ``OUT/.sweep/claims/NAME/.lock``, held by a trial's process for its whole life. With the
  trainer's own lock on ``RUN_DIR/.lock`` (:mod:`tolman.agents.rundir.lock`) it makes "one process per trial" hold
  across sweeps started twice on the same ``OUT`` and across a sweep killed with SIGKILL and restarted while its
  old trials are still checkpointing. It is a separate file because ``flock`` locks of two open files conflict
  even inside one process: the trial process could not hold ``RUN_DIR/.lock`` and then call ``train()``.
* **CPU claim** — one lock per core in a per-user folder of the temp dir (``TOLMAN_CPU_LOCKS`` overrides it),
  taken by each trial for the cores it asked for, which it then pins itself to (``sched_setaffinity``; its env
  workers and torch threads inherit the mask). Trials of any number of sweeps or Ray tasks on one machine thus
  never share a core, whatever the scheduler above them believes.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import ExitStack, contextmanager
from pathlib import Path

from tolman.agents.rundir.lock import LOCK_NAME, RunDirLocked, run_dir_lock

__all__ = ["SWEEP_DIR", "affinity", "claim_cpus", "claim_dir", "claim_trial", "cpu_lock_dir", "holder", "sweep_dir"]

#: Bookkeeping folder inside a sweep's OUT (claims, logs, per-trial results, the plan); never a RUN_DIR.
SWEEP_DIR = ".sweep"


def sweep_dir(out: Path) -> Path:
    return Path(out) / SWEEP_DIR


def claim_dir(out: Path, name: str) -> Path:
    return sweep_dir(out) / "claims" / name


@contextmanager
def claim_trial(out: Path, name: str) -> Iterator[None]:
    """Hold trial ``name``'s claim for the ``with`` block; :raises RunDirLocked: another process holds it."""
    with run_dir_lock(claim_dir(out, name)):
        yield


def holder(lock_dir: Path) -> int | None:
    """The PID holding ``lock_dir/.lock`` right now, 0 if its PID is not written yet; None if nobody holds it.

    Probing takes the lock for an instant when it is free, so a process trying it at that very instant is refused
    and must retry; callers only probe before they start a trial, never while their own trial starts.
    """
    if not (Path(lock_dir) / LOCK_NAME).is_file():
        return None
    try:
        with run_dir_lock(lock_dir):
            return None
    except RunDirLocked as exc:
        return exc.pid or 0


def affinity() -> list[int]:
    """The cores this process may run on (all cores where the OS has no affinity masks)."""
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return list(range(os.cpu_count() or 1))


def cpu_lock_dir() -> Path:
    """Where CPU claims live: ``$TOLMAN_CPU_LOCKS``, else ``<tmp>/tolman-cpus-<uid>`` (one per machine and user)."""
    custom = os.environ.get("TOLMAN_CPU_LOCKS")
    if custom:
        return Path(custom)
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return Path(tempfile.gettempdir()) / f"tolman-cpus-{uid}"


@contextmanager
def claim_cpus(n: int, *, among: Sequence[int] | None = None, poll_s: float = 1.0,
               timeout_s: float | None = None) -> Iterator[list[int]]:
    """Claim ``n`` free cores of ``among`` (default: this process's affinity), pin this process to them, and hold
    them for the ``with`` block; waits (polling) while fewer than ``n`` are free.

    :raises ValueError: ``n`` is larger than ``among``.
    :raises TimeoutError: no ``n`` cores came free within ``timeout_s``.
    """
    cores = list(among) if among is not None else affinity()
    if n > len(cores):
        raise ValueError(f"--cpus-per-trial {n} is more than the {len(cores)} cores this process may use")
    folder = cpu_lock_dir()
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    waited = False
    while True:
        stack = ExitStack()
        got: list[int] = []
        for core in cores:
            try:
                stack.enter_context(run_dir_lock(folder / f"cpu{core}"))
            except RunDirLocked:
                continue
            got.append(core)
            if len(got) == n:
                break
        if len(got) == n:
            break
        stack.close()  # never hold some cores while waiting for others: two waiters cannot deadlock
        if not waited:
            waited = True
            print(f"tolman sweep: waiting for {n} free core(s) of {cores} (held by other trials)", file=sys.stderr,
                  flush=True)
        if deadline is not None and time.monotonic() > deadline:
            raise TimeoutError(f"no {n} free cores among {cores} within {timeout_s} s")
        time.sleep(poll_s)
    with stack:
        if hasattr(os, "sched_setaffinity"):
            os.sched_setaffinity(0, got)
        yield got
