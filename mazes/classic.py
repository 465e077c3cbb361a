"""What the classic cognitive-map tests share: one goal cell in 1-m alleys, and the choice a test measures.

:class:`ClassicMazeEnv` is the engine part of ``Tolman/Detour-v0``, ``Tolman/LatentMaze-v0`` and
``Tolman/Shortcut-v0`` (one goal, a start between spawn cells facing north, a cake at the goal, success on
entering the goal cell).
:class:`ChoiceTask` is the behavioural measure of a test as data: which cells make up each option, the choice
point, what must happen before a choice counts, and what a cognitive map and a response habit each predict. The
``tolman probe choice`` probe labels played trajectories with it; tests label scripted ones.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tolman.geometry import box_mesh
from tolman.layout import WALL, Layout
from tolman.maze_env import Episode, Placement, TolmanEnv
from tolman.mazes.cross_maze import maze_tiles
from tolman.potentials import RadialPotential
from tolman.tiles import TileSpec

__all__ = ["ChoiceTask", "ClassicMazeEnv", "compass_bearing"]

Cell = tuple[int, int]


def compass_bearing(dx: float, dy: float) -> float:
    """Bearing of the world vector (dx, dy) in degrees clockwise from north, in (-180, 180]."""
    b = math.degrees(math.atan2(dx, dy))
    return 180.0 if b == -180.0 else b


@dataclass(frozen=True)
class ChoiceTask:
    """A test's choice, as cells of the layout.

    A *choice* is the agent stepping from a cell of ``hub`` into a cell of an option (cells of neither kind in
    between, e.g. the curtain cell, do not matter); coming back into the hub from an option is no choice. Where
    ``after`` is non-empty only choices made after the agent first stood on one of its cells count (the detour:
    the first route chosen after meeting the block).

    :ivar name: the condition, e.g. ``block=B`` (a CSV column).
    :ivar options: option label -> its cells (a route's first cell, every cell of an arm).
    :ivar hub: the choice point's cells.
    :ivar after: cells that arm the measure (the block's contact cells); empty: from the start.
    :ivar map_choice: the option a cognitive map predicts (None: no prediction).
    :ivar response_choice: the option response learning (the trained habit) predicts.
    :ivar bearings: option label -> compass bearing in degrees (the shortcut's arms), else empty.
    """

    name: str
    options: Mapping[str, frozenset[Cell]]
    hub: frozenset[Cell]
    after: frozenset[Cell] = frozenset()
    map_choice: str | None = None
    response_choice: str | None = None
    bearings: Mapping[str, float] = field(default_factory=dict)

    @property
    def labels(self) -> list[str]:
        return list(self.options)

    @property
    def chance(self) -> float:
        """The share of any one option under a uniform choice."""
        return 1.0 / len(self.options)

    def option_of(self, cell: Cell) -> str | None:
        for label, cells in self.options.items():
            if cell in cells:
                return label
        return None

    def first_choice(self, cells: Iterable[Cell]) -> tuple[str | None, str | None, bool]:
        """``(choice, first option entered, armed)`` of a path of cells: the first option entered from the hub
        once armed (None: none), the first option entered from the hub at all, and whether ``after`` was met
        (always True when ``after`` is empty)."""
        armed = not self.after
        first: str | None = None
        last = None  # "hub", an option label, or None before either
        for cell in cells:
            cell = (int(cell[0]), int(cell[1]))
            option = None if cell in self.hub else self.option_of(cell)
            if cell in self.hub:
                last = "hub"
            elif option is not None:
                if last == "hub":
                    first = option if first is None else first
                    if armed:  # met the block on an earlier cell: the entry into the block's own path is no choice
                        return option, first, True
                last = option
            armed = armed or cell in self.after
        return None, first, armed

    def label_positions(self, layout: Layout, positions: Sequence[Any]) -> tuple[str | None, str | None, bool]:
        """:meth:`first_choice` of world positions ``(T, 2)`` (metres) in ``layout``."""
        cells = [layout.world_to_cell(float(x), float(y)) for x, y in np.asarray(positions).reshape(-1, 2)]
        return self.first_choice(cells)


class ClassicMazeEnv(TolmanEnv):
    """Base of the classic tests (not registered itself; see its subclasses for the documentation)."""

    def __init__(
        self,
        *,
        layout: Layout,
        obs_width: int,
        obs_height: int,
        obs_mode: str,
        render_mode: str | None,
        renderer: str,
        reward: str,
        shaping_gamma: float,
        texture_seed: int,
        dense_radius: float,
        potential_scale: float,
        goal_reward: float,
        living_penalty: float,
        step_length: float,
        turn_degrees: float,
        spawn_jitter: float,
        occlusion_culling: bool,
    ) -> None:
        if not 0 <= spawn_jitter < 0.3:
            raise ValueError(f"spawn_jitter must be in [0, 0.3) in 1-m alleys, got {spawn_jitter!r}")
        if layout.goal_indices() != [0]:
            raise ValueError(f"layout {layout.name!r} must have goal 0 and no other")
        self.success_reward = float(goal_reward)
        self.spawn_jitter = float(spawn_jitter)
        self._tiles = maze_tiles(texture_seed, ("bricks", "noise", "wood", "tiles"), ("tiles", "checker", "wood"))
        super().__init__(
            layout=layout, obs_width=obs_width, obs_height=obs_height, obs_mode=obs_mode, render_mode=render_mode,
            renderer=renderer, reward=reward, shaping_gamma=shaping_gamma,
            potential=RadialPotential(radius=dense_radius, scale=potential_scale, norm=1),
            living_penalty=living_penalty, step_length=step_length, turn_degrees=turn_degrees, agent_radius=0.2,
            eye_height=1.0, wall_height=2.0, fov_degrees=70.0, max_depth=12.0, occlusion_culling=occlusion_culling,
        )
        self.goal_cells = frozenset(self.layout.cells("0"))
        self.goal_point = self.layout.goal_center(0)
        spawn = np.array([self.layout.cell_center(r, c) for r, c in self.layout.cells("S")])
        self.spawn_point = (float(spawn[:, 0].mean()), float(spawn[:, 1].mean()))  # between the spawn cells

    # ------------------------------------------------------------------------------------------- layout help
    def label_cells(self, chars: str, layout: Layout | None = None) -> frozenset[Cell]:
        """Cells of ``chars`` in ``layout`` (default: the env's own)."""
        return frozenset((layout or self.layout).cells(chars))

    @staticmethod
    def contact_cells(layout: Layout, blocked: Iterable[Cell]) -> frozenset[Cell]:
        """Open cells of ``layout`` next to (4-neighbours of) ``blocked``: where the agent meets a block."""
        out = set()
        for r, c in blocked:
            for rr, cc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
                if layout.rows[rr][cc] != WALL and (rr, cc) not in blocked:
                    out.add((rr, cc))
        return frozenset(out)

    def choice_task(self) -> ChoiceTask | None:
        """This env's choice measure (None: it has none, e.g. the latent maze, whose measure is errors)."""
        return None

    # ------------------------------------------------------------------------------------------- engine API
    def _tile_variants(self) -> list[dict[str, TileSpec]]:
        return [{**self._tiles, "spawn": ("tint", "tiles", 5, (90, 130, 230)),
                 "curtain": ("decor", "curtain"), "cake": ("decor", "cake")}]

    def _floor_tile(self, ch: str) -> str:
        return "spawn" if ch == "S" else "floor"

    def _build_bodies(self) -> None:
        self.cake = self.world.add_mesh(box_mesh(0.5, 0.5, 0.35, self.atlases[0].uv_rect("cake")), self.textures[0])

    def _sample_episode(self) -> Episode:
        jx, jy = self.np_random.uniform(-self.spawn_jitter, self.spawn_jitter, size=2)
        gx, gy = self.goal_point
        return Episode(x=self.spawn_point[0] + float(jx), y=self.spawn_point[1] + float(jy), yaw=math.pi / 2,
                       goal_index=0, goal_xy=self.goal_point, placements=[Placement(self.cake, gx, gy)])

    def _task(self, x: float, y: float) -> tuple[float, bool, bool]:
        reached = self.layout.world_to_cell(x, y) in self.goal_cells
        return (self.success_reward if reached else 0.0) - self.living_penalty, reached, reached

    def _goal_radius(self) -> tuple[float, int] | None:
        return (0.5 * self.layout.cell_size, 1)
