"""Latent learning as leaderboard figures: a run's blind-alley errors after its reward onset.

Blodgett (1929) and Tolman and Honzik (1930) compared rats rewarded from the start with rats that explored the
maze unrewarded until day T: after T the delayed group's errors fell faster than the rewarded group's had fallen
from its own start. ``tolman train`` logs the errors per training episode (``diagnostics/blind_alley_entries`` in
``progress.csv``: the mean over the episodes that ended since the previous log line, from the latent maze's
``episode_metrics``), so each run gets three columns in ``runs.csv`` (:data:`LATENT_COLUMNS`):

* ``reward_onset``: the first env step at which the learner was paid a task reward. 0 when the schedule's first
  stage pays (``sparse``, ``dense``, ``s2d-*``); for ``none>sparse@T`` the step of the *first* env's switch into
  a paying stage (``stage_switches`` in the manifest: each env switches at its first episode boundary after T).
  None for a run never paid (``none``) or whose switch never came.
* ``errors_after_onset``: the mean errors per episode over the first :data:`ONSET_WINDOW` env steps after
  ``reward_onset``, the latent-learning comparison: a delayed group lower than the rewarded group is the effect.
* ``errors_final``: the mean over the run's last :data:`ONSET_WINDOW` steps, for every group (the never-rewarded
  one included): where each ends.

Each log line of the window counts once (the log has no per-line episode counts); lines with no ended episode
have no value and are skipped. Runs without the column (any env but the latent maze) get None in all three.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from tolman.agents.rundir.files import read_csv
from tolman.agents.rundir.results import to_float
from tolman.potentials import REWARD_FREE

__all__ = ["ERRORS_KEY", "LATENT_COLUMNS", "ONSET_WINDOW", "latent_columns", "reward_onset"]

#: The env steps over which ``errors_after_onset`` and ``errors_final`` average: 50k is the classic preset's T
#: (``none>sparse@50k``) and a third of its 150k runs, about 30-50 training episodes of the latent maze.
ONSET_WINDOW = 50_000
ERRORS_KEY = "diagnostics/blind_alley_entries"
LATENT_COLUMNS = ("reward_onset", "errors_after_onset", "errors_final")


def reward_onset(manifest: Mapping[str, Any]) -> int | None:
    """The first step at which the run's learner was paid a task reward (see the module docstring)."""
    stages = (manifest.get("schedule") or {}).get("stages") or []
    if not stages:
        return None
    if str(stages[0]) != REWARD_FREE:
        return 0
    paid = [int(e["step"]) for e in manifest.get("stage_switches") or []
            if isinstance(e, Mapping) and e.get("step") is not None and str(e.get("mode")) != REWARD_FREE]
    return min(paid) if paid else None


def _window_mean(steps: np.ndarray, values: np.ndarray, start: float, end: float) -> float | None:
    mine = values[(steps > start) & (steps <= end)]
    return round(float(mine.mean()), 6) if mine.size else None


def latent_columns(run_dir: Path, manifest: Mapping[str, Any], window: int = ONSET_WINDOW) -> dict[str, Any]:
    """:data:`LATENT_COLUMNS` of one run from its ``progress.csv``; all None without the errors column."""
    if window <= 0:
        raise ValueError(f"window must be a positive number of env steps, got {window}")
    pairs = [(to_float(r.get("time/total_timesteps")), to_float(r.get(ERRORS_KEY)))
             for r in read_csv(Path(run_dir) / "progress.csv")]
    pairs = [(s, v) for s, v in pairs if s is not None and v is not None]
    if not pairs:
        return dict.fromkeys(LATENT_COLUMNS)
    steps, values = (np.asarray(x, dtype=float) for x in zip(*sorted(pairs), strict=True))
    onset = reward_onset(manifest)
    last = to_float(manifest.get("num_timesteps")) or float(steps[-1])
    return {"reward_onset": onset,
            "errors_after_onset": None if onset is None else _window_mean(steps, values, onset, onset + window),
            "errors_final": _window_mean(steps, values, last - window, last)}
