"""The resume decision: where a training session starts in its RUN_DIR.

A RUN_DIR is fresh, complete (never re-run), or resumable from its newest *valid* checkpoint. Whatever its status, a
RUN_DIR with a manifest answers only for the run it holds: the same env, env kwargs, schedule, seed, budget (``steps``
as asked), recipe and ``n_envs``; any other request is refused with every difference named, and nothing in it
changes. A manifest whose checkpoints and eval.csv are gone is refused too (not called complete). Checkpoints newer
than that one are unreadable; they are renamed ``*.corrupt`` (kept for inspection, never picked up again). The
run's CSV timelines are rewound to the resume step: rows after it belong to a future that did not happen.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tolman.agents.rundir.checkpoints import Checkpoint, find_valid_checkpoint, list_checkpoints
from tolman.agents.rundir.files import canonical_json, read_csv
from tolman.agents.rundir.lock import LOCK_NAME

__all__ = ["IDENTITY", "ResumePoint", "identity_differences", "read_manifest", "resume_point", "run_identity"]

#: Config keys that make a RUN_DIR one run: resuming with any other value would splice two runs together. The
#: last two (the RewardSchedule wrapper's ``--potential`` and ``--success``) are None for a tolman env, and a
#: manifest written before they existed reads as None too.
IDENTITY = ("env_id", "schedule", "seed", "steps", "recipe", "potential", "success")


def run_identity(config: Any) -> dict[str, Any]:
    """The :data:`IDENTITY` values of a :class:`~tolman.agents.train.config.TrainConfig` (as the user gave them)."""
    return {key: getattr(config, key, None) for key in IDENTITY}


@dataclass(frozen=True)
class ResumePoint:
    """Where this session starts.

    :ivar run_dir: the RUN_DIR.
    :ivar old: the manifest of the earlier sessions; None for a fresh run.
    :ivar ckpt: the checkpoint to continue from; None starts at step 0.
    """

    run_dir: Path
    old: dict[str, Any] | None
    ckpt: Checkpoint | None

    @property
    def start(self) -> int:
        """``num_timesteps`` this session starts at."""
        return self.ckpt.step if self.ckpt is not None else 0

    @property
    def complete(self) -> bool:
        """The run already finished: nothing to train."""
        return self.old is not None and self.old.get("status") == "complete"

    def eval_rows(self) -> list[dict[str, Any]]:
        """Earlier sessions' ``eval.csv`` rows up to the resume step."""
        if self.old is None:
            return []
        return [r for r in read_csv(self.run_dir / "eval.csv") if int(r["step"]) <= self.start]

    def progress_rows(self) -> list[dict[str, Any]]:
        """Earlier sessions' ``progress.csv`` rows up to the resume step."""
        if self.old is None:
            return []
        return [r for r in read_csv(self.run_dir / "progress.csv")
                if int(float(r.get("time/total_timesteps") or 0)) <= self.start]

    def checkpoints(self) -> list[str]:
        """The manifest's checkpoint names that are still part of the timeline."""
        if self.ckpt is None:
            return []
        return [c for c in (self.old or {}).get("checkpoints", [])
                if int(c.removeprefix("step_").removesuffix(".zip")) <= self.start]


def read_manifest(path: Path) -> dict[str, Any] | None:
    """The manifest at ``path``; None if there is none.

    :raises ValueError: it exists but does not read as JSON.
    """
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot read {path}: {exc}; nothing was changed. Repair or restore it to --resume the "
                         "run, or choose another --out") from None


def _run_files(run_dir: Path) -> list[Path]:
    """What RUN_DIR holds besides its lock file (which the lock itself creates)."""
    if not run_dir.is_dir():
        return []
    return [p for p in run_dir.iterdir() if p.name != LOCK_NAME]


def _refuse_files_without_manifest(run_dir: Path) -> None:
    """A RUN_DIR with files but no manifest is never trained into, with or without ``resume``.

    Its checkpoints may be the only copy of a long run, and without the manifest nothing says which run they
    belong to (env, schedule, seed, steps, recipe); restarting from step 0 would overwrite them. The user decides.
    """
    files = _run_files(run_dir)
    if not files:
        return
    checkpoints = list_checkpoints(run_dir)
    if checkpoints:
        raise ValueError(
            f"{run_dir} holds {len(checkpoints)} checkpoint(s) (newest {checkpoints[0][1].name}) but no "
            "manifest.json, so nothing says which run they belong to; nothing was changed. Restore manifest.json "
            "and pass --resume, or move the RUN_DIR's files away (or choose another --out) to start a new run"
        )
    raise ValueError(f"{run_dir} exists and is not empty but has no manifest.json; nothing was changed; "
                     "choose another --out")


def _manifest_env_kwargs(old: dict[str, Any]) -> dict[str, Any] | None:
    had = (old.get("env") or {}).get("kwargs")
    return had if isinstance(had, dict) else None


