"""Axis formatting shared by the curve plots (``tolman curves``, ``tolman leaderboard --plots``)."""

from __future__ import annotations

from typing import Any

__all__ = ["steps_label"]


def steps_label(value: float, _pos: Any = None) -> str:
    """``150k``, ``2.5M``: full step counts run into each other on a 5-inch axis (a matplotlib FuncFormatter)."""
    for scale, suffix in ((1e6, "M"), (1e3, "k")):
        if abs(value) >= scale:
            return f"{value / scale:g}{suffix}"
    return f"{value:g}"
