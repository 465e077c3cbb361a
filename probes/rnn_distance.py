"""``rnn-distance``: the paper's "Measuring Mean Distance Between RNN Features".

For every checkpoint, replay the fixed trajectory (``probes/trajectory.npz``) with ``episode_start`` handled as in
training, collect the actor LSTM's hidden states ``h_t`` (and cell states ``c_t``), and take the mean pairwise
ℓ2 distance of the ``h_t`` (of the last LSTM layer: what the policy head reads).

Writes ``probes/rnn_distance.csv`` (``step, mean_distance``), ``rnn_distance.meta.json`` (the trajectory's
provenance, a fallback included), ``rnn_states.npz`` (``h_<step>``, ``c_<step>``: ``(T, layers, hidden)``) and
``rnn_distance.png``.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tolman.agents.rundir.files import atomic_write_csv, atomic_write_json
from tolman.atomic import write_bytes_atomic
from tolman.probes.defaults import RNN_DISTANCE_CSV
from tolman.probes.loader import ProbeRun, as_run
from tolman.probes.metrics import mean_pairwise_distance
from tolman.probes.plots import Series, curve_figure
from tolman.probes.record import trajectory_for
from tolman.probes.replay import actor_states
from tolman.probes.trajectory import Trajectory

__all__ = ["COLUMNS", "CSV", "probe", "rnn_distance", "rnn_distance_rows"]

COLUMNS = ("step", "mean_distance", "n_steps")
#: The table this probe writes into ``RUN_DIR/probes/``.
CSV = RNN_DISTANCE_CSV


def probe(run: ProbeRun | str | Path, checkpoints: str = "all", *, trajectory: Trajectory | Path | None = None,
          seed: int = 0, keep_states: bool = True, progress: bool = True) -> list[dict[str, Any]]:
    """``tolman probe rnn-distance RUN_DIR --checkpoints CHECKPOINTS`` on one run (a :class:`ProbeRun` or a
    RUN_DIR), the other options at their defaults unless given: the rows, written with the other files.

    :param trajectory: the trajectory to replay (as is: the caller has checked it fits), a ``trajectory.npz``, or
        None: ``RUN_DIR/probes/trajectory.npz``, recorded with ``seed`` when absent.
    """
    run = as_run(run)
    run.require_hidden_states("rnn-distance")
    if not isinstance(trajectory, Trajectory):
        trajectory = trajectory_for(run, trajectory, seed=seed, progress=progress)
    return rnn_distance(run, trajectory, run.select(checkpoints), progress=progress, keep_states=keep_states)


def rnn_distance_rows(run: ProbeRun, trajectory: Trajectory, steps: Sequence[int], *, progress: bool = True,
                      keep_states: bool = True) -> tuple[list[dict[str, Any]], dict[str, np.ndarray]]:
    """Rows ``step, mean_distance, n_steps`` per loadable checkpoint, and the states ``h_<step>``/``c_<step>``."""
    run.require_hidden_states("rnn-distance")
    if trajectory.obs is None or trajectory.n_steps < 2:
        raise ValueError("--trajectory: rnn-distance needs a trajectory of at least 2 steps with observations")
    rows, states = [], {}
    for agent in run.iter_load(steps, "rnn-distance", progress):
        h, c = actor_states(agent, trajectory.obs, trajectory.episode_starts)
        rows.append({"step": agent.step, "mean_distance": round(mean_pairwise_distance(h[:, -1]), 6),
                     "n_steps": trajectory.n_steps})
        if keep_states:
            states[f"h_{agent.step}"] = h.numpy()
            states[f"c_{agent.step}"] = c.numpy()
    return rows, states


def rnn_distance(run: ProbeRun, trajectory: Trajectory, steps: Sequence[int], *, progress: bool = True,
                 keep_states: bool = True) -> list[dict[str, Any]]:
    """Run the probe on ``run`` and write its files (see the module docstring)."""
    rows, states = rnn_distance_rows(run, trajectory, steps, progress=progress, keep_states=keep_states)
    out = run.probe_dir
    atomic_write_csv(out / CSV, rows, COLUMNS)
    atomic_write_json(out / "rnn_distance.meta.json", {"trajectory": trajectory.meta,
                                                       "trajectory_steps": trajectory.n_steps,
                                                       "trajectory_success": trajectory.success.tolist()})
    if states:
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **states)
        write_bytes_atomic(out / "rnn_states.npz", buffer.getvalue())
    plot(run.probe_dir / "rnn_distance.png", [(run, rows)], trajectory)
    return rows


def plot(path: Path, results: Sequence[tuple[ProbeRun, list[dict[str, Any]]]], trajectory: Trajectory) -> Path:
    series = [Series(r.label, [row["step"] for row in rows], [row["mean_distance"] for row in rows], r.transitions())
              for r, rows in results]
    note = " (fallback: no success)" if trajectory.meta.get("fallback") else ""
    return curve_figure(series, "mean pairwise ‖h_t − h_t'‖₂",
                        f"RNN feature distance over a fixed {trajectory.n_steps}-step trajectory{note}", path)
