"""Reward schedules: which reward mode an environment runs in at each point of a training run.

A schedule is an ordered list of *stages* (reward modes such as ``"sparse"`` or ``"dense"``) and the
transition steps ``T_1 < ... < T_{N-1}`` at which each later stage starts. Steps are **global
environment steps**, summed over all parallel environments, because that is what SB3's
``model.num_timesteps`` counts and what the paper's budgets ("10M frames") refer to; a per-env count
would make the switch point depend on ``n_envs``.

This module is pure parsing and arithmetic: applying a schedule to running environments (episode
boundaries, ``set_reward``) is :class:`tolman.agents.train.schedule_callback.RewardScheduleCallback`'s job,
and the per-environment transition points C1/C2/C3 live in :mod:`tolman.agents.train.transition_points`.

Spec grammar accepted by :func:`parse_schedule`::

    sparse | dense | none | rnd                single stage (none = reward-free; rnd = sparse + RND bonus)
    s2d-c1 | s2d-c2 | s2d-c3                   sparse -> dense at C1 / C2 / C3
    d2s-c1 | d2s-c2 | d2s-c3                   dense -> sparse at C1 / C2 / C3
    s2d@T | d2s@T                              two stages, switch at step T
    MODE>MODE@T1>MODE@T2...                    any number of stages; each later stage says where it starts

Steps are integers or ``250k``, ``1M``, ``1.5M``, ``1e6``, ``250_000``.

``none`` is the reward-free mode of Blodgett's latent-learning groups: ``none`` (never rewarded) and
``none>sparse@T`` (rewarded from step T on) are ordinary schedules, their switches recorded like any other;
the learner is paid 0 in a ``none`` stage while ``info["sparse_reward"]`` keeps reporting the task reward
(:data:`tolman.potentials.REWARD_MODES`).
"""

from __future__ import annotations

import bisect
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from typing import Any

from tolman.potentials import CURRICULUM_MODES, REWARD_MODES
from tolman.validation import positive_int

__all__ = [
    "BUILTIN_SCHEDULES",
    "INTRINSIC_STAGES",
    "STAGE_MODES",
    "Schedule",
    "is_sparse_to_dense",
    "parse_schedule",
    "parse_steps",
    "uses_c_points",
]

#: Reward modes a stage may name: the envs' own (:data:`tolman.potentials.REWARD_MODES`), not a copy, and the
#: curriculum modes only some envs take (:data:`tolman.potentials.CURRICULUM_MODES`: FourObjects' ``goal``).
STAGE_MODES: tuple[str, ...] = REWARD_MODES + CURRICULUM_MODES

#: Single-stage names that are not reward modes themselves: name -> (env reward mode, intrinsic bonus).
#: RND keeps the env's task reward sparse and adds its bonus on the learner side, so the env only ever
#: sees "sparse"; the ``intrinsic`` flag tells the trainer to build the RND module.
INTRINSIC_STAGES: dict[str, tuple[str, str]] = {"rnd": ("sparse", "rnd")}

#: Every built-in schedule name, in the order docs and error messages list them.
BUILTIN_SCHEDULES: tuple[str, ...] = (
    "sparse",
    "dense",
    "rnd",
    "s2d-c1",
    "s2d-c2",
    "s2d-c3",
    "d2s-c1",
    "d2s-c2",
    "d2s-c3",
)

# Two-stage shorthands, for both the ``-cK`` built-ins and the ``@T`` custom forms.
_SHORTHANDS: dict[str, tuple[str, str]] = {"s2d": ("sparse", "dense"), "d2s": ("dense", "sparse")}
_C_NAME = re.compile(r"^(s2d|d2s)-c([123])$")
# Sign is captured (not rejected by the regex) so "-5" gets a "negative" message, not "unparsable".
_STEPS = re.compile(r"^([+-]?)(\d+(?:\.\d*)?|\.\d+)(?:e([+-]?\d+))?([kmg]?)$")
_SUFFIX = {"": 1, "k": 10**3, "m": 10**6, "g": 10**9}


def is_sparse_to_dense(stages: Sequence[str]) -> bool:
    """Whether ``stages`` are an S2D schedule's: sparse first, dense at the end (``s2d-cK``, ``s2d@T``,
    ``sparse>dense@T``, in any spelling). The one definition of "S2D": the leaderboard compares these against
    every other schedule, reading the stages a run's manifest stored, never the spec string."""
    return len(stages) > 1 and stages[0] == "sparse" and stages[-1] == "dense"


