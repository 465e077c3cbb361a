"""Runs that are copies of another run, which a comparison of schedules must not count as independent samples.

Runs of one seed share the initialisation and, until the first switch, the whole trajectory. Under a dense
reward that is non-zero only near a goal (the mazes' Φ), a policy that has stopped entering arms gets exactly the
sparse reward after an S2D switch too, so the S2D run repeats Only Sparse step for step, and "S2D failed" there
means "sparse failed". Two columns of ``runs.csv`` say so:

* ``identical_to``: the first other RUN_DIR (by path) whose ``eval.csv`` is byte-identical to this one's (a path,
  not a run name: a copied directory keeps its original's name);
* ``same_as_sparse_until``: for an S2D run, the last evaluation step up to which its ``eval.csv`` equals that of
  Only Sparse at the same seed (same env, kwargs, recipe and budget): a value far beyond the run's switch step
  means the switch changed nothing for that long; the run's final step means it never diverged. Empty where there
  is no such Only Sparse run, or the two differ from the first evaluation on.
"""

from __future__ import annotations

import hashlib
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from tolman.agents.rundir.files import read_csv
from tolman.schedules import is_sparse_to_dense

__all__ = ["COPY_COLUMNS", "flag_copies"]

#: The columns :func:`flag_copies` fills in.
COPY_COLUMNS = ("identical_to", "same_as_sparse_until")


def _eval_hash(run_dir: Path) -> str | None:
    path = Path(run_dir) / "eval.csv"
    data = path.read_bytes() if path.is_file() else b""
    return hashlib.sha1(data).hexdigest() if data.strip() else None


def _evaluations(run_dir: Path) -> dict[int, list[dict[str, str]]]:
    by_step: dict[int, list[dict[str, str]]] = defaultdict(list)
    for row in read_csv(Path(run_dir) / "eval.csv"):
        try:
            by_step[int(float(row["step"]))].append(row)
        except (KeyError, TypeError, ValueError):
            continue
    return dict(by_step)


def _same_until(mine: Mapping[int, list[dict[str, str]]], sparse: Mapping[int, list[dict[str, str]]]) -> int | None:
    """The last step of the common prefix of the two runs' evaluations; None when the first ones differ."""
    last = None
    for step in sorted(mine):
        if sparse.get(step) != mine[step]:
            break
        last = step
    return last


def _is_only_sparse(manifest: Mapping[str, Any]) -> bool:
    schedule = manifest.get("schedule") or {}
    return list(schedule.get("stages") or []) == ["sparse"] and not schedule.get("intrinsic")


def flag_copies(rows: Sequence[dict[str, Any]], manifests: Sequence[Mapping[str, Any]]) -> None:
    """Fill :data:`COPY_COLUMNS` into ``rows`` (``runs.csv`` rows with ``run_dir``), in place.

    :param manifests: each row's manifest, in the same order.
    """
    groups: dict[str, list[str]] = defaultdict(list)
    hashes = [_eval_hash(Path(r["run_dir"])) for r in rows]
    for row, digest in zip(rows, hashes, strict=True):
        if digest is not None:  # no evaluations: nothing to be a copy of
            groups[digest].append(str(row["run_dir"]))
    for row, digest in zip(rows, hashes, strict=True):
        others = sorted(path for path in groups.get(digest or "", []) if path != str(row["run_dir"]))
        row["identical_to"] = others[0] if others else ""

    def identity(row: Mapping[str, Any]) -> tuple[str, ...]:
        return tuple(str(row[k]) for k in ("env", "kwargs", "split", "recipe", "steps", "seed"))

    sparse = {identity(r): r for r, m in zip(rows, manifests, strict=True) if _is_only_sparse(m)}
    read: dict[str, dict[int, list[dict[str, str]]]] = {}  # each eval.csv parsed once, however many S2D runs share it

    def evaluations(row: Mapping[str, Any]) -> dict[int, list[dict[str, str]]]:
        if row["run_dir"] not in read:
            read[row["run_dir"]] = _evaluations(Path(row["run_dir"]))
        return read[row["run_dir"]]

    for row in rows:
        row["same_as_sparse_until"] = ""
        stages = [s for s in str(row.get("stages") or "").split(">") if s]
        baseline = sparse.get(identity(row))
        if baseline is not None and is_sparse_to_dense(stages):
            until = _same_until(evaluations(row), evaluations(baseline))
            row["same_as_sparse_until"] = "" if until is None else until
