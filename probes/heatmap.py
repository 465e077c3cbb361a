"""``heatmap``: where the agent goes, per goal, drawn on the env's top-down map; and Tolman's arm choice.

For each chosen checkpoint, ``episodes`` episodes (default 10, actions sampled from π) on the run's held-out split
by default (the cross maze's all-goal split, so the held-out goal is included; RoomUnseen for RoomSeen):

* **occupancy**: the share of steps spent in each bin (``bins_per_cell`` bins per maze cell and side), per goal,
  binned with the map's own world-to-pixel transform (``top_down_map.to_pixel``);
* **most frequent path**: among each goal's successful episodes, the most common sequence of visited cells
  (ties: the shorter), drawn through cell centres with its count;
* **arm choice** (mazes with a curtained junction, i.e. the cross maze): which goal arm each episode *enters
  first*, per goal. An arm is entered when the agent passes the curtain line between the junction and that arm.
  This is the plus-maze reading of Tolman's place-vs-response experiments: the share of first entries into the
  goal's own arm against the others. ``probes/arm_choice.csv``: ``step, goal, arm, share, n_episodes`` (arm
  ``none``: no arm entered).

Writes ``probes/heatmap/step_<N>.png`` per checkpoint and ``probes/heatmap/occupancy.npz`` (``step_<N>``:
``(goals, rows, cols)``, plus ``goals`` and ``bins_per_cell``).
"""

from __future__ import annotations

import io
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tolman.agents.rundir.files import atomic_write_csv
from tolman.atomic import write_bytes_atomic
from tolman.probes.loader import ProbeRun
from tolman.probes.plots import colours, mark_transitions, panel_title, plt, save_figure
from tolman.probes.trajectory import Episode, play_episodes
from tolman.validation import positive_int

__all__ = ["ARM_COLUMNS", "ArmAxis", "HeatmapResult", "arm_axes", "first_arm", "heatmaps", "most_frequent_path"]

ARM_COLUMNS = ("step", "goal", "arm", "share", "n_episodes")
#: Map resolution of the figures (pixels per maze cell).
PIXELS_PER_CELL = 16


@dataclass(frozen=True)
class ArmAxis:
    """Goal ``goal``'s arm: entered when ``(p − centre)·direction > threshold`` (past its curtain line)."""

    goal: int
    centre: tuple[float, float]
    direction: tuple[float, float]
    threshold: float


def arm_axes(layout: Any) -> list[ArmAxis] | None:
    """The goal arms of a layout whose junction is closed by curtain cells (``C``), else None."""
    curtain = layout.cells("C")
    goals = layout.goal_indices()
    if not curtain or len(goals) < 2:
        return None
    pts = np.array([layout.cell_center(r, c) for r, c in curtain])
    centre = pts.mean(axis=0)
    axes = []
    for g in goals:
        d = np.array(layout.goal_center(g)) - centre
        unit = np.array([np.sign(d[0]), 0.0]) if abs(d[0]) >= abs(d[1]) else np.array([0.0, np.sign(d[1])])
        threshold = float(((pts - centre) @ unit).max())
        axes.append(ArmAxis(g, (float(centre[0]), float(centre[1])), (float(unit[0]), float(unit[1])), threshold))
    return axes


def first_arm(positions: np.ndarray, axes: Sequence[ArmAxis]) -> int | None:
    """The goal whose arm the path ``positions`` ``(T, 2)`` enters first, None if it enters none."""
    for p in np.asarray(positions, dtype=np.float64).reshape(-1, 2):
        for axis in axes:
            if (p[0] - axis.centre[0]) * axis.direction[0] + (p[1] - axis.centre[1]) * axis.direction[1] \
                    > axis.threshold:
                return axis.goal
    return None


def cell_path(layout: Any, positions: np.ndarray) -> tuple[tuple[int, int], ...]:
    """Visited cells in order, consecutive repeats merged."""
    path: list[tuple[int, int]] = []
    for x, y in positions:
        cell = layout.world_to_cell(float(x), float(y))
        if not path or path[-1] != cell:
            path.append(cell)
    return tuple(path)


def most_frequent_path(paths: Sequence[tuple[tuple[int, int], ...]]) -> tuple[tuple[tuple[int, int], ...], int] | None:
    """The most common path (ties: the shorter, then the first seen) and its count; None without paths."""
    if not paths:
        return None
    counts = Counter(paths)
    order = {p: i for i, p in reversed(list(enumerate(paths)))}
    best = min(counts, key=lambda p: (-counts[p], len(p), order[p]))
    return best, counts[best]


def _track(e: Episode) -> np.ndarray:
    return np.vstack([np.array(e.positions).reshape(-1, 2), e.end_position[None]])


@dataclass
class HeatmapResult:
    """One checkpoint: per-goal occupancy ``(goals, rows, cols)``, paths and first-arm counts."""

    step: int
    goals: list[int]
    occupancy: np.ndarray
    paths: dict[int, tuple[tuple[tuple[int, int], ...], int, int] | None]  # goal -> (path, count, n successes)
    arms: dict[int, Counter]  # goal -> Counter of first arms (None = none)
    episodes_per_goal: dict[int, int]