@dataclass(frozen=True)
class Schedule:
    """An ordered list of reward stages and the global steps at which each later stage starts.

    ``switch_steps[k - 1]`` is ``T_k``, the first global step of stage ``k``; stage 0 runs from step 0.
    The schedule says which stage is *in force* at a step; when an environment actually changes mode is
    decided by episode boundaries (see the callback), never mid-episode.
    """

    name: str
    stages: tuple[str, ...]
    switch_steps: tuple[int, ...]
    intrinsic: str | None = None

    def __post_init__(self) -> None:
        # Validate here too (not only in parse_schedule) so schedules rebuilt from a manifest or made
        # by hand can't silently carry an impossible shape into a long run.
        if not self.stages:
            raise ValueError(f"schedule {self.name!r}: needs at least one stage")
        for mode in self.stages:
            if mode not in STAGE_MODES:
                raise ValueError(
                    f"schedule {self.name!r}: unknown stage mode {mode!r}; "
                    f"known modes: {', '.join(STAGE_MODES)}"
                )
        if len(self.switch_steps) != len(self.stages) - 1:
            raise ValueError(
                f"schedule {self.name!r}: {len(self.stages)} stages need {len(self.stages) - 1} "
                f"switch steps, got {len(self.switch_steps)}"
            )
        for step in self.switch_steps:
            if isinstance(step, bool) or not isinstance(step, int):
                raise ValueError(f"schedule {self.name!r}: switch step {step!r} is not an int")
            if step <= 0:
                raise ValueError(f"schedule {self.name!r}: switch step {step} must be > 0")
        for prev, nxt in zip(self.switch_steps, self.switch_steps[1:], strict=False):
            if nxt <= prev:
                raise ValueError(
                    f"schedule {self.name!r}: switch steps must be strictly increasing, got {prev} then {nxt}"
                )

    @property
    def is_sparse_to_dense(self) -> bool:
        """An S2D schedule (:func:`is_sparse_to_dense` of its stages)."""
        return is_sparse_to_dense(self.stages)

    @property
    def num_stages(self) -> int:
        """Number of stages (1 for a constant schedule)."""
        return len(self.stages)

    def stage_at(self, step: int) -> int:
        """Index of the stage in force at global step ``step``: the number of ``T_k <= step``."""
        # bisect_right counts the T_k that are <= step, which is exactly "T_k is the first step of stage k".
        return bisect.bisect_right(self.switch_steps, step)

    def mode_at(self, step: int) -> str:
        """Reward mode of the stage in force at global step ``step``."""
        return self.stages[self.stage_at(step)]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form for the run manifest (round-trips through :meth:`from_dict`)."""
        return {
            "name": self.name,
            "stages": list(self.stages),
            "switch_steps": list(self.switch_steps),
            "intrinsic": self.intrinsic,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Schedule:
        """Rebuild a schedule from :meth:`to_dict` output, e.g. when resuming from a manifest."""
        return cls(
            name=str(data["name"]),
            stages=tuple(str(s) for s in data["stages"]),
            switch_steps=tuple(int(t) for t in data["switch_steps"]),
            intrinsic=data.get("intrinsic"),
        )


def parse_steps(text: str) -> int:
    """Parse a step count such as ``250000``, ``250k``, ``1M``, ``1.5M``, ``1e6`` or ``250_000``.

    Decimal arithmetic (not float) so ``1.5M`` is exactly 1_500_000 and fractional results such as
    ``1.5`` or ``0.5k`` are rejected instead of being silently truncated.

    :raises ValueError: unparsable, negative or non-integral values.
    """
    raw = text
    cleaned = text.strip().replace("_", "").lower()
    match = _STEPS.match(cleaned)
    if match is None:
        raise ValueError(f"cannot parse step count {raw!r}: expected e.g. 250000, 250k, 1M, 1.5M or 1e6")
    sign, mantissa, exponent, suffix = match.groups()
    try:
        value = Decimal(mantissa) * (Decimal(10) ** int(exponent or 0)) * _SUFFIX[suffix]
    except InvalidOperation as exc:  # pragma: no cover - the regex only admits valid decimals
        raise ValueError(f"cannot parse step count {raw!r}") from exc
    if sign == "-" and value != 0:
        raise ValueError(f"step count {raw!r} is negative; steps count environment steps from 0")
    if value != value.to_integral_value():
        raise ValueError(f"step count {raw!r} is not a whole number of steps ({value})")
    return int(value)


def uses_c_points(spec: str) -> bool:
    """Whether ``spec`` is one of the ``s2d-cK``/``d2s-cK`` names that need the env's C points."""
    return _C_NAME.match(spec.strip().lower()) is not None


def _check_c_points(c_points: tuple[int, int, int] | None, spec: str) -> tuple[int, int, int]:
    if c_points is None:
        raise ValueError(
            f"schedule {spec!r} switches at a transition point C1/C2/C3 but no c_points were given; "
            "use schedule_for_env() or pass c_points=resolve_c_points(env_id, total_steps)"
        )
    points = tuple(c_points)
    if len(points) != 3 or any(isinstance(c, bool) or not isinstance(c, int) or c <= 0 for c in points):
        raise ValueError(f"c_points must be three positive ints, got {c_points!r}")
    if not points[0] < points[1] < points[2]:
        raise ValueError(f"c_points must be strictly increasing, got {c_points!r}")
    return points  # type: ignore[return-value]


def _spec_steps(spec: str, text: str) -> int:
    """:func:`parse_steps`, with the whole spec named in the error so the user sees where it came from."""
    try:
        return parse_steps(text)
    except ValueError as exc:
        raise ValueError(f"schedule {spec!r}: {exc}") from None