def identity_differences(old: dict[str, Any], identity: dict[str, Any], *, env_kwargs: dict[str, Any] | None = None,
                         n_envs: int | None = None) -> list[str]:
    """Every way the requested run differs from the one ``old`` (a manifest) describes, as ``"key=old, not new"``.

    Compared: the :data:`IDENTITY` keys (``steps`` as asked, not as trained), each env kwarg (as the manifest stored
    them: tuples read back as lists, numpy values as numbers; a manifest without kwargs is not compared) and
    ``n_envs`` (only when the request names one).

    :param env_kwargs: the requested run's resolved env kwargs; None: not compared.
    :param n_envs: the requested ``n_envs``; None: whatever the run has.
    """
    config = old.get("config") or {}
    diffs = [f"{key}={config.get(key)!r}, not {identity.get(key)!r}"
             for key in IDENTITY if config.get(key) != identity.get(key)]
    had = _manifest_env_kwargs(old)
    if env_kwargs is not None and had is not None and canonical_json(had) != canonical_json(env_kwargs):
        # A different max_episode_steps or obs size would splice two protocols into one timeline.
        changed = sorted(k for k in {*had, *env_kwargs}
                         if canonical_json(had.get(k)) != canonical_json(env_kwargs.get(k)))
        diffs.append(f"env kwargs {', '.join(f'{k}={had.get(k)!r}' for k in changed)}, not "
                     f"{', '.join(f'{k}={env_kwargs.get(k)!r}' for k in changed)}")
    if n_envs is not None and n_envs != old.get("n_envs"):
        diffs.append(f"n_envs={old.get('n_envs')!r}, not {n_envs!r}")
    return diffs


def _check_same_run(old: dict[str, Any], identity: dict[str, Any], run_dir: Path, *,
                    env_kwargs: dict[str, Any] | None = None, n_envs: int | None = None) -> None:
    """Refuse a request for another run than the one in RUN_DIR, whatever its status: one error naming every
    difference (:func:`identity_differences`)."""
    diffs = identity_differences(old, identity, env_kwargs=env_kwargs, n_envs=n_envs)
    if diffs:
        raise ValueError(
            f"{run_dir} holds another run (status {old.get('status')!r}): {'; '.join(diffs)}; nothing was "
            "changed. Use the same arguments (and --resume to continue an incomplete run), or choose another --out"
        )


def _refuse_manifest_only(old: dict[str, Any], run_dir: Path) -> None:
    """A manifest whose run's files are gone (no checkpoint, no eval.csv) is neither complete nor resumable.

    Only an incomplete run that never wrote a checkpoint (it died before its first one, and before or without an
    evaluation) may restart from step 0 with ``resume``: it has nothing to lose.
    """
    if list_checkpoints(run_dir) or (run_dir / "eval.csv").is_file():
        return
    status, step = old.get("status"), int(old.get("num_timesteps") or 0)
    if status != "complete" and not old.get("checkpoints"):
        return
    raise ValueError(
        f"{run_dir} holds a manifest.json (status {status!r}, step {step}) but no checkpoints and no eval.csv: "
        "the run's files are gone, so it is neither complete nor resumable; nothing was changed. Restore its "
        "checkpoints/ and eval.csv, or remove manifest.json (or choose another --out) to start a new run"
    )


def resume_point(run_dir: Path, identity: dict[str, Any], *, resume: bool, n_envs: int | None,
                 env_kwargs: dict[str, Any] | None = None) -> ResumePoint:
    """Decide where the session starts, and set aside checkpoints newer than the newest valid one.

    :param identity: the :data:`IDENTITY` values of the requested run.
    :param env_kwargs: the requested run's resolved env kwargs (recipe and user kwargs merged); None: not checked.
    :param resume: the user asked to continue an existing run.
    :param n_envs: the requested ``n_envs`` (None: whatever the run has).
    :raises ValueError: the RUN_DIR holds another run (another env, env kwargs, schedule, seed, budget, recipe or
        ``n_envs``; checked whether or not the run is complete, every difference named), an incomplete run without
        ``resume``, a manifest whose checkpoints and eval.csv are gone, an unreadable manifest, or files but no
        manifest (with or without ``resume``: it never restarts from step 0 over existing files).
    """
    old = read_manifest(run_dir / "manifest.json")
    if old is None:
        _refuse_files_without_manifest(run_dir)
        return ResumePoint(run_dir, None, None)
    # Every call, complete run or not: a RUN_DIR never answers for another configuration.
    _check_same_run(old, identity, run_dir, env_kwargs=env_kwargs, n_envs=n_envs)
    _refuse_manifest_only(old, run_dir)
    if old.get("status") == "complete":
        return ResumePoint(run_dir, old, None)
    if not resume:
        raise ValueError(
            f"{run_dir} already holds a run (status {old.get('status')!r}); pass --resume to continue it "
            "or choose another --out"
        )

    ckpt = find_valid_checkpoint(run_dir)
    if ckpt is None:
        print(f"tolman: warning: no valid checkpoint in {run_dir}; restarting from step 0", file=sys.stderr)
    start = ckpt.step if ckpt else 0
    for step, path in list_checkpoints(run_dir):
        if step > start:  # newer than the newest valid one, so unreadable: keep it for inspection, out of the way
            path.rename(path.with_name(path.name + ".corrupt"))
    return ResumePoint(run_dir, old, ckpt)
