"""Checkpoints: ``checkpoints/step_<N>.zip``, one self-contained file per save.

Each zip is SB3's own model archive plus a few entries of ours, so a checkpoint is valid or invalid as a
whole (no sidecar files that can go missing independently):

* ``tolman_state.json``: ``num_timesteps``, the schedule's ``stage_switches`` so far, and the run's
  requested ``steps``;
* ``tolman_rnd.pt``: the RND target/predictor/normaliser state (schedule ``rnd`` only);
* ``tolman_vecnormalize.pkl``: VecNormalize statistics, where a VecNormalize wrapper is used.

Names avoid the ``.pth`` suffix: SB3's loader treats every ``*.pth`` in the archive as a parameter file.

This module is the one definition of the format, for ``tolman train`` (resume) and the probes alike: the members
(:data:`MODEL_MEMBERS`, :data:`REQUIRED_MEMBERS`), the validation (:func:`check_archive`: every member's CRC and
the required members; :func:`read_checkpoint` adds the step in the file name against the state's), the listing
(:func:`list_checkpoints`, :func:`step_in_name`) and the reading (:func:`read_checkpoint`,
:func:`read_vecnormalize`).
"""

from __future__ import annotations

import io
import json
import pickle
import re
import sys
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from stable_baselines3.common.base_class import BaseAlgorithm

from tolman.agents.rundir.files import atomic_write_bytes

__all__ = ["MODEL_MEMBERS", "REQUIRED_MEMBERS", "Checkpoint", "check_archive", "checkpoint_path",
           "find_valid_checkpoint", "list_checkpoints", "read_checkpoint", "read_vecnormalize", "save_checkpoint",
           "step_in_name"]

_STATE = "tolman_state.json"
_RND = "tolman_rnd.pt"
_VECNORM = "tolman_vecnormalize.pkl"
_NAME = re.compile(r"^step_(\d+)\.zip$")
#: Members every SB3 model zip has: a zip without them is not a model at all. A probe needs no more (it loads the
#: model, and the VecNormalize statistics where there are any).
MODEL_MEMBERS: tuple[str, ...] = ("data", "policy.pth")
#: Members of a checkpoint training resumes from: the model and our state (``num_timesteps``, stage switches).
REQUIRED_MEMBERS: tuple[str, ...] = (*MODEL_MEMBERS, _STATE)


@dataclass
class Checkpoint:
    """A checkpoint that passed validation, with its extra state already read."""

    path: Path
    step: int
    state: dict[str, Any]
    rnd_state: dict[str, Any] | None
    vecnormalize: Any | None


def checkpoint_path(run_dir: Path, step: int) -> Path:
    return Path(run_dir) / "checkpoints" / f"step_{int(step)}.zip"


def save_checkpoint(
    model: BaseAlgorithm,
    run_dir: Path,
    state: dict[str, Any],
    *,
    rnd_state: dict[str, Any] | None = None,
    vecnormalize: Any | None = None,
) -> Path:
    """Save ``model`` and the extra state as ``checkpoints/step_<num_timesteps>.zip``, atomically."""
    buffer = io.BytesIO()
    model.save(buffer)
    with zipfile.ZipFile(buffer, mode="a", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(_STATE, json.dumps({**state, "num_timesteps": int(model.num_timesteps)}))
        if rnd_state is not None:
            rnd_buffer = io.BytesIO()
            torch.save(rnd_state, rnd_buffer)
            archive.writestr(_RND, rnd_buffer.getvalue())
        if vecnormalize is not None:
            # VecNormalize pickles its wrapped venv unless it is detached; only the statistics are wanted.
            venv, vecnormalize.venv = vecnormalize.venv, None
            try:
                archive.writestr(_VECNORM, pickle.dumps(vecnormalize))
            finally:
                vecnormalize.venv = venv
    path = checkpoint_path(run_dir, model.num_timesteps)
    atomic_write_bytes(path, buffer.getvalue())
    return path


def step_in_name(path: Path) -> int | None:
    """The ``N`` of a ``step_<N>.zip`` file name; None for any other name."""
    match = _NAME.match(Path(path).name)
    return int(match.group(1)) if match else None


def list_checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """``(step, path)`` of every ``step_<N>.zip``, newest first."""
    folder = Path(run_dir) / "checkpoints"
    found = []
    for path in folder.glob("step_*.zip") if folder.is_dir() else ():
        step = step_in_name(path)
        if step is not None:
            found.append((step, path))
    return sorted(found, reverse=True)


def check_archive(archive: zipfile.ZipFile, required: Sequence[str] = REQUIRED_MEMBERS) -> set[str]:
    """Validate an open checkpoint zip: every member's CRC (which catches truncation and bit rot), then the
    ``required`` members (:data:`REQUIRED_MEMBERS` to resume from it, :data:`MODEL_MEMBERS` to load its model).

    :returns: the names of its members.
    :raises zipfile.BadZipFile: a member fails its CRC check, or required members are missing (all of them named).
    """
    bad = archive.testzip()
    if bad is not None:
        raise zipfile.BadZipFile(f"member {bad!r} fails its CRC check")
    names = set(archive.namelist())
    missing = [m for m in required if m not in names]
    if missing:
        raise zipfile.BadZipFile(f"missing {', '.join(missing)}")
    return names


def read_vecnormalize(archive: zipfile.ZipFile, names: set[str]) -> Any | None:
    """The VecNormalize statistics saved in a checkpoint (``names``: :func:`check_archive`'s), or None."""
    return pickle.loads(archive.read(_VECNORM)) if _VECNORM in names else None


def read_checkpoint(path: Path) -> Checkpoint:
    """Read and validate a checkpoint to resume from: :func:`check_archive` with :data:`REQUIRED_MEMBERS`, and the
    step in its file name must be the state's ``num_timesteps``.

    :raises Exception: any failure to read (``zipfile.BadZipFile``, ``ValueError``, ...): not a usable checkpoint.
    """
    with zipfile.ZipFile(path) as archive:
        names = check_archive(archive, REQUIRED_MEMBERS)
        state = json.loads(archive.read(_STATE))
        rnd_state = None
        if _RND in names:
            rnd_state = torch.load(io.BytesIO(archive.read(_RND)), weights_only=False)
        vecnormalize = read_vecnormalize(archive, names)
    step = int(state["num_timesteps"])
    named = step_in_name(path)
    if named is not None and named != step:
        raise ValueError(f"file name says step {named} but the state says {step}")
    return Checkpoint(path=path, step=step, state=state, rnd_state=rnd_state, vecnormalize=vecnormalize)


def find_valid_checkpoint(run_dir: Path, *, warn: bool = True) -> Checkpoint | None:
    """The newest checkpoint that reads back whole; each corrupt newer one is skipped with a one-line warning."""
    for _, path in list_checkpoints(run_dir):
        try:
            return read_checkpoint(path)
        except Exception as exc:  # any failure to read means "not a usable checkpoint"
            if warn:
                reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                print(
                    f"tolman: warning: skipping corrupt checkpoint {path} ({type(exc).__name__}: {reason})",
                    file=sys.stderr,
                    flush=True,
                )
    return None