def _parse_stage_list(spec: str, body: str) -> tuple[tuple[str, ...], tuple[int, ...]]:
    """Parse ``MODE>MODE@T1>MODE@T2...`` (also a lone ``MODE``) into stages and switch steps."""
    stages: list[str] = []
    steps: list[int] = []
    for index, part in enumerate(body.split(">")):
        part = part.strip()
        if not part:
            raise ValueError(f"schedule {spec!r}: empty stage at position {index + 1}")
        mode, at, step_text = part.partition("@")
        mode = mode.strip()
        if not mode:
            raise ValueError(f"schedule {spec!r}: stage {part!r} has no reward mode before '@'")
        if mode not in STAGE_MODES:
            raise ValueError(
                f"schedule {spec!r}: unknown stage mode {mode!r}; known modes: {', '.join(STAGE_MODES)}"
            )
        if index == 0:
            # The first stage always starts at step 0; an explicit '@T' would leave [0, T) undefined.
            if at:
                raise ValueError(
                    f"schedule {spec!r}: the first stage {part!r} starts at step 0 and takes no '@T'"
                )
        else:
            if not at or not step_text.strip():
                raise ValueError(
                    f"schedule {spec!r}: stage {part!r} is missing '@T' (the global step at which it starts)"
                )
            steps.append(_spec_steps(spec, step_text))
        stages.append(mode)
    return tuple(stages), tuple(steps)


def parse_schedule(spec: str, *, total_steps: int, c_points: tuple[int, int, int] | None = None) -> Schedule:
    """Parse a schedule spec for a run of ``total_steps`` global environment steps.

    :param spec: a built-in name (:data:`BUILTIN_SCHEDULES`), ``s2d@T``/``d2s@T``, or a multi-stage
        ``MODE>MODE@T1>...`` string (see the module docstring).
    :param total_steps: the run's budget in global env steps. Every switch must be ``< total_steps``:
        a switch at or after the end would never happen, and a run labelled "s2d" that is really
        all-sparse is a silent experimental error, so it is rejected.
    :param c_points: the env's C1/C2/C3 global steps, already scaled to ``total_steps``
        (:func:`tolman.agents.train.transition_points.resolve_c_points`); required only by ``s2d-cK``/``d2s-cK``.
    :raises ValueError: with the reason and the offending text.
    """
    positive_int("total_steps", total_steps)
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"empty schedule spec {spec!r}; known schedules: {', '.join(BUILTIN_SCHEDULES)}")
    name = spec.strip()
    key = name.lower()
    intrinsic: str | None = None

    if key in STAGE_MODES:
        stages, steps = (key,), ()
    elif key in INTRINSIC_STAGES:
        mode, intrinsic = INTRINSIC_STAGES[key]
        stages, steps = (mode,), ()
    elif (c_match := _C_NAME.match(key)) is not None:
        points = _check_c_points(c_points, name)
        stages = _SHORTHANDS[c_match.group(1)]
        steps = (points[int(c_match.group(2)) - 1],)
    elif (short := key.partition("@"))[0].strip() in _SHORTHANDS and short[1]:
        step_text = short[2].strip()
        if not step_text:
            raise ValueError(f"schedule {name!r}: missing step after '@' (e.g. {short[0].strip()}@250k)")
        if ">" in step_text or "@" in step_text:
            raise ValueError(f"schedule {name!r}: s2d@T / d2s@T take exactly one step; use MODE>MODE@T>...")
        stages = _SHORTHANDS[short[0].strip()]
        steps = (_spec_steps(name, step_text),)
    elif ">" in key or key.partition("@")[0].strip() in STAGE_MODES:
        stages, steps = _parse_stage_list(name, key)
    else:
        shorthand = key.split("@")[0].strip()
        if shorthand in _SHORTHANDS:
            hint = f"; {shorthand} needs a switch step, e.g. {shorthand}@250k"
        else:
            hint = ""
        raise ValueError(
            f"unknown schedule {name!r}{hint}; known schedules: {', '.join(BUILTIN_SCHEDULES)}, "
            "or custom s2d@T, d2s@T, MODE>MODE@T1>MODE@T2 with modes "
            f"{', '.join(STAGE_MODES)}"
        )

    for step in steps:
        if step <= 0:
            raise ValueError(
                f"schedule {name!r}: switch step {step} must be > 0 (a switch at 0 is just the later "
                "stage from the start; name that single-stage schedule instead)"
            )
        if step >= total_steps:
            raise ValueError(
                f"schedule {name!r}: switch at step {step} is >= total_steps={total_steps}, so it would "
                "never happen; shorten the schedule or raise the budget"
            )
    for prev, nxt in zip(steps, steps[1:], strict=False):
        if nxt <= prev:
            raise ValueError(
                f"schedule {name!r}: switch steps must be strictly increasing, got {prev} then {nxt}"
            )
    return Schedule(name=name, stages=stages, switch_steps=steps, intrinsic=intrinsic)
