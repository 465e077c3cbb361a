"""Tolman's cross maze with a held-out goal (the paper's Minecraft experiment)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tolman.geometry import box_mesh
from tolman.layout import load_layout
from tolman.maze_env import Episode, Placement, TolmanEnv
from tolman.potentials import RadialPotential
from tolman.tiles import TileSpec
from tolman.validation import positive_int

SPLITS = ("train", "eval")

#: The reset option that starts the eval split's goal cycle at a given goal (the class docstring, Starting State).
EVAL_GOAL_OFFSET = "eval_goal_offset"


def maze_tiles(texture_seed: int, wall_families: tuple[str, ...], floor_families: tuple[str, ...]) -> dict:
    """Wall and floor tiles drawn from ``texture_seed`` alone, so the level seed is the only input."""
    positive_int("texture_seed", texture_seed, allow_zero=True)
    rng = np.random.default_rng([int(texture_seed), 0x7A11])
    wall = str(rng.choice(wall_families))
    floor = str(rng.choice(floor_families))
    return {
        "wall": ("family", wall, int(rng.integers(2**31))),
        "floor": ("family", floor, int(rng.integers(2**31))),
    }


class CrossMazeEnv(TolmanEnv):
    """Tolman's plus-shaped maze: find the rewarded arm among three, behind a curtain.

    ## Description
    Egocentric 3D navigation in a plus-shaped maze whose corridors are 2 cells (1 cell = 1 m) wide with arms
    of 6 cells, after the cross maze of "From Sparse to Dense: Toddler-inspired Reward Transition". The agent
    starts at the south end of the stem. Three goal arms are labelled clockwise from the agent's left: goal 0
    west, goal 1 north, goal 2 east. The active goal is marked by two cake blocks at its arm's end. Red
    curtains of visual-only panels (no collision) at the four entrances of the central junction hide the
    arms, so the agent must explore and remember. One goal (``held_out_goal``) is never used for training.

    ## Action Space
    ``Discrete(3)``: 0 = forward ``step_length`` m, 1 = turn left, 2 = turn right by ``turn_degrees``.
    A forward move into a wall slides along it or stays put.

    ## Observation Space
    ``Box(0, 255, (obs_height, obs_width, C), uint8)``: an egocentric frame from eye height 1.0 m with a 70°
    vertical field of view. ``C = 3`` for ``obs_mode="rgb"``; ``obs_mode="rgbd"`` adds a depth channel with
    ``v = round(255·min(d, 12 m)/12 m)``, ``d`` the metric depth along the view axis.

    ## Rewards
    Sparse: ``+1`` on arriving within Manhattan distance ``goal_radii[goal]`` cells of the goal point (the
    centre of its two end cells; goal 2's area is smaller, the paper's harder goal), and ``-1e-4`` every step
    (living penalty). Dense (``reward="dense"``) adds exactly potential-based shaping
    ``shaping_gamma·Φ(s') − Φ(s)`` with ``Φ = potential_scale·(5 − min(d₁, 5))``, ``d₁`` the Manhattan
    distance to the goal in cells and ``Φ(s') = 0`` on termination. ``info["sparse_reward"]`` is always
    the unshaped task reward.

    ## Starting State
    The centre of the two spawn cells at the stem's south end, jittered by up to ``spawn_jitter`` m in x and y,
    facing north. Training episodes pick the goal uniformly among the two goals other than
    ``held_out_goal``; ``split="eval"`` cycles through goals 0, 1, 2 (restarting at 0 on a seeded reset).
    The reset option ``options={"eval_goal_offset": k}`` (``k`` = 0, 1 or 2; ``split="eval"`` only, else a
    ``ValueError``) restarts the cycle at goal ``k``, seeded or not: that episode's goal is ``k``, the next ones'
    ``k + 1``, ``k + 2``, ... (mod 3). The held-out evaluation starts lane ``i`` at goal ``i mod 3``, so episodes
    run side by side cover the goals equally.

    ## Episode End
    Termination on reaching the goal area. Truncation after ``max_episode_steps = 20000`` steps (registry), the
    paper's limit ("Maximum # of Steps" in its appendix, and its code), so that an agent under sparse reward
    finds the goal by free exploration: a uniformly random policy succeeds within 20,000 steps in 84 %, 84 % and
    70 % of episodes to goals 0, 1 and 2, and in none within 500, while a shortest path takes 45, 46 and 49
    steps (``tolman bench horizon``; README). ``gym.make(..., max_episode_steps=N)`` gives a shorter limit.

    ## Arguments
    * ``held_out_goal``: 0, 1 or 2 (2), never a training goal. ``split``: ``"train"`` or ``"eval"``.
    * ``obs_width``/``obs_height``: frame size (114×64, the paper's; at most 1024 each).
    * ``obs_mode``: ``"rgb"`` or ``"rgbd"``. ``render_mode``: None or ``"rgb_array"``. ``renderer``: ``"tiny"`` or
      ``"egl"``.
    * ``reward``: ``"sparse"`` or ``"dense"``. ``shaping_gamma``: γ of the shaping term (0.99; the trainer passes
      the learner's γ).
    * ``texture_seed``: level seed of the wall and floor textures, separate from episode seeds.
    * ``goal_radii``: Manhattan reward radius per goal in cells ((2, 2, 1)). ``dense_radius``: radius of Φ in
      cells (5). ``potential_scale``: Φ per cell (0.02).
    * ``goal_reward``: sparse reward at the goal (1). ``living_penalty``: cost per step (1e-4).
    * ``step_length``: metres per forward step (0.25). ``turn_degrees``: per turn (90). ``spawn_jitter``: metres
      (0.25).
    * ``layout``: a packaged layout name or a path to a layout file (``"cross"``); it must define goals 0, 1, 2.
    * ``occlusion_culling``: draw only the curtain-bounded regions the eye can see (True; pixel-identical to
      drawing everything, and faster).

    ## Version History
    * v0: initial release. The reset option ``eval_goal_offset`` came later; an episode without it is unchanged.
    """

    def __init__(
        self,
        *,
        held_out_goal: int = 2,
        split: str = "train",
        obs_width: int = 114,
        obs_height: int = 64,
        obs_mode: str = "rgb",
        render_mode: str | None = None,
        renderer: str = "tiny",
        reward: str = "sparse",
        shaping_gamma: float = 0.99,
        texture_seed: int = 0,
        goal_radii: tuple[float, float, float] = (2.0, 2.0, 1.0),
        dense_radius: float = 5.0,
        potential_scale: float = 0.02,
        goal_reward: float = 1.0,
        living_penalty: float = 1e-4,
        step_length: float = 0.25,
        turn_degrees: float = 90.0,
        spawn_jitter: float = 0.25,
        layout: str = "cross",
        occlusion_culling: bool = True,
    ) -> None:
        if (isinstance(held_out_goal, bool) or not isinstance(held_out_goal, int | np.integer)
                or held_out_goal not in (0, 1, 2)):
            raise ValueError(f"held_out_goal must be 0, 1 or 2, got {held_out_goal!r}")
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        if len(goal_radii) != 3 or not all(r > 0 for r in goal_radii):
            raise ValueError(f"goal_radii must be three positive radii, got {goal_radii!r}")
        if not 0 <= spawn_jitter < 0.5:
            raise ValueError(f"spawn_jitter must be in [0, 0.5), got {spawn_jitter!r}")
        self.held_out_goal = int(held_out_goal)
        self.success_reward = float(goal_reward)
        self.split = split
        self.goal_radii = tuple(float(r) for r in goal_radii)
        self.spawn_jitter = float(spawn_jitter)
        self._tiles = maze_tiles(texture_seed, ("bricks", "noise", "wood", "tiles"), ("tiles", "checker", "wood"))
        self._eval_counter = 0
        lay = load_layout(layout)  # checked before the base class opens a Bullet client
        if lay.goal_indices() != [0, 1, 2]:
            raise ValueError(f"layout {lay.name!r} must define goals 0, 1 and 2")
        super().__init__(
            layout=lay, obs_width=obs_width, obs_height=obs_height, obs_mode=obs_mode, render_mode=render_mode,
            renderer=renderer, reward=reward, shaping_gamma=shaping_gamma,
            potential=RadialPotential(radius=dense_radius, scale=potential_scale, norm=1),
            living_penalty=living_penalty, step_length=step_length, turn_degrees=turn_degrees, agent_radius=0.2,
            eye_height=1.0, wall_height=2.0, fov_degrees=70.0, max_depth=12.0, occlusion_culling=occlusion_culling,
        )
        self.goal_points = [self.layout.goal_center(g) for g in range(3)]
        self.goal_cells = [[self.layout.cell_center(r, c) for r, c in self.layout.cells(str(g))] for g in range(3)]
        spawn = np.array([self.layout.cell_center(r, c) for r, c in self.layout.cells("S")])
        self.spawn_point = (float(spawn[:, 0].mean()), float(spawn[:, 1].mean()))

    @property
    def train_goals(self) -> tuple[int, ...]:
        return tuple(g for g in range(3) if g != self.held_out_goal)

    def _tile_variants(self) -> list[dict[str, TileSpec]]:
        return [{**self._tiles, "spawn": ("tint", "tiles", 5, (90, 130, 230)),
                 "curtain": ("decor", "curtain"), "cake": ("decor", "cake")}]

    def _floor_tile(self, ch: str) -> str:
        return "spawn" if ch == "S" else "floor"

    def _build_bodies(self) -> None:
        uv = self.atlases[0].uv_rect("cake")
        cake = box_mesh(0.5, 0.5, 0.35, uv)
        self.cakes = [self.world.add_mesh(cake, self.textures[0]) for _ in range(2)]

    def _sample_episode(self) -> Episode:
        rng = self.np_random
        if self.split == "eval":
            goal = self._eval_counter % 3
            self._eval_counter += 1
        else:
            goal = int(self.train_goals[int(rng.integers(len(self.train_goals)))])
        jx, jy = rng.uniform(-self.spawn_jitter, self.spawn_jitter, size=2)
        placements = [Placement(body, x, y, 0.0, 0.0) for body, (x, y) in
                      zip(self.cakes, self.goal_cells[goal], strict=True)]
        return Episode(x=self.spawn_point[0] + float(jx), y=self.spawn_point[1] + float(jy), yaw=math.pi / 2,
                       goal_index=goal, goal_xy=self.goal_points[goal], placements=placements)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        offset = self._goal_offset(options)  # checked before the episode changes
        if seed is not None:
            self._eval_counter = 0
        if offset is not None:
            self._eval_counter = offset
        return super().reset(seed=seed, options=options)

    def _goal_offset(self, options: dict[str, Any] | None) -> int | None:
        """The ``eval_goal_offset`` reset option, checked; None when not given."""
        if not options or EVAL_GOAL_OFFSET not in options:
            return None
        value = options[EVAL_GOAL_OFFSET]
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value not in (0, 1, 2):
            raise ValueError(f"reset option {EVAL_GOAL_OFFSET} must be 0, 1 or 2, got {value!r}")
        if self.split != "eval":
            raise ValueError(f"reset option {EVAL_GOAL_OFFSET} applies to split='eval' only (training goals are "
                             f"drawn at random), got split={self.split!r}")
        return int(value)

    def _task(self, x: float, y: float) -> tuple[float, bool, bool]:
        ep = self._episode
        assert ep is not None
        gx, gy = ep.goal_xy
        reached = abs(x - gx) + abs(y - gy) < self.goal_radii[ep.goal_index] * self.layout.cell_size
        return (self.success_reward if reached else 0.0) - self.living_penalty, reached, reached

    def _goal_radius(self) -> tuple[float, int] | None:
        return (self.goal_radii[self._episode.goal_index], 1) if self._episode else None

    def _extra_state(self) -> dict[str, Any]:
        return {"eval_counter": self._eval_counter}

    def _restore_extra_state(self, state: dict[str, Any]) -> None:
        self._eval_counter = state["eval_counter"]
