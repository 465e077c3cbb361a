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
"""

from __future__ import annotations

from fractions import Fraction

from tolman.registry import get_spec
from tolman.schedules import Schedule, parse_schedule, uses_c_points
from tolman.spec import DEFAULT_C_FRACTIONS
from tolman.validation import positive_int

__all__ = ["resolve_c_points", "schedule_for_env"]


def resolve_c_points(env_id: str, steps: int) -> tuple[int, int, int]:
    """C1/C2/C3 for a run of ``steps`` global env steps on ``env_id``.

    Each paper point ``c`` becomes ``round(c * steps / total)`` (exact rational arithmetic, Python's
    round-half-to-even), then is lifted to at least 1 and to one more than the previous point, so the
    three stay distinct and increasing even for tiny smoke-test budgets. At the paper's budget the
    points are returned unchanged.

    :raises ValueError: ``env_id`` has no tolman spec (the message lists the known ids) or ``steps <= 0``.
    """
    from tolman.registry import env_ids

    spec = get_spec(env_id)
    if spec is None:
        raise ValueError(
            f"no transition points for env {env_id!r}: it is not registered with tolman.register; known envs: "
            f"{', '.join(env_ids())} (for other envs pass c_points to parse_schedule directly)"
        )
    positive_int("steps", steps)
    if spec.budget is None:
        fractions = [Fraction(f).limit_denominator(1000) for f in DEFAULT_C_FRACTIONS]
    else:
        fractions = [Fraction(c, spec.budget.total_steps) for c in spec.budget.c_points]
    points: list[int] = []
    for fraction in fractions:
        scaled = round(fraction * steps)
        floor = points[-1] + 1 if points else 1
        points.append(max(scaled, floor))
    return points[0], points[1], points[2]


def schedule_for_env(spec: str, env_id: str, total_steps: int) -> Schedule:
    """Parse ``spec`` for a ``total_steps`` run on ``env_id``, with the env's C points scaled to it.

    C points are only looked up when ``spec`` names one (``s2d-cK``/``d2s-cK``), so explicit specs
    such as ``s2d@250k`` or ``dense`` also work for envs outside the registry (e.g. test fakes).
    """
    c_points = resolve_c_points(env_id, total_steps) if uses_c_points(spec) else None
    return parse_schedule(spec, total_steps=total_steps, c_points=c_points)