def _occupancy(env: Any, tracks: Sequence[np.ndarray], bins: int) -> np.ndarray:
    layout = env.unwrapped.layout
    grid = np.zeros((layout.height * bins, layout.width * bins))
    total = 0
    for track in tracks:
        cols, rows = env.unwrapped.top_down_map.to_pixel(track[:, 0], track[:, 1], bins)
        r = np.clip(np.floor(rows).astype(int), 0, grid.shape[0] - 1)
        c = np.clip(np.floor(cols).astype(int), 0, grid.shape[1] - 1)
        np.add.at(grid, (r, c), 1.0)
        total += len(track)
    return grid / max(total, 1)


def _checkpoint_result(env: Any, step: int, played: list[Episode], bins: int) -> HeatmapResult:
    layout = env.unwrapped.layout
    axes = arm_axes(layout)
    goals = sorted({e.goal_index[0] for e in played})
    occupancy = np.stack([_occupancy(env, [_track(e) for e in played if e.goal_index[0] == g], bins) for g in goals])
    paths: dict[int, Any] = {}
    arms: dict[int, Counter] = {}
    for g in goals:
        mine = [e for e in played if e.goal_index[0] == g]
        wins = [cell_path(layout, _track(e)) for e in mine if e.success]
        best = most_frequent_path(wins)
        paths[g] = None if best is None else (best[0], best[1], len(wins))
        if axes is not None:
            arms[g] = Counter(first_arm(_track(e), axes) for e in mine)
    return HeatmapResult(step, goals, occupancy, paths, arms,
                         {g: sum(e.goal_index[0] == g for e in played) for g in goals})


def _require_map(env: Any) -> None:
    base = env.unwrapped
    if not (hasattr(base, "top_down_map") and hasattr(base, "layout")):
        raise ValueError(f"heatmap needs a tolman maze env with a top-down map; {env.spec.id if env.spec else env} "
                         "has none")


def heatmaps(run: ProbeRun, steps: Sequence[int], *, episodes: int = 10, seed: int = 0, split: str = "eval",
             bins_per_cell: int = 4, progress: bool = True
             ) -> tuple[list[HeatmapResult], list[dict[str, Any]], np.ndarray]:
    """Play, bin, draw and write (see the module docstring); returns the results, the arm-choice rows and the
    plain map the figures are drawn on."""
    positive_int("--episodes", episodes)
    positive_int("--bins-per-cell", bins_per_cell)
    env = run.make_env(split)
    out = run.probe_dir / "heatmap"
    results: list[HeatmapResult] = []
    try:
        _require_map(env)
        base_map = env.unwrapped.top_down_map.base(PIXELS_PER_CELL)
        for agent in run.iter_load(steps, "heatmap", progress):
            played = play_episodes(agent, env, episodes, seed, keep_obs=False)
            result = _checkpoint_result(env, agent.step, played, bins_per_cell)
            goal_points = {g: np.unique(np.array([e.goal_pos[0] for e in played if e.goal_index[0] == g]), axis=0)
                           for g in result.goals}
            results.append(result)
            draw_checkpoint(out / f"step_{agent.step}.png", env, base_map, result, goal_points,
                            f"{run.label}, step {agent.step}: {episodes} episodes ({split} split)")
        has_arms = arm_axes(env.unwrapped.layout) is not None
    finally:
        env.close()
    buffer = io.BytesIO()
    np.savez_compressed(buffer, goals=np.array(results[-1].goals), bins_per_cell=np.array(bins_per_cell),
                        steps=np.array([r.step for r in results]),
                        **{f"step_{r.step}": r.occupancy for r in results})
    write_bytes_atomic(out / "occupancy.npz", buffer.getvalue())
    rows = arm_rows(results) if has_arms else []
    if has_arms:
        atomic_write_csv(run.probe_dir / "arm_choice.csv", rows, ARM_COLUMNS)
        plot_arm_choice(run.probe_dir / "arm_choice.png", [(run, rows)])
    return results, rows, base_map


def arm_rows(results: Sequence[HeatmapResult]) -> list[dict[str, Any]]:
    rows = []
    for r in results:
        arms_seen = sorted({a for c in r.arms.values() for a in c if a is not None})
        for g in r.goals:
            n = r.episodes_per_goal[g]
            for arm in [*sorted(set(arms_seen) | set(r.goals)), None]:
                rows.append({"step": r.step, "goal": g, "arm": "none" if arm is None else arm,
                             "share": round(r.arms[g][arm] / n, 6), "n_episodes": n})
    return rows


