"""The shared egocentric maze env: subclasses in :mod:`tolman.mazes` only say what is where.

A subclass provides its atlas tiles, its movable bodies, how an episode is sampled and how the task pays.
This class owns the client, the camera, the motion model, reward shaping and the ``info`` contract.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tolman.geometry import region_meshes, static_maze_mesh
from tolman.kinematics import Motion
from tolman.layout import Layout, load_layout
from tolman.potentials import (
    REWARD_FREE,
    SHAPED_MODES,
    RadialPotential,
    RingPotential,
    check_reward_mode,
    shaping,
)
from tolman.regions import RegionMap
from tolman.textures import Atlas, build_atlas, cached_atlas_png
from tolman.tiles import TILE_SIZE, TileSpec, render_tiles
from tolman.topdown import TopDownMap
from tolman.validation import positive_int
from tolman.world import World, linear_depth

OBS_MODES = ("rgb", "rgbd")
INFO_KEYS = (
    "agent_pos", "agent_yaw", "goal_pos", "goal_index", "potential", "sparse_reward", "shaping", "is_success",
    "layout_hash", "reward_mode",
)

Potential = RadialPotential | RingPotential


@dataclass
class Placement:
    """Where one movable body goes for an episode (``rgba=None`` keeps its colour)."""

    body: int
    x: float
    y: float
    z: float = 0.0
    yaw: float = 0.0
    rgba: tuple[float, float, float, float] | None = None


@dataclass
class Episode:
    """Everything that differs between episodes, as plain data: reset samples it, pickling restores it."""

    x: float
    y: float
    yaw: float
    goal_index: int
    goal_xy: tuple[float, float]
    placements: list[Placement] = field(default_factory=list)
    hidden: list[int] = field(default_factory=list)
    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    variant: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


#: Largest ``obs_width``/``obs_height`` accepted: 1024×1024 RGB-D is 4 MB a frame (``render()`` draws 4× that
#: per side); larger sizes are almost surely a typo, and a 10⁶-pixel-wide frame would be 192 MB per step.
MAX_OBS_SIZE = 1024


class TolmanEnv(gym.Env):
    """Base class; see the maze classes for the Gymnasium-style documentation of each env."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 15}
    #: Frames returned by ``render()`` are this many times the observation size.
    render_scale: ClassVar[int] = 4
    #: The step on which ``_timeout_penalty()`` is paid (the registered ``max_episode_steps``); None: never.
    timeout_steps: int | None = None
    #: Unshaped reward for reaching the goal, before the living penalty (each maze sets it from its kwargs).
    success_reward: float = 1.0
    #: ``info`` keys whose value at an episode's last step is a per-episode measure of the task (the latent maze's
    #: ``blind_alley_entries``): the trainer logs their mean over the training episodes ended since its last log
    #: line as ``diagnostics/<key>`` in progress.csv.
    episode_metrics: ClassVar[tuple[str, ...]] = ()

    def __new__(cls, *args: Any, **kwargs: Any) -> TolmanEnv:
        # The one record of constructor kwargs, for every subclass: pickling rebuilds the env from them (a Bullet
        # client can't be pickled). Constructors are keyword-only, so ``kwargs`` is the whole call.
        self = super().__new__(cls)
        self._ctor_kwargs = dict(kwargs)
        return self

    def __init__(
        self,
        *,
        layout: str | Layout,
        obs_width: int,
        obs_height: int,
        obs_mode: str = "rgb",
        render_mode: str | None = None,
        renderer: str = "tiny",
        reward: str = "sparse",
        shaping_gamma: float = 0.99,
        potential: Potential,
        living_penalty: float,
        step_length: float,
        turn_degrees: float,
        agent_radius: float,
        eye_height: float,
        wall_height: float,
        fov_degrees: float,
        max_depth: float,
        occlusion_culling: bool = True,
    ) -> None:
        self.obs_width = positive_int("obs_width", obs_width, maximum=MAX_OBS_SIZE)
        self.obs_height = positive_int("obs_height", obs_height, maximum=MAX_OBS_SIZE)
        if obs_mode not in OBS_MODES:
            raise ValueError(f"obs_mode must be one of {OBS_MODES}, got {obs_mode!r}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self._check_reward(reward)
        if (isinstance(shaping_gamma, bool) or not isinstance(shaping_gamma, numbers.Real)
                or not 0.0 < shaping_gamma <= 1.0):
            raise ValueError(f"shaping_gamma must be in (0, 1], got {shaping_gamma!r}")
        if not max_depth > 0:
            raise ValueError(f"max_depth must be > 0, got {max_depth!r}")
        self.layout = layout if isinstance(layout, Layout) else load_layout(layout)
        self.obs_mode = obs_mode
        self.render_mode = render_mode
        self.reward_mode = reward
        self._next_reward_mode = reward
        self.shaping_gamma = float(shaping_gamma)
        self.potential_fn = potential
        self.living_penalty = float(living_penalty)
        self.eye_height = eye_height
        self.wall_height = wall_height
        self.fov_degrees = fov_degrees
        self.max_depth = float(max_depth)
        self.near = 0.05
        self.far = max(self.max_depth, math.hypot(*self.layout.extent)) + 1.0
        self.motion = Motion(self.layout.wall_mask(), self.layout.cell_size, agent_radius, step_length,
                             turn_degrees)
        self.action_space = spaces.Discrete(3)
        channels = 3 if obs_mode == "rgb" else 4
        self.image_space = spaces.Box(0, 255, (self.obs_height, self.obs_width, channels), dtype=np.uint8)
        self.observation_space = self._make_observation_space()
        self.top_down_map = TopDownMap(self.layout)

        self.world = World(renderer)
        self.atlases: list[Atlas] = []
        self.textures: list[int] = []
        for i, specs in enumerate(self._tile_variants()):
            key = f"{type(self).__name__}|{TILE_SIZE}|" + repr(sorted(specs.items()))
            path, atlas = cached_atlas_png(key, lambda specs=specs: build_atlas(render_tiles(specs)))
            if i and atlas.names != self.atlases[0].names:
                raise ValueError("atlas variants must share tile names and order")
            self.atlases.append(atlas)
            self.textures.append(self.world.texture(path))
        atlas = self.atlases[0]
        floor_uv = lambda ch: atlas.uv_rect(self._floor_tile(ch))  # noqa: E731
        curtain_uv = atlas.uv_rect("curtain") if "curtain" in atlas.names else None
        regions = RegionMap(self.layout) if occlusion_culling and curtain_uv is not None else None
        #: Curtain-cut regions, one static body each, when they exist (see :mod:`tolman.regions`).
        self.regions = regions if regions is not None and regions.n_regions > 1 else None
        if self.regions is None:
            meshes = [static_maze_mesh(self.layout, wall_height, floor_uv=floor_uv, wall_uv=atlas.uv_rect("wall"),
                                       curtain_uv=curtain_uv)]
        else:
            meshes = region_meshes(self.layout, self.regions, wall_height, floor_uv, atlas.uv_rect("wall"),
                                   curtain_uv)
        self.static_bodies = [self.world.add_mesh(m, self.textures[0], position=(0.0, 0.0, 0.0)) for m in meshes]
        self._shown_regions: frozenset[int] = frozenset(range(len(meshes)))
        self._variant = 0
        self._build_bodies()

        self._episode: Episode | None = None
        self._x = self._y = self._yaw = 0.0
        self._phi = 0.0
        self._steps = 0

    # ----------------------------------------------------------- subclass API
    def _tile_variants(self) -> list[dict[str, TileSpec]]:
        """Atlas tile specs, one dict per variant (variants swap e.g. wall textures per episode)."""
        raise NotImplementedError

    def _floor_tile(self, ch: str) -> str:
        return "floor"

    def _build_bodies(self) -> None:
        """Create the movable bodies once; episodes only move, hide and recolour them."""

    def _sample_episode(self) -> Episode:
        raise NotImplementedError

    def _after_move(self) -> None:
        """Called once per step right after the agent moved, before the task is judged: per-episode counters
        (the latent maze's blind-alley entries) update here; ``_task`` must stay free of side effects."""

    def _task(self, x: float, y: float) -> tuple[float, bool, bool]:
        """Unshaped task reward of arriving at (x, y) (living penalty included), terminated, success."""
        raise NotImplementedError

    def _make_observation_space(self) -> spaces.Space:
        return self.image_space

    def _wrap_obs(self, image: np.ndarray) -> Any:
        return image

    # -------------------------------------------------------------- reward API
    @staticmethod
    def _check_reward(mode: str) -> None:
        check_reward_mode(mode)

    def set_reward(self, mode: str) -> None:
        """Switch the reward mode (``sparse``, ``dense`` or the reward-free ``none``) from the next ``reset()`` on,
        so no episode is shaped half one way."""
        self._check_reward(mode)
        self._next_reward_mode = mode

    def potential(self, x: float | None = None, y: float | None = None) -> float:
        """Φ at (x, y), by default at the agent, for the current goal."""
        gx, gy = self._episode.goal_xy if self._episode else (0.0, 0.0)
        x = self._x if x is None else x
        y = self._y if y is None else y
        return self.potential_fn(x - gx, y - gy)

    # ------------------------------------------------------------ gym methods
    def _check_open(self) -> None:
        if getattr(self, "world", None) is None:
            raise RuntimeError(f"{type(self).__name__} is closed; make a new env (gym.make) to keep going")

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        self._check_open()
        super().reset(seed=seed)
        self.reward_mode = self._next_reward_mode
        self._apply_episode(self._sample_episode())
        self._steps = 0
        self._phi = self.potential()
        obs = self._observe()
        return obs, self._info(0.0, 0.0, False)

    def _apply_episode(self, ep: Episode) -> None:
        for p in ep.placements:
            self.world.place(p.body, p.x, p.y, p.z, p.yaw)
            if p.rgba is not None:
                self.world.set_color(p.body, p.rgba)
            self.world.show(p.body)
        for body in ep.hidden:
            self.world.hide(body)
        if ep.variant != self._variant:
            for body in self.static_bodies:
                self.world.set_texture(body, self.textures[ep.variant])
            self._variant = ep.variant
        self.motion.set_obstacles(ep.obstacles)
        self._episode = ep
        self._x, self._y, self._yaw = ep.x, ep.y, ep.yaw

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        self._check_open()
        if self._episode is None:
            raise RuntimeError("call reset() before step()")
        if not isinstance(action, int | np.integer) or isinstance(action, bool):
            if not (isinstance(action, np.ndarray) and action.shape in ((), (1,)) and action.dtype.kind in "iu"):
                raise ValueError(f"action must be an int in [0, 3), got {action!r}")
            action = action.item() if action.shape == () else int(action[0])
        if not 0 <= action < 3:
            raise ValueError(f"action must be an int in [0, 3), got {action!r}")
        self._x, self._y, self._yaw = self.motion.step(self._x, self._y, self._yaw, int(action))
        self._steps += 1
        self._after_move()
        sparse, terminated, success = self._task(self._x, self._y)
        # ``gym.make`` gives the unwrapped env a spec with ``max_episode_steps=None``, so the env can't read the
        # TimeLimit's horizon there: subclasses that pay a timeout penalty name the step in ``timeout_steps``.
        if not terminated and self.timeout_steps == self._steps:
            sparse += self._timeout_penalty()
        # Φ(s') := 0 on termination; kept on truncation (the TimeLimit truncates after we return).
        phi_next = 0.0 if terminated else self.potential()
        shaped = (shaping(self.shaping_gamma, self._phi, phi_next, terminated)
                  if self.reward_mode in SHAPED_MODES else 0.0)
        self._phi = phi_next
        obs = self._observe()
        # Reward-free mode: the learner gets nothing, the info still reports the task's reward and success.
        paid = 0.0 if self.reward_mode == REWARD_FREE else sparse + shaped
        return obs, paid, terminated, False, self._info(sparse, shaped, success)

    def _timeout_penalty(self) -> float:
        return 0.0

    # ---------------------------------------------------------- observation
    def _camera(self, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        if self.regions is not None:
            self._show_regions(self.regions.regions_at(self._x, self._y, margin=self._CLIP_MARGIN))
        eye = (self._x, self._y, self.eye_height)
        return self.world.render(eye, self._yaw, width, height, self.fov_degrees, self.near, self.far)

    #: Within this distance of a curtain the near plane (0.05 m, corners ~0.09 m) may clip the panel away,
    #: so both sides are drawn there; 0.25 m leaves a wide safety margin for the cost of a few frames.
    _CLIP_MARGIN = 0.25

    def _show_regions(self, visible: frozenset[int]) -> None:
        """Hide the static bodies of regions that can't be seen; only changes cost a PyBullet call."""
        if visible == self._shown_regions:
            return
        for region, body in enumerate(self.static_bodies):
            if region in visible:
                self.world.show(body)
            else:
                self.world.hide(body)
        self._shown_regions = visible

    def _image(self, width: int, height: int, depth: bool) -> np.ndarray:
        rgba, buf = self._camera(width, height)
        if not depth:
            return np.ascontiguousarray(rgba[:, :, :3])
        # The RGBA array is fresh per call and its alpha is always 255: writing depth over alpha saves an
        # allocation and a strided copy (~15 µs, 3% of a 42x42 step).
        rgba[:, :, 3] = self.depth_to_uint8(linear_depth(buf, self.near, self.far))
        return rgba

    def depth_to_uint8(self, metres: np.ndarray) -> np.ndarray:
        """Metric depth to the uint8 depth channel: ``v = round(255·min(d, max_depth)/max_depth)``.

        So ``d ≈ v/255·max_depth`` metres; 255 means "at or beyond ``max_depth``" (also the sky and a
        non-finite depth), 0 also any negative one.
        """
        # Casting a NaN or negative float to uint8 is undefined (seen once in 60k training steps of a
        # non-random policy, not reproduced since): no surface reads as "far", a negative depth as "near".
        # fmin maps NaN to the bound (nan_to_num + clip would cost 3x as much, ~3 % of a room step).
        return np.maximum(np.fmin(metres * (255.0 / self.max_depth) + 0.5, 255.0), 0.0).astype(np.uint8)

    def _observe(self) -> Any:
        return self._wrap_obs(self._image(self.obs_width, self.obs_height, self.obs_mode == "rgbd"))

    def render(self) -> np.ndarray | None:
        """A larger egocentric RGB frame (``render_scale`` × the observation size) in ``rgb_array`` mode."""
        self._check_open()
        if self.render_mode != "rgb_array":
            return None
        return self._image(self.obs_width * self.render_scale, self.obs_height * self.render_scale, False)

    def top_down(self, pixels_per_cell: int = 16, trajectory: Any = None) -> np.ndarray:
        """Overhead RGB map with zones, goal, objects and the agent; ``trajectory``: (N, 2) world (x, y) positions
        (an array or a list of pairs) drawn as a path. See :class:`TopDownMap` for the world-to-pixel transform that
        probes use to draw trajectories.

        Gymnasium's wrappers do not forward methods: on what ``gym.make`` returns, call
        ``env.get_wrapper_attr("top_down")(...)`` or ``env.unwrapped.top_down(...)``."""
        ep = self._episode
        return self.top_down_map.draw(
            pixels_per_cell,
            agent=(self._x, self._y, self._yaw) if ep else None,
            goal=ep.goal_xy if ep else None,
            goal_radius=self._goal_radius(),
            discs=ep.obstacles if ep else None,
            markers=self._markers(),
            trajectory=trajectory,
        )

    def _goal_radius(self) -> tuple[float, int] | None:
        """(radius in metres, norm) of the sparse reward area, drawn on the top-down map."""
        return None

    def _markers(self) -> list[tuple[float, float, tuple[int, int, int]]]:
        return []

    def _info(self, sparse: float, shaped: float, success: bool) -> dict[str, Any]:
        ep = self._episode
        assert ep is not None
        return {
            "agent_pos": np.array((self._x, self._y)),
            "agent_yaw": self._yaw,
            "goal_pos": np.array(ep.goal_xy),
            "goal_index": ep.goal_index,
            "potential": self._phi,
            "sparse_reward": sparse,
            "shaping": shaped,
            "is_success": success,
            "layout_hash": self.layout.hash,
            "reward_mode": self.reward_mode,
            **self._extra_info(),
        }

    def _extra_info(self) -> dict[str, Any]:
        """Maze-specific ground truth added to every ``info`` (e.g. the latent maze's blind-alley entries)."""
        return {}

    # ------------------------------------------------------------- lifecycle
    def close(self) -> None:
        world = getattr(self, "world", None)
        if world is not None:
            world.close()
            self.world = None  # type: ignore[assignment]
        super().close()

    def __getstate__(self) -> dict[str, Any]:
        # A Bullet client can't be pickled: rebuild it from the constructor kwargs, then restore the state.
        return {
            "kwargs": self._ctor_kwargs,
            "spec": self.spec,
            "rng": self._np_random.bit_generator.state if self._np_random is not None else None,
            "rng_seed": self._np_random_seed,
            "episode": self._episode,
            "pose": (self._x, self._y, self._yaw),
            "steps": self._steps,
            "phi": self._phi,
            "modes": (self.reward_mode, self._next_reward_mode),
            "extra": self._extra_state(),
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._ctor_kwargs = dict(state["kwargs"])  # unpickling calls __new__ without the kwargs
        type(self).__init__(self, **state["kwargs"])
        if state["rng"] is not None:
            rng = np.random.Generator(np.random.PCG64())
            rng.bit_generator.state = state["rng"]
            self._np_random = rng
            self._np_random_seed = state["rng_seed"]
        self.spec = state["spec"]
        if state["episode"] is not None:
            self._apply_episode(state["episode"])
        self._x, self._y, self._yaw = state["pose"]
        self._steps, self._phi = state["steps"], state["phi"]
        self.reward_mode, self._next_reward_mode = state["modes"]
        self._restore_extra_state(state["extra"])

    def _extra_state(self) -> dict[str, Any]:
        return {}

    def _restore_extra_state(self, state: dict[str, Any]) -> None:
        pass
