"""Reward-transition points C1/C2/C3 of a run, from its env's :class:`~tolman.spec.MazeSpec`.

Park et al., "From Sparse to Dense: Toddler-inspired Reward Transition in Goal-Oriented Reinforcement
Learning" (arXiv:2501.17842), train each task for a fixed budget and try three transition points; each built-in
spec carries the paper's figures (``spec.budget``; see :data:`tolman.registry.BUILTIN_SPECS`):

=============================  ==============  ======================================
env id                         paper budget    C1 / C2 / C3 (global frames)
=============================  ==============  ======================================
``Tolman/CrossMaze-v0``        10M frames      1M / 2M / 3M   (k * N with N = 1M)
``Tolman/Playroom-v0``         10M frames      1M / 2M / 3M   (k * N with N = 1M)
``Tolman/RoomSeen-v0``         1M frames       50k / 100k / 250k   (ViZDoom rooms)
``Tolman/RoomUnseen-v0``       1M frames       50k / 100k / 250k   (ViZDoom rooms)
=============================  ==============  ======================================

The ViZDoom rooms' points are not multiples of one unit (250k is not 3 * 50k), so a budget stores the three
points explicitly rather than a single N. One "frame" here is one environment step (the tolman envs do no frame
skipping), counted globally over all parallel envs, like SB3's ``num_timesteps``.

Runs shorter (or longer) than the paper's budget keep the *fractions* of the budget: :func:`resolve_c_points`
scales the points, so an S2D-C1 run of a 10M-frame task at 100k steps switches at 10k, i.e. after the same 10%
of training. An env without a budget (a user maze registered with ``budget=None``) uses
:data:`~tolman.spec.DEFAULT_C_FRACTIONS` of the run.

**Any Gymnasium env** trained under :class:`tolman.wrappers.RewardSchedule` (``tolman train --potential``;
``wrapped=True`` here) has no spec: it takes the paper's budget where :data:`tolman.testbeds.TESTBED_BUDGETS` has
one (LunarLander-v3: 1M frames, 100k / 200k / 400k), else the default fractions, scaled to ``--steps`` the same
way. Without the wrapper an id outside the registry has no C points (explicit ``s2d@T`` schedules still work).

**Three-stage S2D.** A budget whose ``stages`` are three (the FourObjects rooms: ``sparse``, ``goal``, ``dense``,
the paper's Stage-1/2/3) makes ``s2d-cK`` three stages: stage 2 from ``C_K``, stage 3 from ``C_K + C_1`` (one unit
``N = C_1`` later: C1 = 1N/2N, C2 = 2N/3N, C3 = 3N/4N).
"""

from __future__ import annotations

import dataclasses
import re
from fractions import Fraction

from tolman.registry import get_spec
from tolman.schedules import Schedule, parse_schedule, uses_c_points
from tolman.spec import DEFAULT_C_FRACTIONS, TransitionBudget
from tolman.validation import positive_int

__all__ = ["resolve_c_points", "schedule_for_env"]


def _budget(env_id: str, wrapped: bool) -> TransitionBudget | None:
    """The budget of ``env_id`` (None: the default fractions); :raises ValueError: no spec and not ``wrapped``."""
    from tolman.registry import env_ids

    spec = get_spec(env_id)
    if spec is not None:
        return spec.budget
    if wrapped:
        from tolman.testbeds import paper_budget

        return paper_budget(env_id)
    raise ValueError(
        f"no transition points for env {env_id!r}: it is not registered with tolman.register; known envs: "
        f"{', '.join(env_ids())} (for other envs pass c_points to parse_schedule directly, or train them with "
        "--potential)"
    )


def resolve_c_points(env_id: str, steps: int, *, wrapped: bool = False) -> tuple[int, int, int]:
    """C1/C2/C3 for a run of ``steps`` global env steps on ``env_id``.

    Each paper point ``c`` becomes ``round(c * steps / total)`` (exact rational arithmetic, Python's
    round-half-to-even), then is lifted to at least 1 and to one more than the previous point, so the
    three stay distinct and increasing even for tiny smoke-test budgets. At the paper's budget the
    points are returned unchanged.

    :param wrapped: the env runs under :class:`tolman.wrappers.RewardSchedule`: an id without a spec takes its
        testbed budget or the default fractions instead of being an error.
    :raises ValueError: ``env_id`` has no tolman spec and is not ``wrapped`` (the message lists the known ids), or
        ``steps <= 0``.
    """
    budget = _budget(env_id, wrapped)
    positive_int("steps", steps)
    if budget is None:
        fractions = [Fraction(f).limit_denominator(1000) for f in DEFAULT_C_FRACTIONS]
    else:
        fractions = [Fraction(c, budget.total_steps) for c in budget.c_points]
    points: list[int] = []
    for fraction in fractions:
        scaled = round(fraction * steps)
        floor = points[-1] + 1 if points else 1
        points.append(max(scaled, floor))
    return points[0], points[1], points[2]


def schedule_for_env(spec: str, env_id: str, total_steps: int, *, wrapped: bool = False) -> Schedule:
    """Parse ``spec`` for a ``total_steps`` run on ``env_id``, with the env's C points scaled to it.

    C points are only looked up when ``spec`` names one (``s2d-cK``/``d2s-cK``), so explicit specs
    such as ``s2d@250k`` or ``dense`` also work for envs outside the registry (e.g. test fakes). On an env whose
    budget has three ``stages``, ``s2d-cK`` is three-stage (module docstring); its name stays ``s2d-cK``.
    ``wrapped``: see :func:`resolve_c_points`.
    """
    if not uses_c_points(spec):
        return parse_schedule(spec, total_steps=total_steps)
    c_points = resolve_c_points(env_id, total_steps, wrapped=wrapped)
    budget = _budget(env_id, wrapped)
    match = re.match(r"^s2d-c([123])$", spec.strip().lower())
    if budget is None or len(budget.stages) == 2 or match is None:
        return parse_schedule(spec, total_steps=total_steps, c_points=c_points)
    first, second, third = budget.stages
    start = c_points[int(match.group(1)) - 1]
    staged = parse_schedule(f"{first}>{second}@{start}>{third}@{start + c_points[0]}", total_steps=total_steps)
    return dataclasses.replace(staged, name=spec.strip())
