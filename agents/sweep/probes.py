"""Probes a sweep runs on each trial's final checkpoint (preset key ``probes``, ``tolman sweep --probes``).

The paper's headline table pairs each schedule's success with its end-of-training SAM sharpness, so a sweep can
measure it as part of the trial: once training is complete, each listed probe runs with its defaults on the last
checkpoint (``tolman probe NAME RUN_DIR --checkpoints last``), and its CSV lands in ``RUN_DIR/probes/``, where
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

__all__ = ["SWEEP_PROBES", "missing_probes", "parse_probes", "run_probes"]

#: ``tolman probe`` name -> the CSV it writes into ``RUN_DIR/probes/``.
SWEEP_PROBES: dict[str, str] = {
    "sharpness": "sharpness.csv",
    "rnn-distance": "rnn_distance.csv",
    "actions": "action_frequency.csv",
    "map-decoding": "map_decoding.csv",
}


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
    """Run each of ``probes`` on ``run_dir``'s last checkpoint, in this process, with the probe's defaults.

    :raises RuntimeError: a probe exited non-zero (its one-line error went to stderr: the trial's log).
    """
    from tolman.cli import main as cli_main

    for name in probes:
        rc = cli_main(["probe", name, str(run_dir), "--checkpoints", "last", "--no-progress"])
        if rc != 0:
            raise RuntimeError(f"probe {name} exited {rc} (its message is in the trial log)")
