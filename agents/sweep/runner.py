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
from collections.abc import Callable, Sequence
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

__all__ = ["BUSY_POLICIES", "PlannedTrial", "SweepReport", "format_duration", "plan", "run_sweep"]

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
    so far."""

    trial: Trial
    state: str
    step: int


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


def plan(trials: Sequence[Trial], out: Path) -> list[PlannedTrial]:
    """What each trial's RUN_DIR holds.

    :raises ValueError: a RUN_DIR holds a different run (another budget, recipe, kwarg ...) or an unreadable
        manifest; nothing runs then, since resuming would splice two runs together.
    """
    planned, conflicts = [], []
    for trial in trials:
        manifest = read_manifest(Path(out) / trial.name / "manifest.json")
        if manifest is None:
            planned.append(PlannedTrial(trial, "new", 0))
            continue
        problem = _conflict(trial, manifest)
        if problem:
            conflicts.append(f"{Path(out) / trial.name} holds a run with {problem}")
            continue
        state = _state(trial, Path(out), manifest)
        planned.append(PlannedTrial(trial, state, int(manifest.get("num_timesteps") or 0)))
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


def _summary(outcome: Outcome, out: Path) -> str:
    trial, record = outcome.trial, outcome.record
    if outcome.status == "complete":
        rate = record.get("steps_per_s")
        speed = f" ({rate:.0f} steps/s)" if isinstance(rate, int | float) else ""
        probed = f"; probed: {', '.join(record['probes'])}" if record.get("probes") else ""
        return (f"done    {trial.name}: {record.get('num_timesteps', trial.steps)} steps, "
                f"{format_duration(outcome.wall_s)}{speed}; {_eval_summary(out / trial.name)}{probed}")
    if outcome.status == "interrupted":
        return f"stopped {trial.name} after {format_duration(outcome.wall_s)}: checkpointed, runs on when resumed"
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


def run_sweep(
    trials: Sequence[Trial],
    out: Path,
    executor: LocalExecutor | RayExecutor,
    *,
    busy: str = "wait",
    progress: bool | None = None,
    echo: Callable[[str], None] | None = None,
    export: Path | None = None,
) -> SweepReport:
    """Run every trial of ``trials`` that is not complete yet on ``executor``; see the module docstring.

    :param busy: a trial another process holds: ``wait`` for it (then skip it if complete, else run it) or
        ``skip`` it.
    :param progress: the progress bar: True, False, or None for "only on a terminal".
    :param echo: where summary lines go (default: printed, above the bar).
    :param export: copy each complete trial's result files into ``export/NAME/``
        (:func:`~tolman.agents.sweep.export.export_run`): those complete before this sweep at its start, the
        others as they complete.
    :raises ValueError: see :func:`plan`, or an unknown ``busy``.
    """
    if busy not in BUSY_POLICIES:
        raise ValueError(f"--busy must be one of {', '.join(BUSY_POLICIES)}, got {busy!r}")
    out = Path(out)
    planned = plan(trials, out)
    report = SweepReport(total=len(planned))
    report.already_complete = report.complete = sum(p.state == "complete" for p in planned)
    atomic_write_json(sweep_dir(out) / "plan.json", {
        "trials": [{**p.trial.to_dict(), "state": p.state, "step": p.step} for p in planned],
        "executor": executor.name, "slots": executor.slots, "cpus_per_trial": executor.cpus_per_trial,
        "written_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    })
    queue = [p.trial for p in planned if p.state != "complete"]
    to_probe = {p.trial.name for p in planned if p.state == "probe"}
    if export is not None:
        for p in planned:
            if p.state == "complete":
                export_run(out / p.trial.name, Path(export) / p.trial.name)
    not_before: dict[str, float] = {}
    announced: set[str] = set()
    eta = _Eta(planned)
    t0 = time.monotonic()
    bar = tqdm(total=len(planned), initial=report.complete, desc="sweep", unit="trial", dynamic_ncols=True,
               disable={True: False, False: True, None: None}[progress], file=sys.stderr)
    def say_default(line: str) -> None:
        tqdm.write(line, file=sys.stdout)
        sys.stdout.flush()  # a sweep's stdout is usually a log file (nohup): a line per trial as it finishes

    say = echo or say_default

    def status_text() -> str:
        return (f"{report.complete}/{report.total} done, {len(executor.running())} running, "
                f"{len(report.failed)} failed, eta {format_duration(eta.seconds_left())}")

    def completed(name: str) -> None:
        if export is not None:
            export_run(out / name, Path(export) / name)
        report.complete += 1
        eta.finish(name)
        bar.update(1)

    def handle(outcome: Outcome) -> None:
        name = outcome.trial.name
        report.outcomes.append(outcome)
        if outcome.status == "busy":
            queue.append(outcome.trial)  # another process got there first: look again later
            not_before[name] = time.monotonic() + _BUSY_BACKOFF_S
            return
        if outcome.status == "complete":
            completed(name)
        elif outcome.status == "interrupted" and stop["signal"] is not None:
            report.stopped.append(name)
        else:
            report.failed.append(name)
            eta.drop(name)
            bar.update(1)
        say(f"{_summary(outcome, out)}  [{status_text()}]")

    try:
        with stop_on_signals("stopping the running trials (each checkpoints)") as stop:
            while (queue or executor.running()) and stop["signal"] is None:
                now = time.monotonic()
                for trial in [t for t in queue if not_before.get(t.name, 0) <= now]:
                    if len(executor.running()) >= executor.slots:
                        break
                    pid = _busy_holder(trial, out)
                    if pid is not None:
                        if busy == "skip":
                            queue.remove(trial)
                            report.skipped.append(trial.name)
                            eta.drop(trial.name)
                            say(f"skipped {trial.name}: held by PID {pid or '?'}")
                            continue
                        not_before[trial.name] = now + _BUSY_BACKOFF_S
                        if trial.name not in announced:
                            announced.add(trial.name)
                            say(f"waiting {trial.name}: held by PID {pid or '?'} (another sweep or tolman train)")
                        continue
                    queue.remove(trial)
                    if trial.name in announced and _completed_elsewhere(trial, out):
                        # The process it waited for finished it: nothing to run (no second session, no "done").
                        completed(trial.name)
                        say(f"skipped {trial.name}: completed by the process it waited for")
                        continue
                    if trial.name not in to_probe:
                        eta.start_clock()
                    executor.submit(trial)
                for outcome in executor.wait(timeout=1.0 if executor.running() else 0.0):
                    handle(outcome)
                if not executor.running() and queue:
                    time.sleep(min(1.0, max(0.0, min(not_before.get(t.name, 0) for t in queue) - time.monotonic())))
                eta.refresh(executor.running(), out)
                bar.set_postfix_str(status_text(), refresh=False)
                bar.refresh()
            if stop["signal"] is not None:
                report.stopped_by = stop["signal"]
                for outcome in executor.stop():
                    handle(outcome)
                report.stopped.extend(t.name for t in queue)
    finally:
        bar.close()
    report.wall_s = time.monotonic() - t0
    return report
