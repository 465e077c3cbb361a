"""Where trials run: :class:`LocalExecutor` (processes on this machine) and :class:`RayExecutor` (Ray tasks on a
local Ray instance or a cluster). Both start the same trial process (:mod:`tolman.agents.sweep.worker`), so a
trial behaves the same under either; they differ only in who decides where and when it starts.

Interface (what :func:`tolman.agents.sweep.runner.run_sweep` uses): ``slots`` (trials at once), ``submit(trial)``,
``wait(timeout) -> [Outcome]``, ``running() -> [Trial]``, ``stop()`` (SIGTERM every trial: each checkpoints and
ends ``interrupted``) and ``close()``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tolman.agents.sweep.claims import affinity, sweep_dir
from tolman.agents.sweep.grid import Trial
from tolman.agents.sweep.worker import EXIT_BUSY, PARENT_ENV, result_path
from tolman.validation import positive_int

__all__ = ["EXECUTORS", "LocalExecutor", "Outcome", "RayExecutor", "log_path", "make_executor", "run_trial_process"]

EXECUTORS = ("local", "ray")
#: How long a trial may take to checkpoint after SIGTERM before it is killed.
STOP_GRACE_S = 300.0


@dataclass
class Outcome:
    """How one attempt at a trial ended.

    :ivar status: ``complete``, ``failed``, ``interrupted`` or ``busy`` (another process holds the trial).
    :ivar rc: the trial process's exit code (negative: killed by that signal).
    :ivar wall_s: seconds from the executor's start of the attempt to its end (executor overhead included).
    :ivar record: the trial process's result record (:func:`tolman.agents.sweep.worker.run_trial`); may be empty.
    """

    trial: Trial
    status: str
    rc: int | None
    wall_s: float
    record: dict[str, Any] = field(default_factory=dict)

    @property
    def error(self) -> str | None:
        if self.record.get("error"):
            return str(self.record["error"])
        if self.status == "failed":
            return f"the trial process exited with {self.rc} before writing its result"
        return None


def log_path(out: Path, name: str) -> Path:
    return sweep_dir(out) / "logs" / f"{name}.log"


def _status(rc: int | None, record: dict[str, Any]) -> str:
    if rc == EXIT_BUSY or record.get("status") == "busy":
        return "busy"
    if record.get("status") in ("complete", "interrupted"):
        return str(record["status"])
    if rc is not None and rc < 0 and -rc in (signal.SIGTERM, signal.SIGINT):
        return "interrupted"
    return "failed"


def _read_record(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def _launch(trial: Trial, out: Path, cpus: int) -> subprocess.Popen:
    """Start ``trial``'s process, appending its output to its log (see :func:`log_path`)."""
    result_path(out, trial.name).unlink(missing_ok=True)  # a stale result must not stand for this attempt
    log = log_path(out, trial.name)
    log.parent.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, PARENT_ENV: str(os.getpid()), "PYTHONUNBUFFERED": "1"}
    with log.open("ab") as handle:
        # Own session: a Ctrl-C at the terminal reaches only the sweep, which stops its trials in order.
        return subprocess.Popen(
            [sys.executable, "-m", "tolman.agents.sweep.worker", json.dumps(trial.to_dict()), str(out), str(cpus)],
            stdin=subprocess.DEVNULL, stdout=handle, stderr=subprocess.STDOUT, env=env, start_new_session=True,
        )


def run_trial_process(trial_dict: dict[str, Any], out: str, cpus: int) -> dict[str, Any]:
    """Run one trial's process to its end and return ``{"rc", "wall_s", "record"}`` (a Ray task's body).

    If this function is interrupted (``ray.cancel`` raises KeyboardInterrupt here), the trial gets SIGTERM and is
    waited for, so it checkpoints instead of being killed.
    """
    trial, root = Trial.from_dict(trial_dict), Path(out)
    t0 = time.perf_counter()
    proc = _launch(trial, root, cpus)
    try:
        rc = proc.wait()
    except BaseException:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            proc.kill()
        raise
    wall = round(time.perf_counter() - t0, 3)
    return {"rc": rc, "wall_s": wall, "record": _read_record(result_path(root, trial.name))}


class LocalExecutor:
    """Trials as processes on this machine, at most ``workers`` at once, each on ``cpus_per_trial`` cores.

    ``workers`` defaults to the cores this process may use divided by ``cpus_per_trial``; more than that would
    oversubscribe the machine and is refused.
    """

    name = "local"

    def __init__(self, out: Path, cpus_per_trial: int = 1, workers: int | None = None) -> None:
        self.out = Path(out)
        self.cpus_per_trial = positive_int("--cpus-per-trial", cpus_per_trial)
        cores = len(affinity())
        if self.cpus_per_trial > cores:
            raise ValueError(f"--cpus-per-trial {cpus_per_trial} is more than this machine's {cores} cores")
        most = cores // self.cpus_per_trial
        workers = None if workers is None else positive_int("--workers", workers)
        if workers is not None and workers > most:
            raise ValueError(f"--workers {workers} x --cpus-per-trial {cpus_per_trial} needs "
                             f"{workers * cpus_per_trial} cores; this machine has {cores} (at most {most} workers)")
        self.slots = workers or most
        self._procs: dict[str, tuple[Trial, subprocess.Popen, float]] = {}

    def submit(self, trial: Trial) -> None:
        self._procs[trial.name] = (trial, _launch(trial, self.out, self.cpus_per_trial), time.perf_counter())

    def running(self) -> list[Trial]:
        return [t for t, _, _ in self._procs.values()]

    def wait(self, timeout: float) -> list[Outcome]:
        """Outcomes of the trials that ended, waiting up to ``timeout`` s for the first one."""
        deadline = time.monotonic() + timeout
        while True:
            done = []
            for name, (trial, proc, t0) in list(self._procs.items()):
                rc = proc.poll()
                if rc is None:
                    continue
                del self._procs[name]
                record = _read_record(result_path(self.out, name))
                done.append(Outcome(trial, _status(rc, record), rc, round(time.perf_counter() - t0, 3), record))
            if done or not self._procs or time.monotonic() >= deadline:
                return done
            time.sleep(min(0.1, max(0.0, deadline - time.monotonic())))

    def stop(self) -> list[Outcome]:
        """SIGTERM every running trial and wait for each to checkpoint and exit."""
        for _, proc, _ in self._procs.values():
            proc.send_signal(signal.SIGTERM)
        outcomes: list[Outcome] = []
        deadline = time.monotonic() + STOP_GRACE_S
        while self._procs and time.monotonic() < deadline:
            outcomes.extend(self.wait(1.0))
        for _, proc, _ in self._procs.values():
            proc.kill()
        outcomes.extend(self.wait(5.0))
        return outcomes

    def close(self) -> None:
        if self._procs:
            self.stop()


