"""Potential functions and exactly potential-based shaping (Ng, Harada & Russell 1999).

``shaping = γ·Φ(s') − Φ(s)`` with ``Φ(s') := 0`` when the episode *terminates*. On truncation ``Φ(s')``
keeps its value, because the state is not absorbing: zeroing it there would pay the agent for timing out
(Grześ 2017). With these two rules the discounted shaping of any terminated episode telescopes to
``−Φ(s₀)``, so the set of optimal policies is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

#: The reward modes every env's ``reward=`` kwarg and ``set_reward`` accept, and so the modes a schedule stage
#: may name (:data:`tolman.schedules.STAGE_MODES` is this tuple): the one place to grow when a mode is added.
#: ``none`` is reward-free exploration (Blodgett's latent-learning groups): the learner gets 0 every step (no
#: task reward, no shaping), while ``info["sparse_reward"]`` and ``info["is_success"]`` still report what the
#: sparse task would pay, so logged returns and success compare across schedules.
REWARD_MODES: tuple[str, ...] = ("sparse", "dense", "none")

#: The mode in which the learner is paid nothing (:data:`REWARD_MODES`).
REWARD_FREE = "none"

#: Modes only some envs accept: the middle stage of a three-stage curriculum. ``goal`` is the FourObjects rooms'
#: Stage-2 (the goal's potential alone; their ``dense`` is Stage-3, the goal's and the wrong objects'). A schedule
#: stage may name them (:data:`tolman.schedules.STAGE_MODES`); an env takes one only where it passes it to
#: :func:`check_reward_mode` as ``extra``, so every other env rejects it at construction or ``set_reward``.
CURRICULUM_MODES: tuple[str, ...] = ("goal",)

#: The modes in which the learner is paid the shaping term on top of the task reward.
SHAPED_MODES: tuple[str, ...] = ("dense", "goal")


def check_reward_mode(mode: str, extra: tuple[str, ...] = ()) -> str:
    """:raises ValueError: ``mode`` is not one of :data:`REWARD_MODES` or ``extra`` (the message names ``reward``)."""
    if mode not in REWARD_MODES + extra:
        raise ValueError(f"reward must be one of {REWARD_MODES + extra}, got {mode!r}")
    return mode


@dataclass(frozen=True)
class RadialPotential:
    """Φ = scale·(R − min(d, R)): the paper's "dense only within radius R", made potential-based.

    ``norm`` is 1 (Manhattan, the mazes) or 2 (Euclidean, the rooms); distances are in cells of
    ``unit`` metres, so ``radius`` reads like the paper's "radius 5".
    """

    radius: float
    scale: float
    norm: int = 1
    unit: float = 1.0

    def distance(self, dx: float, dy: float) -> float:
        if self.norm == 1:
            return (abs(dx) + abs(dy)) / self.unit
        return (dx * dx + dy * dy) ** 0.5 / self.unit

    def __call__(self, dx: float, dy: float) -> float:
        return self.scale * (self.radius - min(self.distance(dx, dy), self.radius))


@dataclass(frozen=True)
class RingPotential:
    """Step potential of nested rings, as in the paper's ViZDoom code (+2.5 within 150, +5 within 100).

    ``rings`` is ``((radius, value), ...)``; the innermost ring containing the agent wins. Made
    potential-based, entering a ring pays ``γ·value − previous`` and leaving it takes that back.
    """

    rings: tuple[tuple[float, float], ...]
    norm: int = 2
    unit: float = 1.0

    def __call__(self, dx: float, dy: float) -> float:
        d = (abs(dx) + abs(dy)) if self.norm == 1 else (dx * dx + dy * dy) ** 0.5
        d /= self.unit
        value = 0.0
        best = float("inf")
        for radius, v in self.rings:
            if d < radius < best:
                best, value = radius, v
        return value


def shaping(gamma: float, phi: float, phi_next: float, terminated: bool) -> float:
    """The PBRS term for one transition; ``phi_next`` is ignored (taken as 0) on termination."""
    return gamma * (0.0 if terminated else phi_next) - phi
