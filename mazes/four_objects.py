"""ViZDoom-FourObjects rooms (the paper's appendix C): four objects, the target named in the observation, three
levels, and a three-stage reward (Stage-1 sparse, Stage-2 the goal's bonus, Stage-3 also the wrong objects')."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from tolman.geometry import card_mesh, cylinder_mesh, skull_mesh, sphere_mesh
from tolman.layout import SPAWN
from tolman.maze_env import Episode, Placement
from tolman.potentials import CURRICULUM_MODES, RingPotential, check_reward_mode

from .cross_maze import maze_tiles
from .object_room import ObjectRoomEnv
from .two_object_room import DOOM_STEP_METRES, DOOM_TURN_DEGREES, WALL_SETS

#: The four object kinds, in ``goal`` order (the observation's ``goal`` is an index into this).
OBJECTS: tuple[str, ...] = ("card", "skull", "column", "orb")
#: Each object appears in one of two colours per episode, so colour alone never tells the target.
STYLES: dict[str, tuple[float, float, float, float]] = {"red": (0.9, 0.15, 0.12, 1.0), "blue": (0.15, 0.3, 0.95, 1.0)}
#: Quadrant signs (x, y) around the room's centre: NE, NW, SW, SE.
QUADRANTS: tuple[tuple[int, int], ...] = ((1, 1), (-1, 1), (-1, -1), (1, -1))
#: The paper's time limits: 25 steps for Levels 1 and 2, 37 for Level 3.
TIME_LIMITS: dict[int, int] = {1: 25, 2: 25, 3: 37}
#: Wall texture families, the two-object rooms' (textures drawn from their seen set's seeds).
WALL_FAMILIES = ("bricks", "noise", "wood", "tiles", "stripes")
LEVEL_LAYOUTS: dict[int, str] = {1: "fourobjects", 2: "fourobjects", 3: "fourobjects3"}


@dataclass(frozen=True)
class ObjectsPotential:
    """Φ of one episode, as a function of the agent's offset from the goal (the TolmanEnv ``potential_fn`` shape):
    the goal's ring, plus ``wrong_value`` within ``radius`` of each wrong object (``wrong_offsets``: their
    positions minus the goal's; empty in Stage-2)."""

    goal: RingPotential
    wrong_offsets: tuple[tuple[float, float], ...] = ()
    wrong_value: float = -5.0
    radius: float = 2.0

    def __call__(self, dx: float, dy: float) -> float:
        value = self.goal(dx, dy)
        for ox, oy in self.wrong_offsets:
            if (dx - ox) ** 2 + (dy - oy) ** 2 < self.radius * self.radius:
                value += self.wrong_value
        return value


