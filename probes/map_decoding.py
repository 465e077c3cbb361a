"""``map-decoding``: can the agent's position and goal be read linearly from its hidden state?

A fixed set of ``episodes`` episodes (default 40) is played once by the run's newest valid checkpoint (actions
sampled, env seeded once with ``seed``) and stored (``probes/decoding_episodes.npz``); every checkpoint replays the
*same* observations, so each row decodes the same states. For each checkpoint the actor LSTM's ``h_t`` (last
layer) is regressed onto ``info["agent_pos"]`` (R², mean of x and y) and onto ``info["goal_index"]`` (accuracy,
ridge on one-hot targets) by a linear ridge probe cross-validated over held-out *episodes*
(:func:`tolman.probes.metrics.decode`), as Memory Maze's probe benchmarks decode from a frozen agent.

The reference row, step 0, is a freshly initialised network of the same architecture (torch seeded with the
run's seed): what the architecture gives before any learning.

Writes ``probes/map_decoding.csv`` (``step, r2_position, goal_accuracy, n_samples`` and the chance level, episode
count, network) and ``map_decoding.png``.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from tolman.agents.rundir.files import atomic_write_csv
from tolman.probes.defaults import MAP_DECODING_CSV
from tolman.probes.loader import Agent, ProbeRun, as_run
from tolman.probes.metrics import decode
from tolman.probes.plots import colours, mark_transitions, plt, save_figure
from tolman.probes.replay import actor_states
from tolman.probes.trajectory import Trajectory, check_compatible, play_episodes

__all__ = ["COLUMNS", "CSV", "decoding_dataset", "map_decoding", "probe", "random_init_agent"]

COLUMNS = ("step", "r2_position", "goal_accuracy", "n_samples", "goal_chance", "n_episodes", "network")
#: The table this probe writes into ``RUN_DIR/probes/``.
CSV = MAP_DECODING_CSV


def probe(run: ProbeRun | str | Path, checkpoints: str = "all", *, dataset: Trajectory | None = None,
          episodes: int = 40, seed: int = 0, split: str = "train", folds: int = 5,
          progress: bool = True) -> list[dict[str, Any]]:
    """``tolman probe map-decoding RUN_DIR --checkpoints CHECKPOINTS`` on one run (a :class:`ProbeRun` or a
    RUN_DIR), the other options at their defaults unless given: the rows, written with the plot.

    :param dataset: the episodes to decode (another run's, for a comparison), or None: this run's
        :func:`decoding_dataset` (``episodes``, ``seed``, ``split``).
    """
    run = as_run(run)
    run.require_hidden_states("map-decoding")
    if dataset is None:
        dataset = decoding_dataset(run, episodes=episodes, seed=seed, split=split, progress=progress)
    check_compatible(dataset, run)
    return map_decoding(run, dataset, run.select(checkpoints), folds=folds, seed=seed, progress=progress)


def decoding_dataset(run: ProbeRun, *, episodes: int = 40, seed: int = 0, split: str = "train",
                     progress: bool = True) -> Trajectory:
    """The stored episodes of ``RUN_DIR/probes/decoding_episodes.npz`` when they match the request, else played
    by the newest valid checkpoint and stored."""
    run.require_hidden_states("map-decoding")
    if episodes < 2:
        raise ValueError(f"--episodes must be >= 2 (decoding holds out whole episodes), got {episodes}")
    path = run.probe_dir / "decoding_episodes.npz"
    newest = run.load_newest()
    wanted = {"episodes": episodes, "seed": seed, "split": split, "checkpoint_step": newest.step,
              "run": str(run.run_dir)}
    if path.is_file():
        stored = Trajectory.load(path)
        if all(stored.meta.get(k) == v for k, v in wanted.items()):
            return stored
    env = run.make_env(split)
    try:
        played = play_episodes(newest, env, episodes, seed)
    finally:
        env.close()
    env_id, kwargs = run.env_spec(split)
    data = Trajectory.from_episodes(played, {"kind": "decoding_episodes", **wanted, "env_id": env_id,
                                             "env_kwargs": kwargs})
    data.save(path)
    return data


def random_init_agent(agent: Agent, seed: int) -> Agent:
    """The same architecture as ``agent``'s policy, freshly initialised (torch seeded with ``seed``), step 0."""
    model = agent.model
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        policy = model.policy_class(model.observation_space, model.action_space, model.lr_schedule,
                                    use_sde=model.use_sde, **model.policy_kwargs)
    fresh = copy.copy(model)  # shallow: only .policy differs, the loaded model is not touched
    fresh.policy = policy
    return Agent(step=0, path=agent.path, model=fresh, vecnormalize=None)


def map_decoding(run: ProbeRun, dataset: Trajectory, steps: Sequence[int], *, folds: int = 5, seed: int = 0,
                 progress: bool = True) -> list[dict[str, Any]]:
    """Rows for the random-init reference (step 0) and every loadable checkpoint; writes the CSV and the plot."""
    run.require_hidden_states("map-decoding")
    if dataset.obs is None:
        raise ValueError("map-decoding needs episodes with observations")
    if folds < 2:
        raise ValueError(f"--folds must be >= 2, got {folds}")

    def row(agent: Agent, network: str) -> dict[str, Any]:
        h = actor_states(agent, dataset.obs, dataset.episode_starts)[0][:, -1].numpy()
        d = decode(h, dataset.positions, dataset.goal_index, dataset.episode, folds=folds, seed=seed)
        return {"step": agent.step, "r2_position": round(d.r2_position, 6), "goal_accuracy": round(d.goal_accuracy, 6),
                "n_samples": d.n_samples, "goal_chance": round(d.goal_chance, 6), "n_episodes": d.n_episodes,
                "network": network}

    rows = [row(random_init_agent(run.load_newest(), run.seed), "random init")]
    rows += [row(agent, "checkpoint") for agent in run.iter_load(steps, "map-decoding", progress)]
    atomic_write_csv(run.probe_dir / CSV, rows, COLUMNS)
    plot(run.probe_dir / "map_decoding.png", [(run, rows)])
    return rows


def plot(path: Path, results: Sequence[tuple[ProbeRun, list[dict[str, Any]]]]) -> Path:
    """Two panels, position R² and goal accuracy over checkpoints; step 0 (random init) as an open marker."""
    fig, axes = plt.subplots(1, 2, figsize=(9.6, 3.6))
    for (run, rows), colour in zip(results, colours(), strict=False):
        for ax, key in zip(axes, ("r2_position", "goal_accuracy"), strict=True):
            ax.plot([r["step"] for r in rows], [r[key] for r in rows], color=colour, marker="o", markersize=3.5,
                    label=run.label)
            ax.plot([rows[0]["step"]], [rows[0][key]], marker="o", markersize=8, markerfacecolor="white",
                    color=colour)
            mark_transitions(ax, run.transitions(), colour)
        axes[1].axhline(rows[0]["goal_chance"], color=colour, linestyle=":", linewidth=1.1,
                        label=f"majority class ({rows[0]['goal_chance']:.2f})")
    axes[0].set_ylabel("R² of (x, y), held-out episodes")
    axes[1].set_ylabel("goal accuracy, held-out episodes")
    for ax in axes:
        ax.set_xlabel("env steps (○ step 0 = random init)")
        ax.grid(alpha=0.3)
    axes[1].set_ylim(-0.02, 1.02)
    axes[1].legend(fontsize=7)
    n = results[0][1][0]
    fig.suptitle(f"linear ridge probe from h_t, {n['n_episodes']} episodes / {n['n_samples']} steps, group k-fold",
                 fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)