def draw_checkpoint(path: Path, env: Any, base_map: np.ndarray, result: HeatmapResult,
                    goal_points: dict[int, np.ndarray], title: str) -> Path:
    """One panel per goal: occupancy (log colour scale) over the map, the most frequent successful path, and the
    goal point of every episode (a star each: in the rooms the target moves between episodes)."""
    from matplotlib.colors import LogNorm

    tdm = env.unwrapped.top_down_map
    layout = env.unwrapped.layout
    n = len(result.goals)
    height, width = base_map.shape[:2]
    fig, axes = plt.subplots(1, n, figsize=(min(3.2 * n * width / height + 0.6, 12), 3.6), squeeze=False)
    positive = result.occupancy[result.occupancy > 0]
    norm = LogNorm(vmin=max(positive.min(), 1e-4), vmax=positive.max()) if len(positive) else None
    image = None
    for ax, g, occ in zip(axes[0], result.goals, result.occupancy, strict=True):
        ax.imshow(base_map, extent=(0, width, height, 0))
        heat = np.ma.masked_equal(occ, 0.0)
        image = ax.imshow(heat, extent=(0, width, height, 0), cmap="plasma", norm=norm, alpha=0.75,
                          interpolation="nearest")
        info = result.paths.get(g)
        label = f"goal {g} ({result.episodes_per_goal[g]} ep.)"
        if info is not None:
            cells, count, wins = info
            xy = np.array([layout.cell_center(r, c) for r, c in cells])
            cols, rows = tdm.to_pixel(xy[:, 0], xy[:, 1], PIXELS_PER_CELL)
            ax.plot(cols, rows, color="cyan", linewidth=1.6, label=f"most frequent path ({count} of {wins} wins)")
        else:
            label += ", no success"
        gx, gy = tdm.to_pixel(goal_points[g][:, 0], goal_points[g][:, 1], PIXELS_PER_CELL)
        ax.plot(gx, gy, linestyle="none", marker="*", color="lime", markersize=11 if len(gx) == 1 else 7,
                markeredgecolor="black", label="goal point" if len(gx) == 1 else "goal point of each episode")
        if result.arms.get(g):
            total = sum(result.arms[g].values())
            first = result.arms[g][g] / total
            label += f", own arm first {first:.0%}"
        ax.set_title(label, fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.legend(fontsize=6, loc="best")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    if image is not None and norm is not None:
        fig.colorbar(image, ax=list(axes[0]), shrink=0.8, pad=0.02, label="occupancy (share of steps, log)")
    return save_figure(fig, path)


def own_arm_share(rows: Sequence[dict[str, Any]]) -> tuple[list[int], list[float]]:
    """Per step: the share of episodes (over all goals) whose first arm is their goal's."""
    steps = sorted({r["step"] for r in rows})
    shares = []
    for s in steps:
        mine = [r for r in rows if r["step"] == s and str(r["arm"]) == str(r["goal"])]
        total = sum(r["n_episodes"] for r in mine)
        shares.append(sum(r["share"] * r["n_episodes"] for r in mine) / total if total else float("nan"))
    return steps, shares


def plot_arm_choice(path: Path, results: Sequence[tuple[ProbeRun, list[dict[str, Any]]]]) -> Path:
    """Share of episodes that enter their own goal's arm first, over checkpoints, one line per run (and per goal
    for a single run)."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for (run, rows), colour in zip(results, colours(), strict=False):
        steps, shares = own_arm_share(rows)
        ax.plot(steps, shares, marker="o", color=colour, linewidth=2, label=f"{run.label}: all goals")
        if len(results) == 1:
            for g, style in zip(sorted({r["goal"] for r in rows}), (":", "-.", "--", ":"), strict=False):
                mine = [r for r in rows if r["goal"] == g and str(r["arm"]) == str(g)]
                ax.plot([r["step"] for r in mine], [r["share"] for r in mine], linestyle=style, color=colour,
                        alpha=0.7, label=f"goal {g}")
        mark_transitions(ax, run.transitions(), colour)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("env steps (checkpoint)")
    ax.set_ylabel("first arm entered = goal's arm")
    ax.set_title("arm choice (place reading of the plus maze)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_comparison(path: Path, results: Sequence[tuple[ProbeRun, HeatmapResult, np.ndarray]]) -> Path:
    """The last checkpoint's occupancy (all goals pooled) of each run, side by side; ``results`` carries each run's
    base map."""
    from matplotlib.colors import LogNorm

    fig, axes = plt.subplots(1, len(results), figsize=(3.4 * len(results), 3.6), squeeze=False)
    for ax, (run, result, base_map) in zip(axes[0], results, strict=True):
        height, width = base_map.shape[:2]
        weights = np.array([result.episodes_per_goal[g] for g in result.goals], dtype=float)
        pooled = np.tensordot(weights / weights.sum(), result.occupancy, axes=1)
        positive = pooled[pooled > 0]
        ax.imshow(base_map, extent=(0, width, height, 0))
        if len(positive):
            ax.imshow(np.ma.masked_equal(pooled, 0.0), extent=(0, width, height, 0), cmap="plasma",
                      norm=LogNorm(vmin=max(positive.min(), 1e-4), vmax=positive.max()), alpha=0.75,
                      interpolation="nearest")
        ax.set_title(f"{panel_title(run.label)}\nstep {result.step}", fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("occupancy at the last checkpoint", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)
