"""Running a sweep: the plan (what is complete, what resumes, what is new), the scheduling loop over an executor,
the progress bar with its ETA, and the one-line summary of each finished trial.

Idempotence comes from the run directories themselves, not from a sweep database: a trial whose manifest says
``complete`` is skipped, any other existing one resumes from its newest valid checkpoint, and the claims of
:mod:`tolman.agents.sweep.claims` keep a trial to one process at a time. A sweep can therefore be killed at any
instant (SIGKILL included) and started again with the same command; only the unfinished trials' steps since
their last checkpoint are lost.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from tolman.agents.rundir.files import atomic_write_json
from tolman.agents.rundir.results import read_manifest, read_run
from tolman.agents.sweep.claims import claim_dir, holder, sweep_dir
from tolman.agents.sweep.executors import LocalExecutor, Outcome, RayExecutor, log_path
from tolman.agents.sweep.export import export_run
from tolman.agents.sweep.grid import Trial
from tolman.agents.sweep.probes import missing_probes
from tolman.agents.train.signals import stop_on_signals
from tolman.schedules import Schedule

__all__ = ["BUSY_POLICIES", "PlannedTrial", "SweepReport", "SweepRun", "format_duration", "plan", "run_sweep"]

BUSY_POLICIES = ("wait", "skip")
#: Seconds before a trial held by another process is looked at again.
_BUSY_BACKOFF_S = 5.0
#: Seconds between reads of the running trials' manifests for the ETA.
_ETA_REFRESH_S = 5.0


def format_duration(seconds: float | None) -> str:
    """``3h05m``, ``4m10s``, ``12s``; ``?`` when unknown."""
    if seconds is None or seconds != seconds or seconds == float("inf"):
        return "?"
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600}h{s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


@dataclass(frozen=True)
class PlannedTrial:
    """A trial and what its RUN_DIR holds: ``state`` is ``new``, ``resume``, ``probe`` (trained, but a probe of
    :attr:`Trial.probes` has not run on its final checkpoint) or ``complete``; ``step`` the run's ``num_timesteps``
    so far; ``schedule`` the trial's schedule as :func:`~tolman.agents.sweep.grid.validate` resolved it (None when
    the plan was made without it)."""

    trial: Trial
    state: str
    step: int
    schedule: Schedule | None = None


def _json_like(value: Any) -> Any:
    return json.loads(json.dumps(value))  # tuples as lists, as a manifest stores them


def _conflict(trial: Trial, manifest: dict[str, Any]) -> str | None:
    config = manifest.get("config", {})
    for key, want in trial.identity().items():
        if config.get(key) != want:
            return f"{key}={config.get(key)!r}, not {want!r}"
    have = manifest.get("env", {}).get("kwargs", {})
    for key, want in _json_like(trial.all_env_kwargs).items():
        if have.get(key) != want:
            return f"env kwarg {key}={have.get(key)!r}, not {want!r}"
    return None


def _state(trial: Trial, out: Path, manifest: dict[str, Any]) -> str:
    if manifest.get("status") != "complete":
        return "resume"
    return "probe" if missing_probes(out / trial.name, trial.probes, manifest) else "complete"


def plan(trials: Sequence[Trial], out: Path,
         schedules: Mapping[str, Schedule] | None = None) -> list[PlannedTrial]:
    """What each trial's RUN_DIR holds, with its resolved schedule from ``schedules`` (by trial name) if given.

    :raises ValueError: a RUN_DIR holds a different run (another budget, recipe, kwarg ...) or an unreadable
        manifest; nothing runs then, since resuming would splice two runs together.
    """
    planned, conflicts = [], []
    for trial in trials:
        schedule = None if schedules is None else schedules.get(trial.name)
        manifest = read_manifest(Path(out) / trial.name / "manifest.json")
        if manifest is None:
            planned.append(PlannedTrial(trial, "new", 0, schedule))
            continue
        problem = _conflict(trial, manifest)
        if problem:
            conflicts.append(f"{Path(out) / trial.name} holds a run with {problem}")
            continue
        state = _state(trial, Path(out), manifest)
        planned.append(PlannedTrial(trial, state, int(manifest.get("num_timesteps") or 0), schedule))
    if conflicts:
        more = f" (and {len(conflicts) - 1} more)" if len(conflicts) > 1 else ""
        raise ValueError(f"{conflicts[0]}{more}; use another --out or the same budget, recipe and kwargs")
    return planned


# --------------------------------------------------------------------------------------------------- reporting


def _eval_summary(run_dir: Path) -> str:
    try:
        results = read_run(run_dir)
    except ValueError:
        return "no manifest"
    if results.final_step is None:
        return "no evaluation"
    f = results.final
    parts = [f"{name} {f[key]:.3f}" if key != "episode_length" else f"{name} {f[key]:.0f}"
             for key, name in (("success_rate", "success"), ("success_tight", "tight"),
                               ("episode_length", "length")) if f.get(key) is not None]
    return f"held-out {results.split}/{results.goal}: " + ", ".join(parts)


def _stopped_state(run_dir: Path) -> str:
    """What a stopped trial left in its RUN_DIR: a checkpoint to resume from, or none (stopped before its first)."""
    import json

    from tolman.agents.rundir.checkpoints import list_checkpoints

    try:
        status = json.loads((run_dir / "manifest.json").read_text()).get("status")
    except (OSError, ValueError, AttributeError):
        status = None
    found = list_checkpoints(run_dir)
    if found:
        step = max(s for s, _ in found)
        return f"checkpointed at step {step:,}, runs on from there when resumed"
    note = f" (its manifest still says {status!r})" if status not in (None, "interrupted") else ""
    return f"stopped before its first checkpoint, nothing saved{note}: starts from step 0 when resumed"


def _summary(outcome: Outcome, out: Path) -> str:
    trial, record = outcome.trial, outcome.record
    if outcome.status == "complete":
        rate = record.get("steps_per_s")
        speed = f" ({rate:.0f} steps/s)" if isinstance(rate, int | float) else ""
        probed = f"; probed: {', '.join(record['probes'])}" if record.get("probes") else ""
        return (f"done    {trial.name}: {record.get('num_timesteps', trial.steps)} steps, "
                f"{format_duration(outcome.wall_s)}{speed}; {_eval_summary(out / trial.name)}{probed}")
    if outcome.status == "interrupted":
        return f"stopped {trial.name} after {format_duration(outcome.wall_s)}: {_stopped_state(out / trial.name)}"
    return (f"FAILED  {trial.name} after {format_duration(outcome.wall_s)} (exit {outcome.rc}): {outcome.error}; "
            f"log {log_path(out, trial.name)}")


@dataclass
class SweepReport:
    """What a :func:`run_sweep` call did. ``ok``: every trial of the grid is complete."""

    total: int
    complete: int = 0
    already_complete: int = 0
    failed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    stopped: list[str] = field(default_factory=list)
    outcomes: list[Outcome] = field(default_factory=list)
    wall_s: float = 0.0
    stopped_by: str | None = None

    @property
    def ok(self) -> bool:
        return self.complete == self.total


class _Eta:
    """Steps to go over the steps/s this sweep has made so far (all trials together)."""

    def __init__(self, planned: Sequence[PlannedTrial]) -> None:
        self.steps = {p.trial.name: p.trial.steps for p in planned}
        self.now = {p.trial.name: (p.trial.steps if p.state in ("complete", "probe") else p.step) for p in planned}
        self.start_total = sum(self.now.values())
        self.t0: float | None = None  # set when the first trial that trains starts (probing makes no steps)
        self._last_read = 0.0

    def start_clock(self) -> None:
        if self.t0 is None:
            self.t0 = time.monotonic()

    def refresh(self, running: Sequence[Trial], out: Path, force: bool = False) -> None:
        if not force and time.monotonic() - self._last_read < _ETA_REFRESH_S:
            return
        self._last_read = time.monotonic()
        for trial in running:
            try:
                manifest = read_manifest(out / trial.name / "manifest.json")
            except ValueError:
                continue
            if manifest is not None:
                self.now[trial.name] = max(self.now[trial.name], int(manifest.get("num_timesteps") or 0))

    def finish(self, name: str) -> None:
        self.now[name] = self.steps[name]

    def drop(self, name: str) -> None:  # a failed or skipped trial: not part of what is left
        self.steps[name] = self.now[name]

    def seconds_left(self) -> float | None:
        done = sum(self.now.values()) - self.start_total
        left = sum(max(0, self.steps[n] - self.now[n]) for n in self.steps)
        if left == 0:
            return 0.0
        elapsed = 0.0 if self.t0 is None else time.monotonic() - self.t0
        if done <= 0 or elapsed <= 0:
            return None
        return left / (done / elapsed)


def _busy_holder(trial: Trial, out: Path) -> int | None:
    """The PID of another process holding ``trial`` (its sweep claim or its RUN_DIR lock), else None."""
    pid = holder(claim_dir(out, trial.name))
    return pid if pid is not None else holder(out / trial.name)


def _completed_elsewhere(trial: Trial, out: Path) -> bool:
    try:
        manifest = read_manifest(out / trial.name / "manifest.json")
    except ValueError:
        return False
    return manifest is not None and _state(trial, out, manifest) == "complete"


def _print_line(line: str) -> None:
    """The default ``echo``: a line above the progress bar, flushed at once (a sweep's stdout is usually a log
    file, e.g. under nohup: a line per trial as it finishes)."""
    tqdm.write(line, file=sys.stdout)
    sys.stdout.flush()


class SweepRun:
    """One :func:`run_sweep` call: the planned trials, the executor, the queue of trials still to start, the stop
    request, the ETA, the progress bar and the report; :meth:`run` is the outline, one named step per part.

    A trial moves from the queue to the executor (:meth:`_start_what_fits`, unless another process holds it) and
    comes back as an :class:`Outcome` (:meth:`_handle`): complete, failed, stopped, or busy (queued again after
    :data:`_BUSY_BACKOFF_S`).
    """

    def __init__(self, planned: Sequence[PlannedTrial], out: Path, executor: LocalExecutor | RayExecutor, *,
                 busy: str, progress: bool | None, echo: Callable[[str], None] | None,
                 export: Path | None) -> None:
        self.planned, self.out, self.executor = list(planned), Path(out), executor
        self.busy = busy
        self.progress = progress
        self.say = echo or _print_line
        self.export = None if export is None else Path(export)
        self.report = SweepReport(total=len(self.planned))
        self.report.already_complete = self.report.complete = sum(p.state == "complete" for p in self.planned)
        self.queue = [p.trial for p in self.planned if p.state != "complete"]
        self.to_probe = {p.trial.name for p in self.planned if p.state == "probe"}
        self.not_before: dict[str, float] = {}  # trial name -> when to look at a busy trial again
        self.announced: set[str] = set()  # trials whose "waiting" line is printed
        self.eta = _Eta(self.planned)
        self.stop: dict[str, str | None] = {"signal": None}  # stop_on_signals' flag while run() runs
        self.bar: tqdm | None = None

    def run(self) -> SweepReport:
        self._write_plan()
        self._export_already_complete()
        t0 = time.monotonic()
        self.bar = self._open_bar()
        try:
            with stop_on_signals("stopping the running trials (each one training checkpoints)") as stop:
                self.stop = stop
                while (self.queue or self.executor.running()) and not self.stopping:
                    self._start_what_fits()
                    self._collect()
                    self._idle_until_a_trial_is_due()
                    self._show_progress()
                if self.stopping:
                    self._stop_running()
        finally:
            self.bar.close()
        self.report.wall_s = time.monotonic() - t0
        return self.report

    @property
    def stopping(self) -> bool:
        """A SIGTERM/SIGINT has asked the sweep to stop."""
        return self.stop["signal"] is not None

    # ------------------------------------------------------------------------------------------- the steps

    def _write_plan(self) -> None:
        atomic_write_json(sweep_dir(self.out) / "plan.json", {
            "trials": [{**p.trial.to_dict(), "state": p.state, "step": p.step,
                        "resolved_schedule": None if p.schedule is None else p.schedule.to_dict()}
                       for p in self.planned],
            "executor": self.executor.name, "slots": self.executor.slots,
            "cpus_per_trial": self.executor.cpus_per_trial, "written_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        })

    def _open_bar(self) -> tqdm:
        return tqdm(total=self.report.total, initial=self.report.complete, desc="sweep", unit="trial",
                    dynamic_ncols=True, disable={True: False, False: True, None: None}[self.progress],
                    file=sys.stderr)

    def _export_already_complete(self) -> None:
        if self.export is not None:
            for p in self.planned:
                if p.state == "complete":
                    export_run(self.out / p.trial.name, self.export / p.trial.name)

    def _start_what_fits(self) -> None:
        """Submit the queued trials that are due, while the executor has free slots."""
        now = time.monotonic()
        for trial in [t for t in self.queue if self.not_before.get(t.name, 0) <= now]:
            if len(self.executor.running()) >= self.executor.slots:
                break
            pid = _busy_holder(trial, self.out)
            if pid is not None:
                self._held_elsewhere(trial, pid, now)
                continue
            self.queue.remove(trial)
            if trial.name in self.announced and _completed_elsewhere(trial, self.out):
                # The process it waited for finished it: nothing to run (no second session, no "done").
                self._completed(trial.name)
                self.say(f"skipped {trial.name}: completed by the process it waited for")
                continue
            if trial.name not in self.to_probe:
                self.eta.start_clock()
            self.executor.submit(trial)

    def _held_elsewhere(self, trial: Trial, pid: int, now: float) -> None:
        """``trial`` is held by process ``pid``: skip it, or look again after the back-off (``--busy``)."""
        if self.busy == "skip":
            self.queue.remove(trial)
            self.report.skipped.append(trial.name)
            self.eta.drop(trial.name)
            self.say(f"skipped {trial.name}: held by PID {pid or '?'}")
            return
        self.not_before[trial.name] = now + _BUSY_BACKOFF_S
        if trial.name not in self.announced:
            self.announced.add(trial.name)
            # Say that the others run meanwhile: "waiting" alone read as if this sweep's core sat idle.
            self.say(f"waiting {trial.name}: held by PID {pid or '?'} (another sweep or tolman train); "
                     "running the other trials meanwhile, then this one if it is not finished by then")

    def _collect(self) -> None:
        for outcome in self.executor.wait(timeout=1.0 if self.executor.running() else 0.0):
            self._handle(outcome)

    def _idle_until_a_trial_is_due(self) -> None:
        """Nothing running and only backed-off trials queued: sleep until the first is due (at most 1 s)."""
        if not self.executor.running() and self.queue:
            due = min(self.not_before.get(t.name, 0) for t in self.queue)
            time.sleep(min(1.0, max(0.0, due - time.monotonic())))

    def _show_progress(self) -> None:
        assert self.bar is not None
        self.eta.refresh(self.executor.running(), self.out)
        self.bar.set_postfix_str(self._status_text(), refresh=False)
        self.bar.refresh()

    def _stop_running(self) -> None:
        """SIGTERM the running trials (those training checkpoint); every trial not complete is reported as stopped."""
        self.report.stopped_by = self.stop["signal"]
        for outcome in self.executor.stop():
            self._handle(outcome)
        self.report.stopped.extend(t.name for t in self.queue)

    # ------------------------------------------------------------------------------------------- outcomes

    def _handle(self, outcome: Outcome) -> None:
        name = outcome.trial.name
        self.report.outcomes.append(outcome)
        if outcome.status == "busy":
            self.queue.append(outcome.trial)  # another process got there first: look again later
            self.not_before[name] = time.monotonic() + _BUSY_BACKOFF_S
            return
        if outcome.status == "complete":
            self._completed(name)
        elif outcome.status == "interrupted" and self.stopping:
            self.report.stopped.append(name)
        else:
            self.report.failed.append(name)
            self.eta.drop(name)
            self._bar_update()
        self.say(f"{_summary(outcome, self.out)}  [{self._status_text()}]")

    def _completed(self, name: str) -> None:
        if self.export is not None:
            export_run(self.out / name, self.export / name)
        self.report.complete += 1
        self.eta.finish(name)
        self._bar_update()

    def _bar_update(self) -> None:
        assert self.bar is not None
        self.bar.update(1)

    def _status_text(self) -> str:
        r = self.report
        return (f"{r.complete}/{r.total} done, {len(self.executor.running())} running, {len(r.failed)} failed, "
                f"eta {format_duration(self.eta.seconds_left())}")


def run_sweep(
    trials: Sequence[Trial],
    out: Path,
    executor: LocalExecutor | RayExecutor,
    *,
    busy: str = "wait",
    progress: bool | None = None,
    echo: Callable[[str], None] | None = None,
    export: Path | None = None,
    schedules: Mapping[str, Schedule] | None = None,
) -> SweepReport:
    """Run every trial of ``trials`` that is not complete yet on ``executor``; see the module docstring and
    :class:`SweepRun`.

    :param busy: a trial another process holds: ``wait`` for it (then skip it if complete, else run it) or
        ``skip`` it.
    :param progress: the progress bar: True, False, or None for "only on a terminal".
    :param echo: where summary lines go (default: printed, above the bar).
    :param export: copy each complete trial's result files into ``export/NAME/``
        (:func:`~tolman.agents.sweep.export.export_run`): those complete before this sweep at its start, the
        others as they complete.
    :param schedules: each trial's resolved schedule by name, as :func:`~tolman.agents.sweep.grid.validate`
        returns them; recorded in ``.sweep/plan.json`` (``null`` for a trial without one).
    :raises ValueError: see :func:`plan`, or an unknown ``busy``.
    """
    if busy not in BUSY_POLICIES:
        raise ValueError(f"--busy must be one of {', '.join(BUSY_POLICIES)}, got {busy!r}")
    planned = plan(trials, Path(out), schedules)
    return SweepRun(planned, Path(out), executor, busy=busy, progress=progress, echo=echo, export=export).run()