class RayExecutor:
    """Trials as Ray tasks that each request ``cpus_per_trial`` CPUs, so Ray packs them onto nodes by cores.

    ``address`` connects to a running cluster (``ray.init(address=ADDR)``, e.g. ``auto`` or ``ray://host:10001``);
    without it a local Ray instance is started with ``workers × cpus_per_trial`` CPUs (all cores when ``workers``
    is not given). An instance that is already initialised (a notebook, a test) is used as it is. At most
    ``workers`` trials are in flight (default: the cluster's CPUs / ``cpus_per_trial``). OUT must be on a file
    system every node sees, and every node needs tolman installed.
    """

    name = "ray"

    def __init__(self, out: Path, cpus_per_trial: int = 1, workers: int | None = None,
                 address: str | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise ValueError("--executor ray needs Ray: pip install 'tolman[ray]'") from None
        self._ray = ray
        self.out = Path(out).resolve()  # Ray workers may start in another directory
        self.cpus_per_trial = positive_int("--cpus-per-trial", cpus_per_trial)
        workers = None if workers is None else positive_int("--workers", workers)
        self._started = not ray.is_initialized()
        if self._started:
            options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                       "logging_level": "ERROR", "configure_logging": False}
            if address:
                ray.init(address=address, **options)
            else:
                ray.init(num_cpus=None if workers is None else workers * self.cpus_per_trial,
                         object_store_memory=128 * 1024**2, **options)
        largest = max((n["Resources"].get("CPU", 0) for n in ray.nodes() if n.get("Alive")), default=0)
        if self.cpus_per_trial > largest:
            self.close()
            raise ValueError(f"--cpus-per-trial {cpus_per_trial} is more than any Ray node has ({largest:g} CPUs)")
        total = ray.cluster_resources().get("CPU", 0)
        self.slots = workers or max(1, int(total // self.cpus_per_trial))
        self._remote = ray.remote(run_trial_process)
        self._refs: dict[Any, tuple[Trial, float]] = {}

    def submit(self, trial: Trial) -> None:
        ref = self._remote.options(num_cpus=self.cpus_per_trial, name=f"tolman:{trial.name}", max_retries=0).remote(
            trial.to_dict(), str(self.out), self.cpus_per_trial)
        self._refs[ref] = (trial, time.perf_counter())

    def running(self) -> list[Trial]:
        return [t for t, _ in self._refs.values()]

    def wait(self, timeout: float) -> list[Outcome]:
        if not self._refs:
            return []
        ready, rest = self._ray.wait(list(self._refs), num_returns=1, timeout=timeout)
        if ready and rest:  # and whatever else has ended by now
            ready += self._ray.wait(rest, num_returns=len(rest), timeout=0)[0]
        outcomes = []
        for ref in ready:
            trial, t0 = self._refs.pop(ref)
            try:
                reply = self._ray.get(ref)
                rc, record = reply["rc"], reply["record"]
            except Exception as exc:  # the task itself failed (node lost, cancelled): the trial did not complete
                rc, record = None, {"status": "failed", "error": f"Ray task failed: {type(exc).__name__}: {exc}"
                                    .splitlines()[0][:500]}
            outcomes.append(Outcome(trial, _status(rc, record), rc, round(time.perf_counter() - t0, 3), record))
        return outcomes

    def stop(self) -> list[Outcome]:
        for ref in self._refs:
            self._ray.cancel(ref)  # KeyboardInterrupt in the task: it SIGTERMs its trial and waits for it
        outcomes: list[Outcome] = []
        deadline = time.monotonic() + STOP_GRACE_S
        while self._refs and time.monotonic() < deadline:
            outcomes.extend(self.wait(1.0))
        return outcomes

    def close(self) -> None:
        if self._refs:
            self.stop()
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
            self._started = False


def make_executor(kind: str, out: Path, cpus_per_trial: int = 1, workers: int | None = None,
                  address: str | None = None) -> LocalExecutor | RayExecutor:
    """:raises ValueError: an unknown ``kind``, ``address`` without Ray, or a CPU request the machine cannot meet."""
    if kind == "local":
        if address:
            raise ValueError("--address is the Ray cluster's; it needs --executor ray")
        return LocalExecutor(out, cpus_per_trial, workers)
    if kind == "ray":
        return RayExecutor(out, cpus_per_trial, workers, address)
    raise ValueError(f"--executor must be one of {', '.join(EXECUTORS)}, got {kind!r}")
