"""One trial's process: ``python -m tolman.agents.sweep.worker TRIAL_JSON OUT CPUS``.

Both executors start trials this way (a fresh process per trial: no PyBullet client, torch state or leaked
memory outlives its trial). The process

1. sends itself one SIGTERM when its parent dies (a watcher thread sees its parent PID change), so a sweep
   killed with SIGKILL leaves no orphan training on: the trainer's SIGTERM handler checkpoints and marks the run
   ``interrupted``, and the restarted sweep resumes it. (Not ``PR_SET_PDEATHSIG``: the kernel sends that signal
   again each time a subreaper the orphan was handed to exits, and the trainer takes a second signal as "stop
   now, no checkpoint");
2. claims the trial (:func:`~tolman.agents.sweep.claims.claim_trial`) and its cores
   (:func:`~tolman.agents.sweep.claims.claim_cpus`), pinning itself to them;
3. trains with ``resume=True`` (a complete run is not re-run, a running, interrupted or failed one continues from
   its newest valid checkpoint), envs in-process when it has one core, in worker processes otherwise; then runs
   the trial's probes that have not run on the final checkpoint (:mod:`tolman.agents.sweep.probes`);
4. writes ``OUT/.sweep/results/NAME.json`` (status, steps, time inside ``train()``, cores) and exits with
   :data:`EXIT_BUSY` when another process holds the trial, 0 when the run is complete, else non-zero.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any

from tolman.agents.rundir.files import atomic_write_json
from tolman.agents.sweep.claims import claim_cpus, claim_trial, sweep_dir
from tolman.agents.sweep.grid import Trial

__all__ = ["EXIT_BUSY", "PARENT_ENV", "main", "result_path", "run_trial"]

#: Exit code of a trial another process holds (EX_TEMPFAIL): not a failure, try again later.
EXIT_BUSY = 75
#: Environment variable with the PID of the process that started the trial.
PARENT_ENV = "TOLMAN_SWEEP_PARENT"
#: Seconds between looks at the parent PID.
_WATCH_S = 0.1


def result_path(out: Path, name: str) -> Path:
    return sweep_dir(out) / "results" / f"{name}.json"


def _stop_when_parent_dies() -> None:
    """One SIGTERM to this process once its parent is gone (its PID as a child changes); exit at once if the
    parent that started it is gone already."""
    expected = os.environ.get(PARENT_ENV)
    parent = int(expected) if expected and expected.isdigit() else os.getppid()
    if os.getppid() != parent:
        raise SystemExit("tolman: sweep trial's parent exited before the trial started")

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(_WATCH_S)
        print("tolman sweep: the sweep that started this trial is gone; stopping the trial", file=sys.stderr,
              flush=True)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="tolman-parent-watch", daemon=True).start()


def run_trial(trial: Trial, out: Path, cpus: int) -> dict[str, Any]:
    """Claim, pin, train; returns the result record (also written to :func:`result_path`)."""
    from tolman.agents.rundir.lock import RunDirLocked

    record: dict[str, Any] = {"name": trial.name, "pid": os.getpid(), "host": socket.gethostname(), "cpus": None,
                              "status": "failed", "num_timesteps": None, "train_s": None, "error": None}
    started = time.perf_counter()
    try:
        with claim_trial(out, trial.name), claim_cpus(cpus) as cores:
            record["cpus"] = cores
            from tolman.agents.sweep.probes import missing_probes, run_probes
            from tolman.agents.train import TrainConfig, train  # after the claims: a busy trial costs no imports

            # One core: the envs step in-process (no worker to wake and no pipe per step, which a single core pays
            # for in full); more: the recipe's vector env.
            config = TrainConfig(**trial.train_kwargs(), out=Path(out) / trial.name, resume=True,
                                 vec_env="dummy" if cpus == 1 else None, progress=False)
            t0 = time.perf_counter()
            try:
                result = train(config)
            finally:
                record["train_s"] = round(time.perf_counter() - t0, 3)
            if result.status == "complete" and trial.probes:
                p0 = time.perf_counter()
                missing = missing_probes(config.out, trial.probes, result.manifest)
                run_probes(config.out, missing)  # raises: the trial fails, and the next sweep probes it again
                record.update(probes=missing, probe_s=round(time.perf_counter() - p0, 3))
            record.update(status=result.status, num_timesteps=result.num_timesteps,
                          steps_per_s=result.steps_per_s, interrupted_by=result.manifest.get("interrupted_by"))
    except RunDirLocked as exc:
        record.update(status="busy", holder=exc.pid, error=str(exc))
    except Exception as exc:  # the trial failed; the sweep goes on and reports it
        traceback.print_exc()
        record["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0][:500]
    record["wall_s"] = round(time.perf_counter() - started, 3)
    atomic_write_json(result_path(out, trial.name), record)
    return record


def _exit_code(record: dict[str, Any]) -> int:
    if record["status"] == "complete":
        return 0
    if record["status"] == "busy":
        return EXIT_BUSY
    if record["status"] == "interrupted":
        return {"SIGINT": 130, "SIGTERM": 143}.get(str(record.get("interrupted_by")), 1)
    return 1


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 3:
        print("usage: python -m tolman.agents.sweep.worker TRIAL_JSON OUT CPUS", file=sys.stderr)
        return 2
    _stop_when_parent_dies()
    trial = Trial.from_dict(json.loads(args[0]))
    print(f"tolman sweep: trial {trial.name} (pid {os.getpid()}) at {time.strftime('%Y-%m-%d %H:%M:%S')}",
          flush=True)
    record = run_trial(trial, Path(args[1]), int(args[2]))
    print(f"tolman sweep: {record['status']}" + (f": {record['error']}" if record["error"] else ""), flush=True)
    return _exit_code(record)


if __name__ == "__main__":
    raise SystemExit(main())
