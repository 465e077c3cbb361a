"""Argument checks shared by the envs, benches and trainer, so each rule and its message exist once."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["positive_int"]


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