class FourObjectsEnv(ObjectRoomEnv):
    """Touch the target among four objects in a room, from the middle (the paper's ViZDoom-FourObjects, Levels 1-3).

    ## Description
    The 7×7 m room of the two-object rooms (700×700 units), with four objects: a card, a skull, a column and an orb,
    each red or blue per episode. The agent starts near the middle; one object stands in each quadrant, and which
    one is the target is drawn per episode and given in the observation. ``Tolman/FourObjects-Level1-v0``: fixed
    object locations (the card always north-east, the skull north-west, the column south-west, the orb
    south-east, 2.8 m from the middle), and the wall texture changes per episode (one of three). ``-Level2-v0``:
    random object locations (a random object in each quadrant, 1.2–2.2 m from the middle along each axis), one
    wall texture. ``-Level3-v0``: random object locations, changing wall textures, and extra walls
    (``layouts/fourobjects3.txt``: a 2 m stub from the middle of each wall, so the quadrants are bays).

    ## Action Space
    ``Discrete(3)``: 0 = forward, 1 = turn left, 2 = turn right; one ViZDoom action of 4 tics (0.333 m, 14.06°).

    ## Observation Space
    ``Dict{"image": Box(0, 255, (42, 42, 4), uint8), "goal": Discrete(4)}``: RGB-D from 0.41 m with a 90° field of
    view, depth ``v = round(255·min(d, 10 m)/10 m)``; ``goal`` indexes card, skull, column, orb.
    ``obs_mode="rgb"`` drops depth.

    ## Rewards
    ``+10`` for touching the target and ``-1`` for touching another object, both terminating; ``-0.01`` per step;
    ``-0.1`` more on step ``timeout_steps`` (the time limit). Three stages, each exactly potential-based
    (``Φ(s') = 0`` on termination): ``reward="sparse"`` is Stage-1 (the above); ``"goal"`` is Stage-2, shaping
    with ``Φ = 5`` within 2 m (200 units) of the target (the paper's "+5 within 200 units of the goal");
    ``"dense"`` is Stage-3, that plus ``−5`` within 2 m of each other object (the paper's "−5 within 200 units of
    a non-goal object"). ``info["potential"]`` reports Stage-3's Φ except in ``goal`` mode.

    ## Starting State
    Within 0.25 m of the room's middle (the ``S`` cells' centroid) along each axis, facing any direction
    (uniform). The target is uniform over the four objects.

    ## Episode End
    Termination on touching any object (agent and object discs overlap). Truncation after ``max_episode_steps``
    (registry): 25 steps for Levels 1 and 2, 37 for Level 3, the paper's.
    ``info["touched"]`` names the object the agent touches (its ``goal`` index), -1 for none: what
    ``tolman probe goal-use`` scores.

    ## Arguments
    * ``level``: 1, 2 or 3 (the registered ids set it).
    * ``obs_width``/``obs_height`` (42×42), ``obs_mode`` (``"rgbd"`` or ``"rgb"``), ``render_mode`` (None or
      ``"rgb_array"``), ``renderer`` (``"tiny"`` or ``"egl"``).
    * ``reward``: ``"sparse"``, ``"goal"``, ``"dense"`` or ``"none"``. ``shaping_gamma``: γ of the shaping (0.99).
    * ``texture_seed``: level seed of the floor texture.
    * ``target_reward`` (10), ``wrong_reward`` (−1), ``living_penalty`` (0.01), ``timeout_penalty`` (−0.1),
      ``goal_bonus`` (5), ``wrong_bonus`` (−5), ``bonus_radius`` (2.0 m).
    * ``timeout_steps``: the step that pays ``timeout_penalty`` (default: the level's time limit; keep it equal to
      ``max_episode_steps`` when overriding that in ``gym.make``).
    * ``step_length``, ``turn_degrees``: one ViZDoom action of 4 tics.
    * ``layout``: a packaged layout name or a path (default: the level's); its ``S`` cells' centroid is the middle.

    ## Version History
    * v0: initial release.
    """

    COLORS = STYLES

    def __init__(
        self,
        *,
        level: int = 1,
        obs_width: int = 42,
        obs_height: int = 42,
        obs_mode: str = "rgbd",
        render_mode: str | None = None,
        renderer: str = "tiny",
        reward: str = "sparse",
        shaping_gamma: float = 0.99,
        texture_seed: int = 0,
        target_reward: float = 10.0,
        wrong_reward: float = -1.0,
        living_penalty: float = 0.01,
        timeout_penalty: float = -0.1,
        timeout_steps: int | None = None,
        goal_bonus: float = 5.0,
        wrong_bonus: float = -5.0,
        bonus_radius: float = 2.0,
        step_length: float = DOOM_STEP_METRES,
        turn_degrees: float = DOOM_TURN_DEGREES,
        layout: str | None = None,
    ) -> None:
        if isinstance(level, bool) or level not in TIME_LIMITS:
            raise ValueError(f"level must be 1, 2 or 3, got {level!r}")
        if not bonus_radius > 0:
            raise ValueError(f"bonus_radius must be > 0, got {bonus_radius!r}")
        self.level = int(level)
        self.wrong_bonus, self.bonus_radius = float(wrong_bonus), float(bonus_radius)
        seeds = WALL_SETS["seen"] if self.level != 2 else WALL_SETS["seen"][:1]  # Level 2: one wall texture
        self._init_room(
            target_reward=target_reward, wrong_reward=wrong_reward, timeout_penalty=timeout_penalty,
            timeout_steps=TIME_LIMITS[self.level] if timeout_steps is None else timeout_steps,
            walls=[maze_tiles(seed, WALL_FAMILIES, ("noise",))["wall"] for seed in seeds],
            # A low-frequency floor: from the middle it fills half of every view, where a checker aliases at 42 px.
            floor=maze_tiles(texture_seed, ("noise",), ("noise",))["floor"],
        )
        super().__init__(
            layout=LEVEL_LAYOUTS[self.level] if layout is None else layout, obs_width=obs_width,
            obs_height=obs_height, obs_mode=obs_mode, render_mode=render_mode, renderer=renderer, reward=reward,
            shaping_gamma=shaping_gamma, potential=RingPotential(rings=((self.bonus_radius, float(goal_bonus)),)),
            living_penalty=living_penalty, step_length=step_length, turn_degrees=turn_degrees, agent_radius=0.2,
            eye_height=0.41, wall_height=1.28, fov_degrees=90.0, max_depth=10.0,
        )
        spawns = np.array([self.layout.cell_center(*cell) for cell in self.layout.cells(SPAWN)])
        if not len(spawns):
            raise ValueError(f"layout {self.layout.name!r} has no S cells (their centroid is the spawn point)")
        self._spawn = (float(spawns[:, 0].mean()), float(spawns[:, 1].mean()))

    # ----------------------------------------------------------- rewards: three stages
    @staticmethod
    def _check_reward(mode: str) -> None:
        check_reward_mode(mode, CURRICULUM_MODES)

    @property
    def potential_fn(self) -> Callable[[float, float], float]:
        """This episode's Φ (of the agent's offset from the target) in the running mode: Stage-2's in ``goal``,
        Stage-3's otherwise."""
        ep = getattr(self, "_episode", None)
        wrong = () if ep is None or self.reward_mode == "goal" else ep.extra["wrong_offsets"]
        return ObjectsPotential(self._goal_ring, wrong, self.wrong_bonus, self.bonus_radius)

    @potential_fn.setter
    def potential_fn(self, value: RingPotential) -> None:
        self._goal_ring = value

    # ----------------------------------------------------------- the room
    def _make_observation_space(self) -> spaces.Space:
        return spaces.Dict({"image": self.image_space, "goal": spaces.Discrete(len(OBJECTS))})

    def _wrap_obs(self, image: np.ndarray) -> Any:
        return {"image": image, "goal": np.int64(self._episode.goal_index if self._episode else 0)}

    def _build_bodies(self) -> None:
        atlas, tex = self.atlases[0], self.textures[0]
        white = atlas.uv_rect("white")
        self.bodies = [
            self.world.add_mesh(card_mesh(0.45, 0.6, 0.05, 0.3, white), tex),
            self.world.add_mesh(skull_mesh(0.55, atlas.uv_rect("skull_face"), white), tex),
            self.world.add_mesh(cylinder_mesh(0.2, 1.1, white), tex),
            self.world.add_mesh(sphere_mesh(0.3, white, z0=0.55), tex),
        ]

    def _sample_episode(self) -> Episode:
        rng = self.np_random
        sx, sy = self._spawn
        x, y = sx + float(rng.uniform(-0.25, 0.25)), sy + float(rng.uniform(-0.25, 0.25))
        # Any direction, uniformly: a quadrant, then an offset within it.
        quadrant = math.pi / 4 + math.pi / 2 * int(rng.integers(4))
        yaw = (quadrant + float(rng.uniform(-1, 1)) * math.radians(45)) % (2 * math.pi)
        cx, cy = self._center
        if self.level == 1:  # fixed: object i in quadrant i, 2 m from the middle along each axis
            kinds = list(range(len(OBJECTS)))
            offsets = np.full((len(QUADRANTS), 2), 2.0)
        else:
            kinds = [int(k) for k in rng.permutation(len(OBJECTS))]
            offsets = rng.uniform(1.2, 2.2, size=(len(QUADRANTS), 2))
        positions = [(cx + qx * float(ox), cy + qy * float(oy)) for (qx, qy), (ox, oy) in
                     zip(QUADRANTS, offsets, strict=True)]
        where = {kind: positions[q] for q, kind in enumerate(kinds)}  # object kind -> its position
        target = int(rng.integers(len(OBJECTS)))
        styles = [list(STYLES)[int(i)] for i in rng.integers(len(STYLES), size=len(OBJECTS))]
        gx, gy = where[target]
        placements = []
        for kind, body in enumerate(self.bodies):
            ox, oy = where[kind]
            face = math.atan2(cy - oy, cx - ox) + float(rng.uniform(-1, 1)) * math.radians(30)
            placements.append(Placement(body, ox, oy, 0.0, face, STYLES[styles[kind]]))
        return Episode(
            x=x, y=y, yaw=yaw, goal_index=target, goal_xy=(gx, gy), placements=placements,
            variant=int(rng.integers(len(self._walls))),
            extra={"objects": [where[k] for k in range(len(OBJECTS))], "colors": styles,
                   "wrong_offsets": tuple((where[k][0] - gx, where[k][1] - gy) for k in range(len(OBJECTS))
                                          if k != target)},
        )
