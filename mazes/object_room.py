"""What the touch-the-target rooms share (the two-object rooms and FourObjects): the task's rewards, the wall
variants and the top-down markers. A subclass places its objects and names the target in ``_sample_episode``."""

from __future__ import annotations

from typing import Any, ClassVar

from tolman.maze_env import TolmanEnv
from tolman.tiles import TileSpec
from tolman.validation import positive_int

__all__ = ["ObjectRoomEnv"]


class ObjectRoomEnv(TolmanEnv):
    """A room where touching the target object (``Episode.goal_index``) pays ``target_reward`` and touching any
    other object pays ``wrong_reward``, both terminating, with ``timeout_penalty`` more on step ``timeout_steps``.

    A subclass's ``_sample_episode`` stores every object's position in ``extra["objects"]`` (in ``goal_index``
    order) and its colour name, a key of :attr:`COLORS`, in ``extra["colors"]``; it passes ``walls`` (one tile per
    wall texture variant) and ``floor`` to :meth:`_init_room` before ``TolmanEnv.__init__``.
    """

    #: Colour name -> RGBA of the objects.
    COLORS: ClassVar[dict[str, tuple[float, float, float, float]]] = {}
    #: Objects are discs of this radius for touching (metres).
    OBJECT_RADIUS: ClassVar[float] = 0.25

    def _init_room(self, *, target_reward: float, wrong_reward: float, timeout_penalty: float, timeout_steps: Any,
                   walls: list[TileSpec], floor: TileSpec) -> None:
        """The task's settings, validated (``timeout_steps`` must be a positive int)."""
        self.target_reward, self.wrong_reward = float(target_reward), float(wrong_reward)
        self.success_reward = self.target_reward
        self.timeout_penalty = float(timeout_penalty)
        self.timeout_steps = positive_int("timeout_steps", timeout_steps)
        self._walls, self._floor = walls, floor

    @property
    def _center(self) -> tuple[float, float]:
        """The room's middle (the layout's extent halved)."""
        w, h = self.layout.extent
        return (w / 2, h / 2)

    def _tile_variants(self) -> list[dict[str, TileSpec]]:
        return [{"wall": wall, "floor": self._floor, "white": ("decor", "white"),
                 "skull_face": ("decor", "skull_face")} for wall in self._walls]

    def _touched(self, x: float, y: float) -> int:
        """The index (``goal_index`` order) of the object an agent at ``(x, y)`` touches, -1 for none."""
        ep = self._episode
        assert ep is not None
        reach = self.motion.radius + self.OBJECT_RADIUS
        for kind, (ox, oy) in enumerate(ep.extra["objects"]):
            if (x - ox) ** 2 + (y - oy) ** 2 < reach * reach:
                return kind
        return -1

    def _task(self, x: float, y: float) -> tuple[float, bool, bool]:
        kind = self._touched(x, y)
        if kind < 0:
            return -self.living_penalty, False, False
        hit = kind == self._episode.goal_index  # type: ignore[union-attr]  (_touched asserted the episode)
        return (self.success_reward if hit else self.wrong_reward) - self.living_penalty, True, hit

    def _extra_info(self) -> dict[str, Any]:
        # Which object ended the episode: what the goal-use probe scores (tolman probe goal-use).
        return {"touched": self._touched(self._x, self._y)}

    def _timeout_penalty(self) -> float:
        return self.timeout_penalty

    def _goal_radius(self) -> tuple[float, int] | None:
        return self.motion.radius + self.OBJECT_RADIUS, 2

    def _markers(self) -> list[tuple[float, float, tuple[int, int, int]]]:
        if self._episode is None:
            return []
        rgb = {k: tuple(int(255 * c) for c in v[:3]) for k, v in self.COLORS.items()}
        return [(x, y, rgb[c]) for (x, y), c in zip(self._episode.extra["objects"], self._episode.extra["colors"],
                                                      strict=True)]
