"""Tolman & Honzik's (1930) detour problem: three paths to one goal, and a block at A or B."""

from __future__ import annotations

from tolman.layout import load_layout
from tolman.mazes.classic import ChoiceTask, ClassicMazeEnv

#: ``block`` values: None (training, all paths open), "A" (path 1 before the junction of path 2), "B" (the
#: segment paths 1 and 2 share, so only path 3 reaches the goal).
BLOCKS = (None, "A", "B")
#: Layout letters: the first cell of each path behind its curtain, by path number.
ROUTE_CELLS = {"1": "x", "2": "y", "3": "z"}
#: Which path each theory predicts as the first choice after the block is met (none: the first choice at all).
MAP_PREDICTION = {None: "1", "A": "2", "B": "3"}
RESPONSE_PREDICTION = {None: "1", "A": "2", "B": "2"}


class DetourEnv(ClassicMazeEnv):
    """Tolman & Honzik's three-path maze: does the agent take the detour a map of the maze implies?

    ## Description
    Egocentric 3D navigation in 1-m alleys (1 cell = 1 m) after the detour problem of Tolman & Honzik (1930),
    "Insight in rats". From a choice point just north of the start three paths lead to one goal: path 1 straight
    north (11 cells to the goal), path 2 east, north and back west into path 1 at a junction 5 cells below the
    goal (21 cells: it shares path 1's last segment), and path 3 west, north and east into the goal itself (29
    cells). Red curtains (visual only, no collision) close the three path entrances, so nothing of a path,
    and no block, can be seen from the choice point. A cake marks the goal cell.

    Training runs with every path open (``block=None``), so an agent learns to prefer path 1. ``block="A"`` walls
    path 1 between the choice point and the junction (right behind its curtain); ``block="B"`` walls the shared
    segment above the junction, which closes paths 1 and 2 alike. The agent finds a block only by walking into
    it. **Measure** (``tolman probe choice``): the first path entered from the choice point after the agent has
    met the block. Under A both a cognitive map and a habit hierarchy predict path 2; under B a map predicts
    path 3, the habit hierarchy (response learning) path 2. :meth:`choice_task` gives the measure as data.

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
    The point between the two spawn cells south of the choice point, jittered by up to ``spawn_jitter`` m in x
    and y, facing north.

    ## Episode End
    Termination on entering the goal cell. Truncation after ``max_episode_steps = 20000`` steps (registry), the
    cross maze's (the paper's) limit: within it a uniformly random policy reaches the goal in 99 % of episodes
    with every path open, 91 % under block A and 53 % under block B (150 walks each; docs/classic.md), while a
    shortest path takes 26, 50 and 66 steps. Forward steps are half a cell (``step_length=0.5``): at the
    cross maze's 0.25 m a random walk in 1-m alleys reached the goal in only 56 %, 40 % and 13 %.

    ## Arguments
    * ``block``: None, ``"A"`` or ``"B"`` (None). The eval split is ``block="B"``.
    * ``obs_width``/``obs_height`` (114×64), ``obs_mode`` (``"rgb"``/``"rgbd"``), ``render_mode`` (None or
      ``"rgb_array"``), ``renderer`` (``"tiny"``/``"egl"``).
    * ``reward``: ``"sparse"``, ``"dense"`` or ``"none"``. ``shaping_gamma``: γ of the shaping term (0.99).
    * ``texture_seed``: level seed of the wall and floor textures (0).
    * ``dense_radius`` (5 cells), ``potential_scale`` (0.02), ``goal_reward`` (1), ``living_penalty`` (1e-4).
    * ``step_length`` (0.5 m: half an alley's width, see Episode End), ``turn_degrees`` (90), ``spawn_jitter``
      (0.15 m).
    * ``layout``: a packaged layout name or a layout file (``"detour"``); it needs ``h``, ``x``, ``y``, ``z``,
      ``a``, ``b`` cells as in ``mazes/layouts/detour.txt``.
    * ``occlusion_culling``: draw only the curtain-bounded regions the eye can see (True).

    ## Version History
    * v0: initial release.
    """

    #: The test conditions ``tolman probe choice`` plays (kwargs over the held-out split).
    choice_conditions = ({"block": "A"}, {"block": "B"})

    def __init__(
        self,
        *,
        block: str | None = None,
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
        layout: str = "detour",
        occlusion_culling: bool = True,
    ) -> None:
        if block not in BLOCKS:
            raise ValueError(f"block must be None, 'A' or 'B', got {block!r}")
        self.block = block
        base = load_layout(layout)
        missing = [ch for ch in "hxyzab" if not base.cells(ch)]
        if missing:
            raise ValueError(f"layout {base.name!r} lacks detour cells {', '.join(missing)}")
        self.open_layout = base
        #: The labelled cells this variant walls (none, or the block's letter).
        self.walled_cells = "" if block is None else block.lower()
        lay = base.with_walls(self.walled_cells) if self.walled_cells else base
        super().__init__(
            layout=lay, obs_width=obs_width, obs_height=obs_height, obs_mode=obs_mode, render_mode=render_mode,
            renderer=renderer, reward=reward, shaping_gamma=shaping_gamma, texture_seed=texture_seed,
            dense_radius=dense_radius, potential_scale=potential_scale, goal_reward=goal_reward,
            living_penalty=living_penalty, step_length=step_length, turn_degrees=turn_degrees,
            spawn_jitter=spawn_jitter, occlusion_culling=occlusion_culling,
        )

    def choice_task(self) -> ChoiceTask:
        after = frozenset() if self.block is None else self.contact_cells(
            self.layout, self.label_cells(self.block.lower(), self.open_layout))
        return ChoiceTask(
            name=f"block={self.block}", options={p: self.label_cells(ch) for p, ch in ROUTE_CELLS.items()},
            hub=self.label_cells("h"), after=after, map_choice=MAP_PREDICTION[self.block],
            response_choice=RESPONSE_PREDICTION[self.block])
