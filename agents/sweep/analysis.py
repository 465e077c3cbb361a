"""A preset's pre-registered analysis (preset key ``analysis``): what counts as learned, the primary contrasts and
the other contrasts, fixed in the preset before its first trial runs and read back by ``tolman leaderboard
--preset``, so the analysis of a grid cannot drift after its results are seen.

Schema (every key optional)::

    analysis:
      learned: success_tight>=0.75          # time-to-learn's threshold (tolman leaderboard --learned; its default)
      goal: train                           # the goal group time-to-learn is judged on (documentation: --goal)
      primary: [s2d-c2:dense, s2d-c2:sparse]  # Holm's family (--primary)
      contrasts: [s2d-c1:dense, d2s-c2:dense] # reported too, uncorrected (--contrasts)
      alpha: 0.05                           # the family-wise level the primary contrasts are judged at

Each value is parsed once here, with the leaderboard's own parsers, so a typo fails ``tolman sweep`` before any
trial, not the analysis after the last one. Every contrast's schedules must be schedules of the preset's grid.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from tolman.validation import is_finite_number

__all__ = ["ANALYSIS_KEYS", "Analysis", "parse_analysis"]

ANALYSIS_KEYS = ("learned", "goal", "primary", "contrasts", "alpha")


@dataclass(frozen=True)
class Analysis:
    """A preset's pre-registered analysis (see the module docstring); contrasts are ``(method, baseline)``."""

    learned: str | None = None
    """None: the leaderboard's default (``tolman leaderboard --learned``)."""
    goal: str | None = None
    primary: tuple[tuple[str, str], ...] = ()
    contrasts: tuple[tuple[str, str], ...] = ()
    alpha: float = 0.05

    def flag(self, pairs: Sequence[tuple[str, str]]) -> str:
        """``pairs`` as the leaderboard's ``--primary`` / ``--contrasts`` text."""
        return ",".join(f"{m}:{b}" for m, b in pairs)


def _contrasts(value: Any, where: str) -> tuple[tuple[str, str], ...]:
    from tolman.agents.leaderboard.paired import parse_contrasts

    if value is None:
        return ()
    if isinstance(value, str):
        text = value
    elif isinstance(value, Sequence) and all(isinstance(v, str) for v in value):
        text = ",".join(value)
    else:
        raise ValueError(f"{where} must be a list of METHOD:BASELINE strings, got {value!r}")
    return tuple(parse_contrasts(text, where))


def parse_analysis(value: Any, where: str, schedules: Sequence[str] = ()) -> Analysis | None:
    """The ``analysis`` mapping of a preset -> :class:`Analysis`; None for none.

    :param schedules: every schedule of the preset's grid; a contrast naming another is refused.
    :raises ValueError: unknown keys, an unparsable threshold or contrast, a contrast of a schedule the grid does
        not run, or an ``alpha`` outside (0, 1); the message names ``where`` and the key.
    """
    from tolman.agents.leaderboard.survival import parse_learned

    if value is None:
        return None
    if not isinstance(value, Mapping):
        raise ValueError(f"{where} must be a mapping with keys among {', '.join(ANALYSIS_KEYS)}")
    unknown = sorted(set(value) - set(ANALYSIS_KEYS))
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown}; known: {list(ANALYSIS_KEYS)}")
    learned = value.get("learned")
    if learned is not None:
        learned = str(learned)
        parse_learned(learned, f"{where}.learned")
    goal = value.get("goal")
    if goal is not None and (not isinstance(goal, str | int) or isinstance(goal, bool) or str(goal) == ""):
        raise ValueError(f"{where}.goal must be a goal group (held_out, train, all or a goal index), got {goal!r}")
    alpha = value.get("alpha", Analysis.alpha)
    if not is_finite_number(alpha) or not 0 < float(alpha) < 1:
        raise ValueError(f"{where}.alpha must be a number in (0, 1), got {alpha!r}")
    primary = _contrasts(value.get("primary"), f"{where}.primary")
    contrasts = _contrasts(value.get("contrasts"), f"{where}.contrasts")
    if schedules:
        for key, pairs in (("primary", primary), ("contrasts", contrasts)):
            stray = sorted({s for pair in pairs for s in pair} - set(schedules))
            if stray:
                raise ValueError(f"{where}.{key} names schedules the grid does not run: {', '.join(stray)}")
    return Analysis(learned, None if goal is None else str(goal), primary, contrasts, float(alpha))
