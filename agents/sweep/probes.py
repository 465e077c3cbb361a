"""Probes a sweep runs on each trial's final checkpoint (preset key ``probes``, ``tolman sweep --probes``).

The paper's headline table pairs each schedule's success with its end-of-training SAM sharpness, so a sweep can
measure it as part of the trial: once training is complete, each listed probe runs with its defaults on the last
checkpoint (what ``tolman probe NAME RUN_DIR --checkpoints last`` does: the probe module's ``probe()``, called in
the trial's process), and its CSV lands in ``RUN_DIR/probes/``, where
``tolman sweep --export`` and ``tolman leaderboard`` find it. A trial counts as complete only when its run is
complete *and* every listed probe has a row at the final step, so a sweep killed during a probe, or a probe added
to a preset after its trials finished, is made good by running the same sweep again (the training is not
repeated: the run is complete).

Only probes whose result is one CSV with a ``step`` column can be checked that way; :data:`SWEEP_PROBES` lists them.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from tolman.agents.rundir.files import read_csv
from tolman.agents.rundir.results import to_float
from tolman.probes.defaults import (
    ACTIONS_CSV,
    CHOICE_CSV,
    FINAL_EVAL_CSV,
    GOAL_USE_CSV,
    MAP_DECODING_CSV,
    RNN_DISTANCE_CSV,
    SHARPNESS_CSV,
)
from tolman.references import import_reference

__all__ = ["SWEEP_PROBES", "missing_probes", "parse_probes", "run_probes"]

#: ``tolman probe`` name -> the function ``fn(run_dir, checkpoints, progress=...)`` that runs it (a
#: :mod:`tolman.references` ``module:attr``), and the CSV it writes into ``RUN_DIR/probes/`` (the module's ``CSV``;
#: the names live in :mod:`tolman.probes.defaults`, so planning a sweep imports no torch).
_PROBES: dict[str, tuple[str, str]] = {
    "sharpness": ("tolman.probes.sharpness:probe", SHARPNESS_CSV),
    "rnn-distance": ("tolman.probes.rnn_distance:probe", RNN_DISTANCE_CSV),
    "actions": ("tolman.probes.actions:probe", ACTIONS_CSV),
    "map-decoding": ("tolman.probes.map_decoding:probe", MAP_DECODING_CSV),
    "choice": ("tolman.probes.choice:probe_rows", CHOICE_CSV),  # Detour, Shortcut, CrossMaze: the first choice
    "final-eval": ("tolman.probes.final_eval:probe", FINAL_EVAL_CSV),  # the run's large final evaluation
    "goal-use": ("tolman.probes.goal_use:probe", GOAL_USE_CSV),  # the object rooms: does the policy use its goal
}
#: ``tolman probe`` name -> the CSV it writes into ``RUN_DIR/probes/``.
SWEEP_PROBES: dict[str, str] = {name: csv for name, (_, csv) in _PROBES.items()}


def parse_probes(value: Any, where: str = "--probes") -> tuple[str, ...]:
    """``sharpness,actions`` or a list of names -> the names in order, without repeats; ``""``/None -> ().

    :raises ValueError: an unknown name or a malformed value, naming ``where``.
    """
    if value is None or value == "":
        return ()
    if isinstance(value, str):
        items: Iterable[Any] = [v.strip() for v in value.split(",")]
    elif isinstance(value, Sequence):
        items = value
    else:
        raise ValueError(f"{where} must be a comma-separated string or a list of probe names, got {value!r}")
    names: list[str] = []
    for item in items:
        if item not in SWEEP_PROBES:
            raise ValueError(f"{where}: {item!r} is not a probe a sweep can run; known: {', '.join(SWEEP_PROBES)}")
        if item not in names:
            names.append(item)
    return tuple(names)


def missing_probes(run_dir: Path, probes: Sequence[str], manifest: Mapping[str, Any]) -> list[str]:
    """The probes of ``probes`` without a row at the final checkpoint's step in their CSV, for a complete run
    (its last checkpoint is written at ``num_timesteps``, the manifest's, so no checkpoint needs reading)."""
    final = to_float(manifest.get("num_timesteps"))
    missing = []
    for name in probes:
        steps = {to_float(r.get("step")) for r in read_csv(Path(run_dir) / "probes" / SWEEP_PROBES[name])}
        if final is None or final not in steps:
            missing.append(name)
    return missing


def run_probes(run_dir: Path, probes: Sequence[str]) -> None:
    """Run each of ``probes`` on ``run_dir``'s last checkpoint, in this process, with the probe's defaults: its
    module's ``probe(run_dir, "last", progress=False)``, as ``tolman probe NAME RUN_DIR --checkpoints last
    --no-progress`` runs it.

    :raises RuntimeError: a probe failed; the message names the probe, the RUN_DIR and the probe's error.
    """
    import torch

    torch.set_num_threads(1)  # what ``tolman probe`` sets by default (--torch-threads 1), as it always did here
    for name in probes:
        function, csv = _PROBES[name]
        try:
            rows = import_reference(function, "sweep probe")(run_dir, "last", progress=False)
        except Exception as exc:  # any failure fails the trial, and the next sweep probes it again
            reason = str(exc).strip().splitlines()
            raise RuntimeError(f"probe {name} failed on {run_dir}: {type(exc).__name__}"
                               f"{': ' + reason[0] if reason else ''}") from exc
        print(f"probe {name}: wrote {Path(run_dir) / 'probes' / csv} ({len(rows)} row(s))", flush=True)
