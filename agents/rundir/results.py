"""Reading a RUN_DIR's results back: its manifest, the final held-out evaluation, its evaluation curve and probes.

Columns are read by name and missing ones are tolerated, so run directories written by older (or newer) code,
whose ``eval.csv`` has fewer (or more) columns, still read; what a column means is documented in
:mod:`tolman.agents.train.evaluation`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tolman.agents.rundir.files import read_csv

__all__ = ["EVAL_METRICS", "EvalCurve", "RunResults", "find_run_dirs", "primary_goal", "read_manifest", "read_run",
           "to_float"]

#: eval.csv columns that are metrics (in display order); any of them may be absent.
EVAL_METRICS = ("success_rate", "success_tight", "episode_length", "episode_length_median", "return")
#: Goal groups in order of preference for "the" held-out figure: the held-out goal, else every episode.
_GOALS = ("held_out", "all")


def read_manifest(path: Path) -> dict[str, Any] | None:
    """The manifest at ``path``, None if there is none (the same rule as
    :func:`tolman.agents.train.resume.read_manifest`,
    without importing the trainer: sweeps and leaderboards read thousands of manifests and no checkpoint).

    :raises ValueError: it exists but does not read as a JSON object.
    """
    if not Path(path).is_file():
        return None
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot read {path}: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"cannot read {path}: not a JSON object")
    return data


def to_float(value: Any) -> float | None:
    """A CSV cell as a finite float; None for empty, non-numeric or non-finite cells."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def primary_goal(rows: Sequence[dict[str, str]]) -> str | None:
    """The goal group a run is judged on: ``held_out`` where eval.csv has it (the cross maze), else ``all``."""
    goals = {r.get("goal") for r in rows}
    return next((g for g in _GOALS if g in goals), None)


@dataclass(frozen=True)
class EvalCurve:
    """One goal group's evaluations over training: ``steps`` and a list of values per metric."""

    steps: tuple[int, ...] = ()
    values: dict[str, tuple[float | None, ...]] = field(default_factory=dict)


@dataclass(frozen=True)
class RunResults:
    """What a RUN_DIR says about its run.

    :ivar final: the metrics of the last evaluation of :attr:`goal` (None where the column is missing or empty).
    :ivar curve: every evaluation of :attr:`goal`.
    :ivar sharpness: the last row of ``probes/sharpness.csv`` (the probe of the final checkpoint), if probed.
    """

    run_dir: Path
    manifest: dict[str, Any]
    split: str | None
    goal: str | None
    final_step: int | None
    final: dict[str, float | None]
    n_episodes: int | None
    n_unfinished: int | None
    curve: EvalCurve
    sharpness: float | None

    @property
    def status(self) -> str:
        return str(self.manifest.get("status", "unknown"))


def _sharpness(run_dir: Path) -> float | None:
    rows = [r for r in read_csv(run_dir / "probes" / "sharpness.csv") if to_float(r.get("step")) is not None]
    if not rows:
        return None
    last = max(rows, key=lambda r: float(r["step"]))
    return to_float(last.get("sharpness"))


def read_run(run_dir: Path, goal: str | None = None) -> RunResults:
    """Read ``run_dir``, judging it on the goal group ``goal`` (default :func:`primary_goal`).

    :raises ValueError: it has no readable ``manifest.json``, or its ``eval.csv`` has evaluations but none of
        ``goal`` (so a run is never silently judged on another group, nor dropped).
    """
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir / "manifest.json")
    if manifest is None:
        raise ValueError(f"{run_dir} has no manifest.json (not a tolman RUN_DIR)")
    rows = [r for r in read_csv(run_dir / "eval.csv") if to_float(r.get("step")) is not None]
    if goal is None:
        goal = primary_goal(rows)
    elif rows and not any(r.get("goal") == goal for r in rows):
        have = ", ".join(sorted({str(r.get("goal")) for r in rows}))
        raise ValueError(f"goal: {run_dir}/eval.csv has no goal group {goal!r} (it has {have})")
    mine = sorted((r for r in rows if r.get("goal") == goal), key=lambda r: float(r["step"]))
    last = mine[-1] if mine else {}
    curve = EvalCurve(tuple(int(float(r["step"])) for r in mine),
                      {m: tuple(to_float(r.get(m)) for r in mine) for m in EVAL_METRICS if any(m in r for r in mine)})
    n_episodes, n_unfinished = to_float(last.get("n_episodes")), to_float(last.get("n_unfinished"))
    return RunResults(
        run_dir=run_dir, manifest=manifest, split=last.get("split"), goal=goal,
        final_step=int(float(last["step"])) if last else None,
        final={m: to_float(last.get(m)) for m in EVAL_METRICS},
        n_episodes=None if n_episodes is None else int(n_episodes),
        n_unfinished=None if n_unfinished is None else int(n_unfinished),
        curve=curve, sharpness=_sharpness(run_dir),
    )


def find_run_dirs(paths: Sequence[Path]) -> list[Path]:
    """Every RUN_DIR (a folder with ``manifest.json``) at or below ``paths``, sorted, sweep bookkeeping skipped.

    :raises ValueError: a path that does not exist.
    """
    found: set[Path] = set()
    for path in map(Path, paths):
        if not path.exists():
            raise ValueError(f"{path} does not exist")
        if (path / "manifest.json").is_file():
            found.add(path)
            continue
        for manifest in path.rglob("manifest.json"):
            if not any(part.startswith(".") for part in manifest.relative_to(path).parts[:-1]):
                found.add(manifest.parent)
    return sorted(found)
