"""Checkpoints: ``checkpoints/step_<N>.zip``, one self-contained file per save.

Each zip is SB3's own model archive plus a few entries of ours, so a checkpoint is valid or invalid as a
whole (no sidecar files that can go missing independently):

* ``tolman_state.json``: ``num_timesteps``, the schedule's ``stage_switches`` so far, and the run's
  requested ``steps``;
* ``tolman_rnd.pt``: the RND target/predictor/normaliser state (schedule ``rnd`` only);
* ``tolman_vecnormalize.pkl``: VecNormalize statistics, where a VecNormalize wrapper is used.

Names avoid the ``.pth`` suffix: SB3's loader treats every ``*.pth`` in the archive as a parameter file.
"""

from __future__ import annotations

import io
import json
import pickle
import re
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from stable_baselines3.common.base_class import BaseAlgorithm

from tolman.agents.rundir.files import atomic_write_bytes

__all__ = ["Checkpoint", "checkpoint_path", "find_valid_checkpoint", "list_checkpoints", "save_checkpoint"]

_STATE = "tolman_state.json"
_RND = "tolman_rnd.pt"
_VECNORM = "tolman_vecnormalize.pkl"
_NAME = re.compile(r"^step_(\d+)\.zip$")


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


def list_checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """``(step, path)`` of every ``step_<N>.zip``, newest first."""
    folder = Path(run_dir) / "checkpoints"
    found = []
    for path in folder.glob("step_*.zip") if folder.is_dir() else ():
        match = _NAME.match(path.name)
        if match:
            found.append((int(match.group(1)), path))
    return sorted(found, reverse=True)


def _read(path: Path) -> Checkpoint:
    with zipfile.ZipFile(path) as archive:
        bad = archive.testzip()  # CRC of every member: catches truncation and bit rot
        if bad is not None:
            raise zipfile.BadZipFile(f"member {bad!r} fails its CRC check")
        names = set(archive.namelist())
        for required in ("data", "policy.pth", _STATE):
            if required not in names:
                raise zipfile.BadZipFile(f"missing {required!r}")
        state = json.loads(archive.read(_STATE))
        rnd_state = None
        if _RND in names:
            rnd_state = torch.load(io.BytesIO(archive.read(_RND)), weights_only=False)
        vecnormalize = pickle.loads(archive.read(_VECNORM)) if _VECNORM in names else None
    step = int(state["num_timesteps"])
    match = _NAME.match(path.name)
    if match and int(match.group(1)) != step:
        raise ValueError(f"file name says step {match.group(1)} but the state says {step}")
    return Checkpoint(path=path, step=step, state=state, rnd_state=rnd_state, vecnormalize=vecnormalize)


def find_valid_checkpoint(run_dir: Path, *, warn: bool = True) -> Checkpoint | None:
    """The newest checkpoint that reads back whole; each corrupt newer one is skipped with a one-line warning."""
    for _, path in list_checkpoints(run_dir):
        try:
            return _read(path)
        except Exception as exc:  # any failure to read means "not a usable checkpoint"
            if warn:
                reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                print(
                    f"tolman: warning: skipping corrupt checkpoint {path} ({type(exc).__name__}: {reason})",
                    file=sys.stderr,
                    flush=True,
                )
    return None
