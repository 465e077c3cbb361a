"""``actions``: the paper's action-frequency analysis.

For every checkpoint, ``episodes`` (default 3) rollout episodes from the env seeded once with ``seed``, actions
sampled from π; ``f_a = (1/n) Σ_i (1/T_i) Σ_t 1[a_t^i = a]`` (:func:`tolman.probes.metrics.action_frequency`).
Every checkpoint sees the same seeds, so the episodes differ only by the policy.

Writes ``probes/action_frequency.csv`` (``step, action, name, frequency``) and ``action_frequency.png`` (stacked).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tolman.agents.rundir.files import atomic_write_csv
from tolman.maze_env import TolmanEnv
from tolman.probes.defaults import ACTIONS_CSV
from tolman.probes.loader import ProbeRun, as_run
from tolman.probes.metrics import action_frequency
from tolman.probes.plots import colours, mark_transitions, plt, save_figure
from tolman.probes.trajectory import play_episodes
from tolman.validation import positive_int

__all__ = ["COLUMNS", "CSV", "action_frequencies", "action_names", "probe"]

COLUMNS = ("step", "action", "name", "frequency", "n_episodes")
#: The table this probe writes into ``RUN_DIR/probes/``.
CSV = ACTIONS_CSV
#: Action meanings of every tolman maze (README: 0 forward, 1 turn left, 2 turn right).
TOLMAN_ACTIONS = ("forward", "left", "right")


def action_names(env: Any) -> list[str]:
    n = int(env.action_space.n)
    if isinstance(env.unwrapped, TolmanEnv) and n == len(TOLMAN_ACTIONS):
        return list(TOLMAN_ACTIONS)
    return [f"action {a}" for a in range(n)]


def probe(run: ProbeRun | str | Path, checkpoints: str = "all", *, episodes: int = 3, seed: int = 0,
          split: str = "train", progress: bool = True) -> list[dict[str, Any]]:
    """``tolman probe actions RUN_DIR --checkpoints CHECKPOINTS`` on one run (a :class:`ProbeRun` or a RUN_DIR),
    the other options at their defaults unless given: the rows, written with the plot into ``RUN_DIR/probes``."""
    run = as_run(run)
    return action_frequencies(run, run.select(checkpoints), episodes=episodes, seed=seed, split=split,
                              progress=progress)


def action_frequencies(run: ProbeRun, steps: Sequence[int], *, episodes: int = 3, seed: int = 0,
                       split: str = "train", progress: bool = True) -> list[dict[str, Any]]:
    """Rows per (checkpoint, action), written with the plot into ``RUN_DIR/probes``."""
    positive_int("--episodes", episodes)
    env = run.make_env(split)
    try:
        names = action_names(env)
        rows = []
        for agent in run.iter_load(steps, "actions", progress):
            played = play_episodes(agent, env, episodes, seed, keep_obs=False)
            freq = action_frequency([e.actions for e in played], len(names))
            rows += [{"step": agent.step, "action": a, "name": names[a], "frequency": round(float(f), 6),
                      "n_episodes": episodes} for a, f in enumerate(freq)]
    finally:
        env.close()
    atomic_write_csv(run.probe_dir / CSV, rows, COLUMNS)
    plot_stacked(run.probe_dir / "action_frequency.png", run, rows)
    return rows


def _table(rows: list[dict[str, Any]]) -> tuple[list[int], list[str], np.ndarray]:
    steps = sorted({r["step"] for r in rows})
    names = [n for _, n in sorted({(r["action"], r["name"]) for r in rows})]
    freq = np.zeros((len(names), len(steps)))
    for r in rows:
        freq[r["action"], steps.index(r["step"])] = r["frequency"]
    return steps, names, freq


def plot_stacked(path: Path, run: ProbeRun, rows: list[dict[str, Any]]) -> Path:
    steps, names, freq = _table(rows)
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.stackplot(steps, freq, labels=names, colors=colours()[: len(names)], alpha=0.85)
    mark_transitions(ax, run.transitions(), "black")
    ax.set_xlabel("env steps (checkpoint)")
    ax.set_ylabel("f_a")
    ax.set_ylim(0, 1)
    ax.set_title(f"{run.label}: action frequency, {rows[0]['n_episodes']} episodes per checkpoint", fontsize=10)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_comparison(path: Path, results: Sequence[tuple[ProbeRun, list[dict[str, Any]]]]) -> Path:
    """One panel per action, one line per run."""
    names = _table(results[0][1])[1]
    fig, axes = plt.subplots(1, len(names), figsize=(3.4 * len(names), 3.3), sharey=True)
    axes = np.atleast_1d(axes)
    for (run, rows), colour in zip(results, colours(), strict=False):
        steps, _, freq = _table(rows)
        for a, ax in enumerate(axes):
            ax.plot(steps, freq[a], marker="o", markersize=3, color=colour, label=run.label)
            mark_transitions(ax, run.transitions(), colour, f"{run.label}: switch")
    for a, ax in enumerate(axes):
        ax.set_title(f"f_{names[a]}", fontsize=10)
        ax.set_xlabel("env steps")
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("action frequency")
    # outside the panels, below them: inside, it covered a run's line
    handles, labels = axes[-1].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=6, loc="lower center", ncol=min(len(labels), 4), frameon=False)
    fig.tight_layout(rect=(0, 0.06 + 0.04 * ((len(labels) - 1) // 4), 1, 1))
    return save_figure(fig, path)
