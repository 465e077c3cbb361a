"""ViZDoom-like two-object rooms with seen and unseen wall textures (the paper's ViZDoom task)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

from tolman.geometry import card_mesh, skull_mesh
from tolman.layout import SPAWN
from tolman.maze_env import Episode, Placement
from tolman.potentials import RingPotential
from tolman.textures import TEST_TEXTURE_SEEDS, TRAIN_TEXTURE_SEEDS

from .cross_maze import maze_tiles
from .object_room import ObjectRoomEnv

#: Wall texture seeds of each wall set: fixed, disjoint, drawn from the train and test texture pools.
WALL_SETS: dict[str, tuple[int, int, int]] = {
    "seen": (TRAIN_TEXTURE_SEEDS[0], TRAIN_TEXTURE_SEEDS[1], TRAIN_TEXTURE_SEEDS[2]),
    "unseen": (TEST_TEXTURE_SEEDS[0], TEST_TEXTURE_SEEDS[1], TEST_TEXTURE_SEEDS[2]),
}
COLORS: dict[str, tuple[float, float, float, float]] = {
    "red": (0.9, 0.15, 0.12, 1.0), "blue": (0.15, 0.3, 0.95, 1.0), "yellow": (0.95, 0.85, 0.15, 1.0),
}
# ViZDoom repeats each action for 4 tics. Doom turns 640/65536 of a turn per tic (3.52°) and walks at
# ~8.3 units/tic at steady speed, so one agent step is ~14° or ~33 units (1 m = 100 units here).
DOOM_TURN_DEGREES = 4 * 640 / 65536 * 360
DOOM_STEP_METRES = 4 * 8.33 / 100


class TwoObjectRoomEnv(ObjectRoomEnv):
    """Touch the target of two objects in a square room (the paper's ViZDoom Seen/Unseen task).

    ## Description
    A 7×7 m room (the paper's 700×700 units at 100 units per metre). The agent spawns in a random corner.
    Two objects stand at random positions: a card (a flat keycard-like panel) and a skull-like shape, each in
    red, blue or yellow, so colour alone never identifies the target. Which of the two is the target is drawn
    per episode and given in the observation. Each episode the walls take one of the wall set's three
    procedural textures: ``Tolman/RoomSeen-v0`` uses three textures from the training pool and
    ``Tolman/RoomUnseen-v0`` three others from the held-out pool, never shown in Seen.

    ## Action Space
    ``Discrete(3)``: 0 = forward, 1 = turn left, 2 = turn right. One step matches ViZDoom's action repeat of
    4 tics: ``turn_degrees`` = 14.06° and ``step_length`` = 0.333 m.

    ## Observation Space
    ``Dict{"image": Box(0, 255, (42, 42, 4), uint8), "goal": Discrete(2)}``. The image is RGB-D from eye
    height 0.41 m (Doom's view height) with a 90° field of view; depth ``v = round(255·min(d, 10 m)/10 m)``.
    ``goal`` is 0 when the card is the target and 1 when the skull is. ``obs_mode="rgb"`` drops depth.

    ## Rewards
    ``+10`` for touching the target and ``-1`` for touching the other object, both terminating; ``-0.01`` per
    step; ``-0.1`` more on step ``timeout_steps`` (50, the registered ``max_episode_steps``: truncation). Dense
    adds exactly potential-based shaping of the paper code's ring potential: ``Φ = 5`` within 1 m (100 units) of
    the target, ``2.5`` within 1.5 m, else 0, with ``Φ(s') = 0`` on termination.

    ## Starting State
    One of the four corners, 0.5 m from both walls, facing the room centre ± 20°. Objects are at least 1.5 m
    apart, 2.5 m from the agent and 0.7 m from the walls, each turned to face the agent's corner ± 30°.

    ## Episode End
    Termination on touching either object (agent and object discs overlap). Truncation after
    ``max_episode_steps = 50`` steps (registry), as in the paper.
    ``info["touched"]`` names the object the agent touches (its ``goal`` index), -1 for none: what
    ``tolman probe goal-use`` scores.

    ## Arguments
    * ``wall_set``: ``"seen"`` or ``"unseen"``.
    * ``obs_width``/``obs_height``: frame size (42×42, the paper's; at most 1024 each). ``obs_mode``: ``"rgbd"``
      or ``"rgb"``. ``render_mode``: None or ``"rgb_array"``. ``renderer``: ``"tiny"`` or ``"egl"``.
    * ``reward``: ``"sparse"`` or ``"dense"``. ``shaping_gamma``: γ of the shaping term (0.99).
    * ``texture_seed``: level seed of the floor texture.
    * ``target_reward`` (10), ``wrong_reward`` (−1), ``living_penalty`` (0.01), ``timeout_penalty`` (−0.1).
    * ``timeout_steps``: the step that pays ``timeout_penalty`` (50; keep it equal to ``max_episode_steps`` when
      overriding that in ``gym.make``).
    * ``step_length``, ``turn_degrees``: one ViZDoom action of 4 tics (0.333 m, 14.06°).
    * ``layout``: a packaged layout name or a path to a layout file (``"room"``); its ``S`` cells are the corners.

    ## Version History
    * v0: initial release.
    """

    COLORS = COLORS

    def __init__(
        self,
        *,
        wall_set: str = "seen",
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
        timeout_steps: int = 50,
        step_length: float = DOOM_STEP_METRES,
        turn_degrees: float = DOOM_TURN_DEGREES,
        layout: str = "room",
    ) -> None:
        if wall_set not in WALL_SETS:
            raise ValueError(f"wall_set must be one of {tuple(WALL_SETS)}, got {wall_set!r}")
        self.wall_set = wall_set
        self._init_room(
            target_reward=target_reward, wrong_reward=wrong_reward, timeout_penalty=timeout_penalty,
            timeout_steps=timeout_steps,
            walls=[maze_tiles(seed, ("bricks", "noise", "wood", "tiles", "stripes"), ("noise",))["wall"]
                   for seed in WALL_SETS[wall_set]],
            floor=maze_tiles(texture_seed, ("noise",), ("tiles", "noise", "checker"))["floor"],
        )
        super().__init__(
            layout=layout, obs_width=obs_width, obs_height=obs_height, obs_mode=obs_mode, render_mode=render_mode,
            renderer=renderer, reward=reward, shaping_gamma=shaping_gamma,
            potential=RingPotential(rings=((1.5, 2.5), (1.0, 5.0)), norm=2),
            living_penalty=living_penalty, step_length=step_length, turn_degrees=turn_degrees, agent_radius=0.2,
            eye_height=0.41, wall_height=1.28, fov_degrees=90.0, max_depth=10.0,
        )
        self.corners = self.layout.cells(SPAWN)

    def _make_observation_space(self) -> spaces.Space:
        return spaces.Dict({"image": self.image_space, "goal": spaces.Discrete(2)})

    def _wrap_obs(self, image: np.ndarray) -> Any:
        target = self._episode.extra["target"] if self._episode else 0
        return {"image": image, "goal": np.int64(target)}

    def _build_bodies(self) -> None:
        atlas, tex = self.atlases[0], self.textures[0]
        white = atlas.uv_rect("white")
        self.card = self.world.add_mesh(card_mesh(0.35, 0.45, 0.04, 0.15, white), tex)
        self.skull = self.world.add_mesh(skull_mesh(0.45, atlas.uv_rect("skull_face"), white), tex)

    def _sample_episode(self) -> Episode:
        rng = self.np_random
        lay = self.layout
        corner = self.corners[int(rng.integers(len(self.corners)))]
        cx, cy = lay.cell_center(*corner)
        # 0.5 m from both walls: the corner cell's centre is exactly that.
        to_center = math.atan2(self._center[1] - cy, self._center[0] - cx)
        yaw = (to_center + float(rng.uniform(-1, 1)) * math.radians(20)) % (2 * math.pi)
        w, h = lay.extent
        lo, hi_x, hi_y = lay.cell_size + 0.7, w - lay.cell_size - 0.7, h - lay.cell_size - 0.7
        while True:  # rejection sampling; the constraints leave most of the room valid
            pts = rng.uniform((lo, lo), (hi_x, hi_y), size=(2, 2))
            if (np.hypot(*(pts[0] - pts[1])) >= 1.5
                    and all(np.hypot(p[0] - cx, p[1] - cy) >= 2.5 for p in pts)):
                break
        target = int(rng.integers(2))
        colors = [list(COLORS)[int(i)] for i in rng.integers(len(COLORS), size=2)]
        placements = []
        for body, (x, y), color in zip((self.card, self.skull), pts, colors, strict=True):
            face = math.atan2(cy - y, cx - x) + float(rng.uniform(-1, 1)) * math.radians(30)
            placements.append(Placement(body, float(x), float(y), 0.0, face, COLORS[color]))
        return Episode(
            x=cx, y=cy, yaw=yaw, goal_index=target, goal_xy=(float(pts[target][0]), float(pts[target][1])),
            placements=placements, variant=int(rng.integers(len(self._walls))),
            extra={"target": target, "objects": [(float(x), float(y)) for x, y in pts], "colors": colors},
        )
