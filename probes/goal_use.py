"""``goal-use``: does a goal-conditioned policy act on its goal? (The object rooms: RoomSeen/Unseen, FourObjects.)

A policy that walks into whichever object it meets first succeeds in ``1 / n`` of the episodes in which it touches
something (``n`` objects), so success alone cannot tell a policy that uses its goal from one that does not. For
every checkpoint this probe plays the same ``episodes`` seeded episodes twice: once as the env shows them, and once
with the observation's goal shifted to the next object (``(goal + 1) mod n``: the card/skull flip in the two-object
rooms) while the env still pays for the true target. Per pass it counts the episodes that touched an object
(``info["touched"]``) and how many of those touched the true target and the shown one.

* A policy that uses its goal touches the *shown* target: its true-target share falls from the true pass to the
  shifted one.
* A goal-blind policy touches the same objects in both passes: its true-target share stays put (both passes share
  the layouts, so that share need not be ``1 / n``).

``goal_use`` = true-target share (true pass) − true-target share (shifted pass), in [−1, 1]: 0 for a goal-blind
policy, 1 for one that always touches the shown target. Shares come with exact (Clopper–Pearson) 95 % intervals
over the touches.

Writes ``probes/goal_use.csv`` (one row per checkpoint and pass) and ``goal_use.png``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tolman.agents.leaderboard.tables import clopper_pearson
from tolman.agents.rundir.files import atomic_write_csv
from tolman.probes.defaults import GOAL_USE_CSV
from tolman.probes.loader import ProbeRun, as_run
from tolman.probes.plots import mark_transitions, plt, save_figure
from tolman.probes.trajectory import Episode, play_episodes
from tolman.validation import positive_int

__all__ = ["COLUMNS", "CSV", "GoalShift", "goal_use", "probe", "score"]

CSV = GOAL_USE_CSV
COLUMNS = ("step", "goal_shift", "n_episodes", "n_touched", "true_target", "shown_target", "true_share",
           "true_share_ci_low", "true_share_ci_high", "shown_share", "goal_use")


class GoalShift(gym.ObservationWrapper):
    """Show the policy the goal ``(goal + shift) mod n`` of a ``Dict`` observation's ``Discrete(n)`` ``"goal"``; the
    env underneath (its reward, success and ``info["goal_index"]``) keeps the true one."""

    def __init__(self, env: gym.Env, shift: int) -> None:
        super().__init__(env)
        space = env.observation_space
        if not (isinstance(space, spaces.Dict) and isinstance(space.spaces.get("goal"), spaces.Discrete)):
            raise ValueError(f"goal-use needs a Dict observation with a Discrete 'goal' key (the object rooms), "
                             f"got {space}")
        self.n_goals = int(space.spaces["goal"].n)
        self.shift = int(shift) % self.n_goals

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        return {**observation, "goal": np.int64((int(observation["goal"]) + self.shift) % self.n_goals)}


def probe(run: ProbeRun | str | Path, checkpoints: str = "all", *, episodes: int = 100, seed: int = 0,
          split: str = "train", progress: bool = True) -> list[dict[str, Any]]:
    """``tolman probe goal-use RUN_DIR --checkpoints CHECKPOINTS`` on one run (a :class:`ProbeRun` or a RUN_DIR),
    the other options at their defaults unless given: the rows, written with the plot into ``RUN_DIR/probes``."""
    run = as_run(run)
    return goal_use(run, run.select(checkpoints), episodes=episodes, seed=seed, split=split, progress=progress)


def score(step: int, n_goals: int, true_pass: Sequence[Episode], shifted_pass: Sequence[Episode]
          ) -> list[dict[str, Any]]:
    """The two rows of one checkpoint: the pass with the true goal (``goal_shift`` 0, carrying ``goal_use``) and
    the pass with the goal shifted by one (``goal_shift`` 1). Each episode is scored by the object its last
    ``info["touched"]`` names against its true goal (``goal_index`` at its first step)."""
    true_row, shifted_row = _pass_row(step, 0, n_goals, true_pass), _pass_row(step, 1, n_goals, shifted_pass)
    if true_row["true_share"] is not None and shifted_row["true_share"] is not None:
        true_row["goal_use"] = round(true_row["true_share"] - shifted_row["true_share"], 6)
    return [true_row, shifted_row]


def _pass_row(step: int, shift: int, n_goals: int, played: Sequence[Episode]) -> dict[str, Any]:
    touched = [(int(e.end_info.get("touched", -1)), e.goal_index[0]) for e in played]
    hits = [(kind, goal) for kind, goal in touched if kind >= 0]
    true_target = sum(kind == goal for kind, goal in hits)
    shown_target = sum(kind == (goal + shift) % n_goals for kind, goal in hits)
    share = true_target / len(hits) if hits else None
    low, high = clopper_pearson(share, len(hits))
    return {"step": step, "goal_shift": shift, "n_episodes": len(played), "n_touched": len(hits),
            "true_target": true_target, "shown_target": shown_target,
            "true_share": None if share is None else round(share, 6),
            "true_share_ci_low": None if low is None else round(low, 6),
            "true_share_ci_high": None if high is None else round(high, 6),
            "shown_share": round(shown_target / len(hits), 6) if hits else None, "goal_use": None}


def goal_use(run: ProbeRun, steps: Sequence[int], *, episodes: int = 100, seed: int = 0, split: str = "train",
             progress: bool = True) -> list[dict[str, Any]]:
    """Rows per (checkpoint, pass), written with the plot into ``RUN_DIR/probes``.

    :raises ValueError: ``episodes`` is not a positive int, or the run's env has no Discrete ``goal`` key, or its
        ``info`` has no ``touched`` (checked before any checkpoint is played).
    """
    positive_int("--episodes", episodes)
    envs = [GoalShift(run.make_env(split), shift) for shift in (0, 1)]
    try:
        _, probe_info = envs[0].reset(seed=seed)
        if "touched" not in probe_info:
            raise ValueError(f"goal-use needs an env whose info reports the 'touched' object (the object rooms); "
                             f"{run.env_spec(split)[0]} has none")
        rows = []
        for agent in run.iter_load(steps, "goal-use", progress):
            rows += score(agent.step, envs[0].n_goals,
                          *(play_episodes(agent, env, episodes, seed, keep_obs=False) for env in envs))
    finally:
        for env in envs:
            env.close()
    atomic_write_csv(run.probe_dir / CSV, rows, COLUMNS)
    plot(run.probe_dir / "goal_use.png", run, rows, envs[0].n_goals)
    return rows


def plot(path: Path, run: ProbeRun, rows: Sequence[dict[str, Any]], n_goals: int) -> Path:
    """True-target share of the touches per checkpoint, true and shifted goal, with their exact 95 % intervals, and
    the share of episodes that touched anything."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for shift, label, colour in ((0, "true goal shown", "tab:blue"), (1, "goal shifted by one", "tab:orange")):
        mine = [r for r in rows if r["goal_shift"] == shift and r["true_share"] is not None]
        steps = [r["step"] for r in mine]
        ax.plot(steps, [r["true_share"] for r in mine], marker="o", markersize=3, color=colour, label=label)
        ax.fill_between(steps, [r["true_share_ci_low"] for r in mine], [r["true_share_ci_high"] for r in mine],
                        color=colour, alpha=0.15)
    touching = [r for r in rows if r["goal_shift"] == 0]
    ax.plot([r["step"] for r in touching], [r["n_touched"] / r["n_episodes"] for r in touching], color="grey",
            linestyle="--", linewidth=1, label="episodes with a touch (true goal)")
    ax.axhline(1 / n_goals, color="grey", linestyle=":", label=f"chance (1/{n_goals})")
    mark_transitions(ax, run.transitions(), "black")
    ax.set_xlabel("env steps (checkpoint)")
    ax.set_ylabel("true target / touches (dashed: touches / episodes)", fontsize=8)
    ax.set_ylim(0, 1)
    n = rows[0]["n_episodes"] if rows else 0
    ax.set_title(f"{run.label}\ngoal use: {n} episodes per checkpoint and pass", fontsize=8)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return save_figure(fig, path)
