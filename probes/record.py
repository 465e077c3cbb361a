"""``record``: fix the trajectory the other probes replay, and draw it.

The trajectory itself is chosen by :func:`tolman.probes.trajectory.record_trajectory`; this module writes it
(``probes/trajectory.npz``) with a picture (``probes/trajectory.png``): each episode's path on the env's
top-down map, drawn at that very episode (the env is re-seeded and reset to it, so goal and objects are the
episode's), next to the first egocentric frame the agent saw.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tolman.probes.loader import ProbeRun
from tolman.probes.plots import plt, save_figure
from tolman.probes.trajectory import Trajectory, check_compatible, record_trajectory

__all__ = ["MAX_EPISODE_PANELS", "plot_trajectory", "record", "trajectory_for"]

MAX_EPISODE_PANELS = 3


def _frame(obs: Any) -> np.ndarray:
    image = obs["image"] if isinstance(obs, dict) else obs
    image = np.asarray(image)
    return image[..., :3] if image.shape[-1] >= 3 else image[..., 0]


def _episode_maps(run: ProbeRun, traj: Trajectory) -> list[np.ndarray] | None:
    """Top-down maps of the first episodes, each drawn at its own reset; None for envs without ``top_down``."""
    split = traj.meta.get("split", "train")
    indices = traj.meta.get("episode_indices")
    seed = traj.meta.get("seed")
    env = run.make_env(split)
    try:
        if not hasattr(env.unwrapped, "top_down") or indices is None or seed is None:
            return None
        maps = []
        env.reset(seed=int(seed))
        played = 0
        for k, index in enumerate(indices[:MAX_EPISODE_PANELS]):
            while played < index:  # the env is seeded once; episode i is the i-th reset after it
                env.reset()
                played += 1
            s = traj.episode_slice(k)
            track = np.vstack([traj.positions[s], traj.end_positions[k][None]])
            maps.append(env.unwrapped.top_down(16, trajectory=track))
        return maps
    finally:
        env.close()


def plot_trajectory(run: ProbeRun, traj: Trajectory, path: Path) -> Path:
    maps = _episode_maps(run, traj) or []
    n = len(maps) + (traj.obs is not None)
    fig, axes = plt.subplots(1, max(n, 1), figsize=(3.2 * max(n, 1), 3.2), squeeze=False)
    k = 0
    for k, image in enumerate(maps):
        ok = "success" if traj.success[k] else "no success"
        axes[0][k].imshow(image)
        axes[0][k].set_title(f"episode {k}: {traj.lengths[k]} steps, {ok}, goal {traj.episode_goals()[k]}",
                             fontsize=7)
    if traj.obs is not None:
        first = traj.obs["image"][0] if isinstance(traj.obs, dict) else traj.obs[0]
        ax = axes[0][len(maps)]
        ax.imshow(_frame(first), interpolation="nearest")
        ax.set_title("first egocentric frame", fontsize=7)
    for ax in axes[0]:
        ax.set_xticks([])
        ax.set_yticks([])
    note = f"  [{traj.meta['fallback']}]" if traj.meta.get("fallback") else ""
    fig.suptitle(f"{run.label}: trajectory of step {traj.meta.get('checkpoint_step')}, seed {traj.meta.get('seed')}"
                 f"{note}", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def record(run: ProbeRun, *, seed: int = 0, episodes: int = 1, steps_range: tuple[int, int] | None = None,
           max_episodes: int = 100, split: str = "train", progress: bool = True) -> Trajectory:
    """Record, write ``probes/trajectory.npz`` and its picture; returns the trajectory."""
    traj = record_trajectory(run, seed=seed, episodes=episodes, steps_range=steps_range, max_episodes=max_episodes,
                             split=split, progress=progress)
    traj.save(run.probe_dir / "trajectory.npz")
    plot_trajectory(run, traj, run.probe_dir / "trajectory.png")
    return traj


def trajectory_for(run: ProbeRun, path: Path | None = None, *, seed: int = 0, progress: bool = True) -> Trajectory:
    """``path`` if given, else ``RUN_DIR/probes/trajectory.npz``, recorded with the defaults when absent."""
    if path is not None:
        traj = Trajectory.load(path)
    elif (run.probe_dir / "trajectory.npz").is_file():
        traj = Trajectory.load(run.probe_dir / "trajectory.npz")
    else:
        traj = record(run, seed=seed, progress=progress)
        print(f"recorded {run.probe_dir / 'trajectory.npz'} ({traj.n_steps} steps, {traj.n_episodes} episode(s))")
    check_compatible(traj, run)
    return traj
