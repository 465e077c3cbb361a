"""The cluttered toddler playroom: reach a glazed block somewhere in the red goal zone."""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from tolman.geometry import MeshData, box_mesh, cylinder_mesh, sphere_mesh
from tolman.layout import FLOOR, GOAL_ZONE, SPAWN, load_layout
from tolman.maze_env import Episode, Placement, TolmanEnv
from tolman.potentials import RadialPotential
from tolman.textures import palette_color
from tolman.tiles import TileSpec

from .cross_maze import SPLITS, maze_tiles

SHAPES = ("cube", "cylinder", "sphere")


class PlayroomEnv(TolmanEnv):
    """A toddler's playroom: cross a cluttered room from the blue zone to a block in the red zone.

    ## Description
    A 14×8 m rectangular room (1 cell = 1 m) with a blue spawn zone along the west wall and a red goal zone
    along the east wall, after the paper's Minecraft playroom. The goal is a light-blue glazed block at half
    scale (0.5 m) placed at random in the goal zone each episode. Between the zones, 20–40 toy-like objects
    (cubes, cylinders and spheres of 0.3–0.7 m in varied colours) are placed procedurally per episode, one per
    floor cell; a BFS over the grid guarantees a free path from the spawn to the goal.

    ## Action Space
    ``Discrete(3)``: 0 = forward ``step_length`` m, 1 = turn left, 2 = turn right by ``turn_degrees``.
    Objects and walls block the agent (a disc of radius 0.2 m), which slides along them.

    ## Observation Space
    ``Box(0, 255, (obs_height, obs_width, C), uint8)``, egocentric from 1.0 m with a 70° vertical field of view;
    ``C = 3`` (``"rgb"``) or 4 (``"rgbd"``, depth ``v = round(255·min(d, 16 m)/16 m)``).

    ## Rewards
    Sparse: ``+1`` on arriving within Manhattan distance 2 cells of the goal block (terminates), ``-1e-4`` per
    step. Dense adds ``shaping_gamma·Φ(s') − Φ(s)`` with ``Φ = potential_scale·(5 − min(d₁, 5))`` and
    ``Φ(s') = 0`` on termination, as in the cross maze.

    ## Starting State
    A uniformly random point of the spawn zone (cell centre ± 0.3 m), facing east ± 45°. The goal cell is
    drawn from the goal-zone cells of the split: ``split="train"`` uses the cells with even ``row + col``,
    ``split="eval"`` the others, so evaluation sees goal positions never trained on.

    ## Episode End
    Termination at the goal; truncation after ``max_episode_steps = 20000`` (registry), the paper's limit: a
    uniformly random policy reaches the goal zone within 20,000 steps in 79 % of episodes, within 2,000 in 1 %
    and within 500 in none (``tolman bench horizon``; README). ``gym.make(..., max_episode_steps=N)`` gives a
    shorter limit.

    ## Arguments
    * ``split``: ``"train"`` or ``"eval"`` (the goal cells of each, above).
    * ``min_objects``/``max_objects``: clutter per episode (20/40).
    * ``obs_width``/``obs_height``: frame size (114×64, the paper's; at most 1024 each).
    * ``obs_mode``: ``"rgb"`` or ``"rgbd"``. ``render_mode``: None or ``"rgb_array"``. ``renderer``: ``"tiny"`` or
      ``"egl"``.
    * ``reward``: ``"sparse"`` or ``"dense"``. ``shaping_gamma``: γ of the shaping term (0.99; the trainer passes
      the learner's γ).
    * ``texture_seed``: level seed of the wall and floor textures and of the object catalogue.
    * ``goal_radius``: Manhattan radius of the reward area in cells (2). ``dense_radius``: radius of Φ in cells
      (5). ``potential_scale``: Φ per cell (0.02).
    * ``goal_reward``: sparse reward at the goal (1). ``living_penalty``: cost per step (1e-4).
    * ``step_length``: metres per forward step (0.25). ``turn_degrees``: per turn (90).
    * ``layout``: a packaged layout name or a path to a layout file (``"playroom"``); it needs spawn (``S``) and
      goal-zone (``G``) cells.

    ## Version History
    * v0: initial release.
    """

    def __init__(
        self,
        *,
        split: str = "train",
        min_objects: int = 20,
        max_objects: int = 40,
        obs_width: int = 114,
        obs_height: int = 64,
        obs_mode: str = "rgb",
        render_mode: str | None = None,
        renderer: str = "tiny",
        reward: str = "sparse",
        shaping_gamma: float = 0.99,
        texture_seed: int = 0,
        goal_radius: float = 2.0,
        dense_radius: float = 5.0,
        potential_scale: float = 0.02,
        goal_reward: float = 1.0,
        living_penalty: float = 1e-4,
        step_length: float = 0.25,
        turn_degrees: float = 90.0,
        layout: str = "playroom",
    ) -> None:
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        if not (isinstance(min_objects, int) and isinstance(max_objects, int) and 0 <= min_objects <= max_objects):
            raise ValueError(f"min_objects/max_objects must be ints with 0 <= min <= max, got "
                             f"{min_objects!r}, {max_objects!r}")
        self.split = split
        self.success_reward = float(goal_reward)
        self.min_objects, self.max_objects = min_objects, max_objects
        self.goal_radius = float(goal_radius)
        self._tiles = maze_tiles(texture_seed, ("bricks", "wood", "stripes", "noise"), ("wood", "tiles", "checker"))
        self._catalogue_rng = np.random.default_rng([int(texture_seed), 0xC1077E7])
        # Check the layout before the base class opens a Bullet client and builds max_objects bodies.
        lay = load_layout(layout)
        self.floor_cells = lay.cells(FLOOR)
        if len(self.floor_cells) < max_objects:
            raise ValueError(f"max_objects={max_objects} exceeds the {len(self.floor_cells)} floor cells")
        self.spawn_cells = lay.cells(SPAWN)
        goal_cells = lay.cells(GOAL_ZONE)
        parity = 0 if split == "train" else 1
        self.goal_cells = [(r, c) for r, c in goal_cells if (r + c) % 2 == parity]
        if not self.spawn_cells or not self.goal_cells:
            raise ValueError(f"layout {lay.name!r} needs spawn (S) and goal-zone (G) cells")
        self._open = ~lay.wall_mask()
        super().__init__(
            layout=lay, obs_width=obs_width, obs_height=obs_height, obs_mode=obs_mode, render_mode=render_mode,
            renderer=renderer, reward=reward, shaping_gamma=shaping_gamma,
            potential=RadialPotential(radius=dense_radius, scale=potential_scale, norm=1),
            living_penalty=living_penalty, step_length=step_length, turn_degrees=turn_degrees, agent_radius=0.2,
            eye_height=1.0, wall_height=2.0, fov_degrees=70.0, max_depth=16.0,
        )

    def _tile_variants(self) -> list[dict[str, TileSpec]]:
        return [{**self._tiles, "spawn": ("tint", "tiles", 11, (80, 120, 235)),
                 "goal_zone": ("tint", "tiles", 12, (235, 90, 80)), "white": ("decor", "white"),
                 "glazed": ("decor", "glazed")}]

    def _floor_tile(self, ch: str) -> str:
        return {SPAWN: "spawn", GOAL_ZONE: "goal_zone"}.get(ch, "floor")

    def _build_bodies(self) -> None:
        atlas, tex = self.atlases[0], self.textures[0]
        white = atlas.uv_rect("white")
        rng = self._catalogue_rng
        self.objects: list[tuple[int, float]] = []  # (body, collision radius)
        for i in range(self.max_objects):
            shape = SHAPES[i % len(SHAPES)]
            size = float(rng.uniform(0.3, 0.7))
            mesh: MeshData
            if shape == "cube":
                mesh, radius = box_mesh(size, size, size, white), size * 0.6
            elif shape == "cylinder":
                mesh, radius = cylinder_mesh(size / 2, float(rng.uniform(0.4, 1.0)), white), size / 2
            else:
                mesh, radius = sphere_mesh(size / 2, white), size / 2
            self.objects.append((self.world.add_mesh(mesh, tex), radius))
        self.goal_body = self.world.add_mesh(box_mesh(0.5, 0.5, 0.5, atlas.uv_rect("glazed")), tex)

    def _path_exists(self, blocked: set[tuple[int, int]], start: tuple[int, int], goal: tuple[int, int]) -> bool:
        h, w = self._open.shape
        seen = {start}
        queue = deque([start])
        while queue:
            r, c = queue.popleft()
            if (r, c) == goal:
                return True
            for nr, nc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
                if 0 <= nr < h and 0 <= nc < w and self._open[nr, nc] and (nr, nc) not in blocked \
                        and (nr, nc) not in seen:
                    seen.add((nr, nc))
                    queue.append((nr, nc))
        return False

    def _sample_episode(self) -> Episode:
        rng = self.np_random
        lay = self.layout
        spawn = self.spawn_cells[int(rng.integers(len(self.spawn_cells)))]
        goal = self.goal_cells[int(rng.integers(len(self.goal_cells)))]
        n = int(rng.integers(self.min_objects, self.max_objects + 1))
        order = rng.permutation(len(self.floor_cells))
        chosen = [self.floor_cells[i] for i in order[:n]]
        # Drop objects from the end until the BFS finds a path: the count stays as high as the layout allows.
        while chosen and not self._path_exists(set(chosen), spawn, goal):
            chosen.pop()
        bodies = rng.permutation(len(self.objects))[: len(chosen)]
        placements, discs = [], []
        for (r, c), k in zip(chosen, bodies, strict=True):
            body, radius = self.objects[int(k)]
            slack = max(0.0, 0.5 * lay.cell_size - radius)  # keep each object inside its cell
            cx, cy = lay.cell_center(r, c)
            x, y = cx + float(rng.uniform(-slack, slack)), cy + float(rng.uniform(-slack, slack))
            color = palette_color(rng, saturation=(0.5, 0.95), value=(0.55, 0.95)) / 255.0
            placements.append(Placement(body, x, y, 0.0, float(rng.uniform(0, 2 * math.pi)), (*map(float, color), 1.0)))
            discs.append((x, y, radius))
        gx, gy = lay.cell_center(*goal)
        gx, gy = gx + float(rng.uniform(-0.2, 0.2)), gy + float(rng.uniform(-0.2, 0.2))
        placements.append(Placement(self.goal_body, gx, gy, 0.0, 0.0))
        discs.append((gx, gy, 0.3))
        used = {self.objects[int(k)][0] for k in bodies}
        hidden = [b for b, _ in self.objects if b not in used]
        sx, sy = lay.cell_center(*spawn)
        return Episode(
            x=sx + float(rng.uniform(-0.3, 0.3)), y=sy + float(rng.uniform(-0.3, 0.3)),
            yaw=float(rng.uniform(-math.pi / 4, math.pi / 4)) % (2 * math.pi), goal_index=0, goal_xy=(gx, gy),
            placements=placements, hidden=hidden, obstacles=np.array(discs, dtype=float).reshape(-1, 3),
            extra={"n_objects": len(chosen), "goal_cell": goal},
        )

    def _task(self, x: float, y: float) -> tuple[float, bool, bool]:
        ep = self._episode
        assert ep is not None
        gx, gy = ep.goal_xy
        reached = abs(x - gx) + abs(y - gy) < self.goal_radius * self.layout.cell_size
        return (self.success_reward if reached else 0.0) - self.living_penalty, reached, reached

    def _goal_radius(self) -> tuple[float, int] | None:
        return self.goal_radius, 1

    def _info(self, sparse: float, shaped: float, success: bool) -> dict[str, Any]:
        info = super()._info(sparse, shaped, success)
        info["n_objects"] = self._episode.extra["n_objects"] if self._episode else 0
        return info
