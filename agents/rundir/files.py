"""Run-directory tables on top of :mod:`tolman.atomic`: every JSON, CSV and checkpoint is written to a temp
file, then ``os.replace``-d, so a run killed at any instant leaves the old or the new file, never a torn one.

What this adds: column inference for tables whose keys grow (SB3 log keys appear after the first update),
numpy-aware JSON, atomic figure PNGs, and reading a table back on resume.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from tolman.atomic import write_bytes_atomic, write_csv_atomic, write_text_atomic

__all__ = ["atomic_write_bytes", "atomic_write_csv", "atomic_write_json", "canonical_json", "json_default", "read_csv",
           "save_figure"]


def atomic_write_bytes(path: Path, data: bytes) -> None:
    write_bytes_atomic(path, data)


def json_default(value: Any) -> Any:
    """``json.dumps``'s ``default=`` for run files: numpy scalars and arrays as Python values, Paths as strings.

    :raises TypeError: anything else (a value that would silently become its ``str()`` is a bug to see).
    """
    if hasattr(value, "tolist"):  # numpy scalars and arrays
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def canonical_json(data: Any) -> str:
    """``data`` as the manifest stores it (same conversions as :func:`atomic_write_json`), keys sorted: two values
    that would be written alike compare equal (a tuple and a list, a numpy float and a float)."""
    return json.dumps(data, sort_keys=True, default=json_default)


def atomic_write_json(path: Path, data: Any) -> None:
    """Pretty JSON, atomically (numpy values and Paths converted; anything else is an error, not ``str()``)."""
    write_text_atomic(path, json.dumps(data, indent=2, default=json_default) + "\n")


def save_figure(fig: Any, path: Path, *, dpi: float) -> Path:
    """Write a matplotlib figure as PNG atomically (rendered into memory first, so a kill leaves the old file or
    the new one) and close it; returns ``path``. Only ``fig.savefig`` is used: matplotlib is imported here just to
    close the figure, which the caller has already imported it for."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return write_bytes_atomic(Path(path), buffer.getvalue())


def atomic_write_csv(path: Path, rows: Iterable[Mapping[str, Any]], columns: Sequence[str] | None = None) -> None:
    """Write the whole table atomically; ``columns`` default to every key seen, in first-seen order."""
    rows = list(rows)
    if columns is None:
        seen: dict[str, None] = {}
        for row in rows:
            seen.update(dict.fromkeys(row))
        columns = list(seen)
    write_csv_atomic(path, [{k: ("" if row.get(k) is None else row.get(k)) for k in columns} for row in rows],
                     columns)


def read_csv(path: Path) -> list[dict[str, str]]:
    """Rows of a CSV as dicts of strings; an absent file is an empty table."""
    path = Path(path)
    if not path.is_file():
        return []
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))
