"""Tolman, Ritchie & Kalish's (1946) shortcut test: a trained indirect route, then a sunburst of arms."""

from __future__ import annotations

import numpy as np

from tolman.layout import load_layout
from tolman.mazes.classic import ChoiceTask, ClassicMazeEnv, compass_bearing

PHASES = ("train", "test")
#: Layout letters: the arms in bearing order; ``ROUTE_ARM`` is the trained route's first segment (open in both
#: phases), ``BLOCK`` the cell that closes the route in phase "test".
ARMS = "abcdefg"
ROUTE_ARM = "d"
BLOCK = "k"


class ShortcutEnv(ClassicMazeEnv):
    """Tolman, Ritchie & Kalish's sunburst maze: after an indirect route, is the first choice the shortcut?

    ## Description
    Egocentric 3D navigation (1 cell = 1 m) after "Studies in spatial learning I" (Tolman, Ritchie & Kalish
    1946). The agent starts in a short alley south of a round table (a disc of radius 5 cells) and crosses it.
    In ``phase="train"`` the only other way out is the trained route: north 10 cells (arm ``d``, bearing 0°),
    west 2, north 4, east 11 and south 8 into the goal cell (a cake marks it), the original's
    forward-left-right-right. In ``phase="test"`` (the eval split) the route is walled right after its first
    straight segment and six more **arms** open from the table's rim, so that there are seven, at compass
    bearings −90°, −60°, −30°, 0° (the trained route's stub, now a dead end), 30°, 60° and 90°.
    The goal lies at a true bearing of 60.9° from the table's centre, and the 60° arm leads into it (6 cells
    past the rim, against the route's 35).

    **Grid arms.** A corridor on a square grid is axis-aligned, so each oblique arm is a 4-connected digital
    ray: the cells a greedy walk from the table's centre takes when it keeps closest to the ideal ray, a
    staircase that never leaves it by more than one cell. The angle resolution is the arms' 30° spacing (the
    original had 18 arms at 10°); the digital rays' own bearing errors are under 0.3°. Walking a staircase takes
    alternating forward moves and 90° turns.

    **Measure** (``tolman probe choice``): the first arm entered from the table in phase "test". A cognitive
    map predicts the arm nearest the goal's true bearing (60°), response learning the trained route's first
    heading (0°), chance 1/7 each. :meth:`choice_task` gives the measure as data, with each arm's bearing.

    ## Action Space
    ``Discrete(3)``: 0 = forward ``step_length`` m, 1 = turn left, 2 = turn right by ``turn_degrees``.
    A forward move into a wall slides along it or stays put.

    ## Observation Space
    ``Box(0, 255, (obs_height, obs_width, C), uint8)``: an egocentric frame from eye height 1.0 m with a 70°
    vertical field of view. ``C = 3`` for ``obs_mode="rgb"``; ``obs_mode="rgbd"`` adds a depth channel with
    ``v = round(255·min(d, 12 m)/12 m)``.

    ## Rewards
    Sparse: ``+goal_reward`` (1) on entering the goal cell, and ``-living_penalty`` (1e-4) every step. Dense
    (``reward="dense"``) adds exactly potential-based shaping ``shaping_gamma·Φ(s') − Φ(s)`` with
    ``Φ = potential_scale·(dense_radius − min(d₁, dense_radius))``, ``d₁`` the Manhattan distance to the goal
    in cells, ``Φ(s') = 0`` on termination. ``reward="none"`` pays 0 every step; ``info["sparse_reward"]`` is
    always the unshaped task reward.

    ## Starting State
    The point between the two spawn cells south of the table's rim, jittered by up to ``spawn_jitter`` m in x
    and y, facing north (across the table, towards the trained route).

    ## Episode End
    Termination on entering the goal cell. Truncation after ``max_episode_steps = 20000`` steps (registry), the
    cross maze's (the paper's) limit. The trained route is long (35 cells past the table, a shortest path of 85
    steps) and the table is open, so a uniformly random policy reaches the goal within it in only 15 % of training-phase
    episodes (47 % in the test phase, shortest 46 steps; 150 walks each, docs/classic.md): sparse-only
    training is the hard condition here, by design of the original (a long indirect route). Forward steps
    are half a cell (``step_length=0.5``).

    ## Arguments
    * ``phase``: ``"train"`` or ``"test"`` (``"train"``). The eval split is ``phase="test"``.
    * ``obs_width``/``obs_height`` (114×64), ``obs_mode`` (``"rgb"``/``"rgbd"``), ``render_mode`` (None or
      ``"rgb_array"``), ``renderer`` (``"tiny"``/``"egl"``).
    * ``reward``: ``"sparse"``, ``"dense"`` or ``"none"``. ``shaping_gamma``: γ of the shaping term (0.99).
    * ``texture_seed``: level seed of the wall and floor textures (0).
    * ``dense_radius`` (5 cells), ``potential_scale`` (0.02), ``goal_reward`` (1), ``living_penalty`` (1e-4).
    * ``step_length`` (0.5 m: half an alley's width, see Episode End), ``turn_degrees`` (90), ``spawn_jitter``
      (0.15 m).
    * ``layout``: a packaged layout name or a layout file (``"shortcut"``); arms ``a``-``g``, table ``h``
      with its centre ``o``, block ``k`` as in ``mazes/layouts/shortcut.txt``.
    * ``occlusion_culling``: draw only the curtain-bounded regions the eye can see (True; this maze has none).

    ## Version History
    * v0: initial release.
    """

    #: The test condition ``tolman probe choice`` plays (kwargs over the held-out split).
    choice_conditions = ({"phase": "test"},)

    def __init__(
        self,
        *,
        phase: str = "train",
        obs_width: int = 114,
        obs_height: int = 64,
        obs_mode: str = "rgb",
        render_mode: str | None = None,
        renderer: str = "tiny",
        reward: str = "sparse",
        shaping_gamma: float = 0.99,
        texture_seed: int = 0,
        dense_radius: float = 5.0,
        potential_scale: float = 0.02,
        goal_reward: float = 1.0,
        living_penalty: float = 1e-4,
        step_length: float = 0.5,
        turn_degrees: float = 90.0,
        spawn_jitter: float = 0.15,
        layout: str = "shortcut",
        occlusion_culling: bool = True,
    ) -> None:
        if phase not in PHASES:
            raise ValueError(f"phase must be one of {PHASES}, got {phase!r}")
        self.phase = phase
        base = load_layout(layout)
        missing = [ch for ch in ARMS + "hko" if not base.cells(ch)]
        if missing:
            raise ValueError(f"layout {base.name!r} lacks shortcut cells {', '.join(missing)}")
        #: The labelled cells this phase walls: the test arms in training, the route's block at test.
        self.walled_cells = ARMS.replace(ROUTE_ARM, "") if phase == "train" else BLOCK
        lay = base.with_walls(self.walled_cells)
        self.arm_letters = ROUTE_ARM if phase == "train" else ARMS
        super().__init__(
            layout=lay, obs_width=obs_width, obs_height=obs_height, obs_mode=obs_mode, render_mode=render_mode,
            renderer=renderer, reward=reward, shaping_gamma=shaping_gamma, texture_seed=texture_seed,
            dense_radius=dense_radius, potential_scale=potential_scale, goal_reward=goal_reward,
            living_penalty=living_penalty, step_length=step_length, turn_degrees=turn_degrees,
            spawn_jitter=spawn_jitter, occlusion_culling=occlusion_culling,
        )

    def arm_bearing(self, letter: str) -> float:
        """Compass bearing (degrees) of an arm from the table's centre: of the mean of its cells' unit vectors."""
        sx, sy = self.table_centre
        vecs = np.array([np.subtract(self.layout.cell_center(r, c), (sx, sy)) for r, c in self.layout.cells(letter)])
        mean = (vecs / np.linalg.norm(vecs, axis=1, keepdims=True)).mean(axis=0)
        return compass_bearing(float(mean[0]), float(mean[1]))

    @property
    def goal_bearing(self) -> float:
        """The goal's true compass bearing from the table's centre, in degrees."""
        return compass_bearing(self.goal_point[0] - self.table_centre[0], self.goal_point[1] - self.table_centre[1])

    @property
    def table_centre(self) -> tuple[float, float]:
        """World point of the table's centre cell (``o``), from which bearings are measured."""
        return self.layout.cell_center(*self.layout.cells("o")[0])

    def choice_task(self) -> ChoiceTask:
        bearings = {f"{round(self.arm_bearing(a)):+d}": self.arm_bearing(a) for a in self.arm_letters}
        options = {label: self.label_cells(a) for label, a in zip(bearings, self.arm_letters, strict=True)}
        nearest = min(bearings, key=lambda k: abs((bearings[k] - self.goal_bearing + 180) % 360 - 180))
        route = f"{round(self.arm_bearing(ROUTE_ARM)):+d}"
        return ChoiceTask(name=f"phase={self.phase}", options=options, hub=self.label_cells("ho"),
                          map_choice=nearest, response_choice=route, bearings=bearings)
