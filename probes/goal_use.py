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

**The critic's view.** A policy gradient can only teach goal use if the critic tells a coming target touch from a
coming wrong one. Per pass the probe replays the critic (:func:`~tolman.probes.replay.critic_values`) over the
played episodes and averages ``V`` at the last observation of the episodes that touched the true target
(``value_before_target``) and of those that touched another object (``value_before_wrong``). ``value_gap`` is
their difference: about ``target_reward - wrong_reward`` (11 in the rooms) for a critic that knows, 0 for a
goal-blind one, and negative in the shifted pass for a critic that reads the goal. Runs evaluated from an external
agent (no critic) leave these columns empty.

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
from tolman.probes.loader import Agent, ProbeRun, as_run
from tolman.probes.plots import mark_transitions, plt, save_figure
from tolman.probes.replay import critic_values
from tolman.probes.trajectory import Episode, Trajectory, play_episodes
from tolman.validation import positive_int

__all__ = ["COLUMNS", "CSV", "GoalShift", "goal_use", "last_step_values", "probe", "score"]

CSV = GOAL_USE_CSV
COLUMNS = ("step", "goal_shift", "n_episodes", "n_touched", "true_target", "shown_target", "true_share",
           "true_share_ci_low", "true_share_ci_high", "shown_share", "goal_use", "value_before_target",
           "value_before_wrong", "value_gap")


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


def score(step: int, n_goals: int, true_pass: Sequence[Episode], shifted_pass: Sequence[Episode],
          last_values: tuple[Sequence[float], Sequence[float]] | None = None) -> list[dict[str, Any]]:
    """The two rows of one checkpoint: the pass with the true goal (``goal_shift`` 0, carrying ``goal_use``) and
    the pass with the goal shifted by one (``goal_shift`` 1). Each episode is scored by the object its last
    ``info["touched"]`` names against its true goal (``goal_index`` at its first step).

    :param last_values: per pass, the critic's ``V`` at each episode's last observation (the value columns stay
        empty without them)."""
    values = last_values or (None, None)
    true_row = _pass_row(step, 0, n_goals, true_pass, values[0])
    shifted_row = _pass_row(step, 1, n_goals, shifted_pass, values[1])
    if true_row["true_share"] is not None and shifted_row["true_share"] is not None:
        true_row["goal_use"] = round(true_row["true_share"] - shifted_row["true_share"], 6)
    return [true_row, shifted_row]


def _mean(values: Sequence[float]) -> float | None:
    return round(float(np.mean(values)), 6) if len(values) else None


def _value_columns(played: Sequence[Episode], last_values: Sequence[float] | None) -> dict[str, Any]:
    if last_values is None:
        return dict.fromkeys(("value_before_target", "value_before_wrong", "value_gap"))
    if len(last_values) != len(played):
        raise ValueError(f"last_values has {len(last_values)} values for {len(played)} episodes")
    before: dict[bool, list[float]] = {True: [], False: []}
    for episode, value in zip(played, last_values, strict=True):
        kind = int(episode.end_info.get("touched", -1))
        if kind >= 0:
            before[kind == episode.goal_index[0]].append(float(value))
    target, wrong = _mean(before[True]), _mean(before[False])
    gap = round(target - wrong, 6) if target is not None and wrong is not None else None
    return {"value_before_target": target, "value_before_wrong": wrong, "value_gap": gap}


def last_step_values(agent: Any, played: Sequence[Episode]) -> list[float]:
    """The critic's ``V`` at each episode's last observation (the one whose action touched or timed out), replayed
    over the episodes' stored observations."""
    trajectory = Trajectory.from_episodes(played)
    if trajectory.obs is None:
        raise ValueError("last_step_values needs episodes played with keep_obs=True")
    values = critic_values(agent, trajectory.obs, trajectory.episode_starts)
    return [float(v) for v in values[np.cumsum(trajectory.lengths) - 1]]


def _pass_row(step: int, shift: int, n_goals: int, played: Sequence[Episode],
              last_values: Sequence[float] | None = None) -> dict[str, Any]:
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
            "shown_share": round(shown_target / len(hits), 6) if hits else None, "goal_use": None,
            **_value_columns(played, last_values)}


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
            has_critic = isinstance(agent, Agent)  # an external agent brings a policy only
            passes = [play_episodes(agent, env, episodes, seed, keep_obs=has_critic) for env in envs]
            values = (last_step_values(agent, passes[0]), last_step_values(agent, passes[1])) if has_critic else None
            rows += score(agent.step, envs[0].n_goals, *passes, last_values=values)
    finally:
        for env in envs:
            env.close()
    atomic_write_csv(run.probe_dir / CSV, rows, COLUMNS)
    plot(run.probe_dir / "goal_use.png", run, rows, envs[0].n_goals)
    return rows


def plot(path: Path, run: ProbeRun, rows: Sequence[dict[str, Any]], n_goals: int) -> Path:
    """Left: the true-target share of the touches per checkpoint, true and shifted goal, with their exact 95 %
    intervals, and the share of episodes that touched anything. Right (runs with a critic): the critic's ``V``
    before a target touch and before a wrong one, true goal shown."""
    with_values = any(r.get("value_gap") is not None for r in rows)
    fig, axes = plt.subplots(1, 2 if with_values else 1, figsize=(10.4 if with_values else 6.4, 3.6), squeeze=False)
    ax = axes[0][0]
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
    if with_values:
        ax = axes[0][1]
        for key, label, colour in (("value_before_target", "before a target touch", "tab:green"),
                                   ("value_before_wrong", "before a wrong touch", "tab:red")):
            mine = [r for r in touching if r.get(key) is not None]
            ax.plot([r["step"] for r in mine], [r[key] for r in mine], marker="o", markersize=3, color=colour,
                    label=label)
        mark_transitions(ax, run.transitions(), "black")
        ax.set_xlabel("env steps (checkpoint)")
        ax.set_ylabel("critic V at the last observation", fontsize=8)
        ax.set_title("the critic's view (true goal shown): apart if it knows the target", fontsize=8)
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return save_figure(fig, path)
