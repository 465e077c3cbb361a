"""Blodgett's (1929) latent-learning maze: a six-unit T-maze whose measure is errors (blind-alley entries)."""

from __future__ import annotations

from typing import Any

from tolman.layout import load_layout
from tolman.mazes.classic import ClassicMazeEnv

#: The layout letter of blind-alley cells.
BLIND = "x"


class LatentMazeEnv(ClassicMazeEnv):
    """Blodgett's six-unit T-maze: does exploring without reward teach the maze?

    ## Description
    Egocentric 3D navigation in 1-m alleys (1 cell = 1 m) after the multiple-T maze of Blodgett (1929), the
    first latent-learning experiment. Six T-units lead from the start in the south to a goal cell (marked by
    a cake) in the north: each unit is a 2-cell stem ending in a T whose one arm turns north into the next unit
    and whose other arm is a 2-cell **blind alley**. The correct turns are right, right, left, right, left,
    left. The shortest path is 26 cells.

    Blodgett's groups are reward schedules on this one env (``tolman train --schedule``): ``sparse`` (rewarded
    from the start), ``none>sparse@T`` (no reward until step T, then sparse: the latent-learning group) and
    ``none`` (never rewarded). Latent learning shows as a drop in errors right after T that is steeper than the
    rewarded group's early learning. **Measure**: ``info["blind_alley_entries"]``, the entries into blind
    alleys so far this episode (an entry is a step from a cell outside a blind alley into one; wandering inside
    one counts once, retracing to an earlier unit is no error but lengthens the episode), and
    ``info["episode_steps"]``, its length so far; both are in every ``info``, so a logger reads them at the
    episode's end.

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
    in cells, ``Φ(s') = 0`` on termination. ``reward="none"`` (the reward-free mode) pays 0 every step, and
    the episode still ends at the goal (Blodgett's unrewarded rats were taken out at the goal box);
    ``info["sparse_reward"]`` and ``info["is_success"]`` still report the task, so logged returns compare
    across groups.

    ## Starting State
    The point between the two spawn cells at the south end of the 5-cell start alley, jittered by up to
    ``spawn_jitter`` m in x and y, facing north.

    ## Episode End
    Termination on entering the goal cell. Truncation after ``max_episode_steps = 20000`` steps (registry), the
    cross maze's (the paper's) limit: a uniformly random policy reaches the goal within it in 89 % of episodes
    (150 walks; docs/classic.md), so a never-rewarded agent still sees the whole maze and most episodes end at
    the goal, as Blodgett's daily trials did; a shortest path takes 71 steps. Forward steps are half a cell
    (``step_length=0.5``): at 0.25 m a random walk succeeded in only 20 %.

    ## Arguments
    * ``obs_width``/``obs_height`` (114×64), ``obs_mode`` (``"rgb"``/``"rgbd"``), ``render_mode`` (None or
      ``"rgb_array"``), ``renderer`` (``"tiny"``/``"egl"``).
    * ``reward``: ``"sparse"``, ``"dense"`` or ``"none"``. ``shaping_gamma``: γ of the shaping term (0.99).
    * ``texture_seed``: level seed of the wall and floor textures (0); the eval split is the training maze.
    * ``dense_radius`` (5 cells), ``potential_scale`` (0.02), ``goal_reward`` (1), ``living_penalty`` (1e-4).
    * ``step_length`` (0.5 m: half an alley's width, see Episode End), ``turn_degrees`` (90), ``spawn_jitter``
      (0.15 m).
    * ``layout``: a packaged layout name or a layout file (``"latent"``); blind-alley cells are ``x``.
    * ``occlusion_culling``: draw only the curtain-bounded regions the eye can see (True; this maze has none).

    ## Version History
    * v0: initial release.
    """

    #: Blodgett's errors per trial, logged per training episode (``diagnostics/blind_alley_entries``).
    episode_metrics = ("blind_alley_entries",)

    def __init__(
        self,
        *,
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
        layout: str = "latent",
        occlusion_culling: bool = True,
    ) -> None:
        lay = load_layout(layout)
        if not lay.cells(BLIND):
            raise ValueError(f"layout {lay.name!r} has no blind-alley cells {BLIND!r}")
        self.blind_cells = frozenset(lay.cells(BLIND))
        self._entries = 0
        self._in_blind = False
        super().__init__(
            layout=lay, obs_width=obs_width, obs_height=obs_height, obs_mode=obs_mode, render_mode=render_mode,
            renderer=renderer, reward=reward, shaping_gamma=shaping_gamma, texture_seed=texture_seed,
            dense_radius=dense_radius, potential_scale=potential_scale, goal_reward=goal_reward,
            living_penalty=living_penalty, step_length=step_length, turn_degrees=turn_degrees,
            spawn_jitter=spawn_jitter, occlusion_culling=occlusion_culling,
        )

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        self._entries, self._in_blind = 0, False
        return super().reset(seed=seed, options=options)

    def _after_move(self) -> None:
        inside = self.layout.world_to_cell(self._x, self._y) in self.blind_cells
        self._entries += inside and not self._in_blind
        self._in_blind = inside

    def _extra_info(self) -> dict[str, Any]:
        return {"blind_alley_entries": int(self._entries), "episode_steps": int(self._steps)}

    def _extra_state(self) -> dict[str, Any]:
        return {"entries": self._entries, "in_blind": self._in_blind}

    def _restore_extra_state(self, state: dict[str, Any]) -> None:
        self._entries, self._in_blind = state["entries"], state["in_blind"]
