"""Argument checks shared by the envs, benches and trainer, so each rule and its message exist once."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["discrete_action_count", "is_finite_number", "json_object", "output_dir", "output_file", "positive_int",
           "require_discrete"]


def positive_int(name: str, value: Any, *, allow_zero: bool = False, maximum: int | None = None) -> int:
    """``value`` as an int, if it is an int (not a bool) that is > 0 (>= 0 with ``allow_zero``) and at most
    ``maximum``.

    :raises ValueError: naming ``name``.
    """
    low = 0 if allow_zero else 1
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValueError(f"{name} must be {'a non-negative' if allow_zero else 'a positive'} int, got {value!r}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name} must be at most {maximum}, got {value!r}")
    return int(value)


def is_finite_number(value: Any) -> bool:
    """Whether ``value`` is a finite int or float (a bool, a string or a list is not)."""
    return not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)


def discrete_action_count(action_space: Any) -> int | None:
    """``n`` of a ``Discrete(n)`` action space (duck-typed: an ``n`` and a scalar ``shape``), None for any other
    space: the one test behind every recipe key that only fits discrete policies."""
    n = getattr(action_space, "n", None)
    if n is None or getattr(action_space, "shape", None) != ():
        return None
    return int(n)


def _first_existing_parent(path: Path) -> Path:
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent


def output_file(flag: str, path: str | os.PathLike[str], *, create_parents: bool = False) -> Path:
    """``path`` as the file a command will write, checked before any work: not a directory, and its parent a
    directory (with ``create_parents``, the nearest existing ancestor, as the command makes the rest).

    :raises ValueError: ``"--out: /x/y is a directory; give a file path"``, ``"--out: parent /x/f is not a
        directory"``.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{flag}: {path} is a directory; give a file path")
    parent = _first_existing_parent(path) if create_parents else path.parent
    if not parent.is_dir():
        what = "does not exist" if not parent.exists() else "is not a directory"
        raise ValueError(f"{flag}: parent {parent} {what}")
    return path


def output_dir(flag: str, path: str | os.PathLike[str]) -> Path:
    """``path`` as the directory a command will write into (made, with its parents, when absent), checked before
    any work: not a file, and no existing ancestor a file.

    :raises ValueError: ``"--out: /x/f is a file; give a directory"``, ``"--out: parent /x/f is not a directory"``.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{flag}: {path} is a file; give a directory")
    parent = _first_existing_parent(path)
    if not path.exists() and not parent.is_dir():
        raise ValueError(f"{flag}: parent {parent} is not a directory")
    return path


def json_object(flag: str, text: str | None) -> dict[str, Any]:
    """``text`` (a flag's JSON, e.g. ``--env-kwargs``) as a dict; ``{}`` for None or empty.

    :raises ValueError: naming ``flag``: not JSON, or not a JSON object.
    """
    if not text:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{flag} is not valid JSON: {exc}") from None
    if not isinstance(value, dict):
        raise ValueError(f"{flag} must be a JSON object, got {text!r}")
    return value


def require_discrete(key: str, action_space: Any, why: str) -> int:
    """``n`` of a ``Discrete(n)`` ``action_space``; :raises ValueError: any other space, naming ``key`` and ``why``
    it needs a discrete one."""
    n = discrete_action_count(action_space)
    if n is None:
        raise ValueError(f"{key} needs a Discrete action space ({why}), got {action_space}")
    return n
