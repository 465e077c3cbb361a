"""``sharpness``: the paper's SAM-style sharpness of every checkpoint (Foret et al. 2021; ρ = 0.02, p = q = 2).

``max_{‖ε‖₂ ≤ ρ} L(θ+ε) − L(θ)`` with the first-order maximiser ``ε̂ = ρ·∇L/‖∇L‖₂`` over all policy parameters,
``L`` the PPO loss on the same frozen probe batch as ``landscape`` (:mod:`tolman.probes.ppo_loss`). Lower is a
wider minimum. Writes ``probes/sharpness.csv`` (``step, sharpness, loss`` and the perturbed loss, the gradient
norm, ρ and the term) and ``sharpness.png``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tolman.agents.rundir.files import atomic_write_csv
from tolman.probes.defaults import RHO, SHARPNESS_CSV
from tolman.probes.loader import ProbeRun, as_run
from tolman.probes.plots import colours, mark_transitions, plt, save_figure
from tolman.probes.ppo_loss import DEFAULT_BATCH, TERMS, BatchLoss, BatchSettings, frozen_batch, sharpness

__all__ = ["COLUMNS", "CSV", "RHO", "probe", "sharpness_rows"]

COLUMNS = ("step", "sharpness", "loss", "loss_perturbed", "grad_norm", "rho", "term")
#: The table this probe writes into ``RUN_DIR/probes/``.
CSV = SHARPNESS_CSV


def probe(run: ProbeRun | str | Path, checkpoints: str = "all", *, rho: float = RHO,
          batch: BatchSettings = DEFAULT_BATCH, term: str = "loss", progress: bool = True) -> list[dict[str, Any]]:
    """``tolman probe sharpness RUN_DIR --checkpoints CHECKPOINTS`` on one run (a :class:`ProbeRun` or a RUN_DIR),
    the other options at their defaults unless given: the rows, written with the plot into ``RUN_DIR/probes``."""
    run = as_run(run)
    return sharpness_rows(run, run.select(checkpoints), rho=rho, batch=batch, term=term, progress=progress)


def sharpness_rows(run: ProbeRun, steps: Sequence[int], *, rho: float = RHO, batch: BatchSettings = DEFAULT_BATCH,
                   term: str = "loss", progress: bool = True) -> list[dict[str, Any]]:
    """One row per loadable checkpoint; writes the CSV and the plot into ``RUN_DIR/probes``."""
    run.require_hidden_states("sharpness")
    if term not in TERMS:
        raise ValueError(f"--term must be one of {', '.join(TERMS)}, got {term!r}")
    if not rho >= 0:
        raise ValueError(f"--rho must be >= 0, got {rho!r}")
    reference = run.load_newest()
    loss_fn = BatchLoss(frozen_batch(run, reference, batch), reference)
    rows = []
    for agent in run.iter_load(steps, "sharpness", progress):
        s = sharpness(agent.model.policy, loss_fn, rho, term)
        rows.append({"step": agent.step, **{k: round(v, 8) for k, v in s.items()}, "rho": rho, "term": term})
    atomic_write_csv(run.probe_dir / CSV, rows, COLUMNS)
    plot(run.probe_dir / "sharpness.png", [(run, rows)])
    return rows


def plot(path: Path, results: Sequence[tuple[ProbeRun, list[dict[str, Any]]]]) -> Path:
    """Sharpness (left) and the loss itself (right) over checkpoints, one line per run."""
    fig, axes = plt.subplots(1, 2, figsize=(9.6, 3.5))
    for (run, rows), colour in zip(results, colours(), strict=False):
        for ax, key in zip(axes, ("sharpness", "loss"), strict=True):
            ax.plot([r["step"] for r in rows], [r[key] for r in rows], marker="o", markersize=3.5, color=colour,
                    label=run.label)
            mark_transitions(ax, run.transitions(), colour)
    rho, term = results[0][1][0]["rho"], results[0][1][0]["term"]
    axes[0].set_ylabel(f"max‖ε‖≤{rho} L(θ+ε) − L(θ)")
    axes[1].set_ylabel(f"PPO {term} L(θ)")
    for ax in axes:
        ax.set_xlabel("env steps (checkpoint)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"SAM sharpness (first order, ρ = {rho}) on the frozen probe batch", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)
