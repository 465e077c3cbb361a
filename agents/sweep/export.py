"""Copies of a finished trial's small result files, for committing beside the code.

A sweep runs for days in pieces, on machines that may be replaced; its checkpoints are large and stay in the
sweep folder. ``tolman sweep --export DIR`` copies what the leaderboard and the curves read (``manifest.json``,
``eval.csv``, ``progress.csv`` and the probe CSVs) into ``DIR/NAME/`` as each trial completes, so that folder can
be committed trial by trial and ``tolman leaderboard DIR`` works from a fresh clone.
"""

from __future__ import annotations

from pathlib import Path

from tolman.agents.rundir.files import atomic_write_bytes

__all__ = ["RESULT_FILES", "export_run"]

#: The files of a RUN_DIR that are results (small, text), the manifest last; probe CSVs come from ``probes/``.
RESULT_FILES: tuple[str, ...] = ("eval.csv", "progress.csv", "manifest.json")


def export_run(run_dir: Path, dest: Path) -> list[Path]:
    """Copy ``run_dir``'s result files into ``dest`` (each written atomically; the manifest last, so a copy with a
    manifest is whole); returns the written paths. Files ``dest`` holds that ``run_dir`` lacks are left alone.

    :raises ValueError: ``run_dir`` has no manifest, or ``dest`` is ``run_dir`` itself.
    """
    run_dir, dest = Path(run_dir), Path(dest)
    if not (run_dir / "manifest.json").is_file():
        raise ValueError(f"{run_dir} has no manifest.json: not a RUN_DIR to export")
    if dest.resolve() == run_dir.resolve():
        raise ValueError(f"--export must not be the sweep folder itself ({dest})")
    probes = sorted(str(p.relative_to(run_dir)) for p in (run_dir / "probes").glob("*.csv"))
    written = []
    for name in [*probes, *(n for n in RESULT_FILES if (run_dir / n).is_file())]:
        target = dest / name
        target.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(target, (run_dir / name).read_bytes())
        written.append(target)
    return written
