"""``landscape``: the paper's Cross-Density Visualizer (after Li et al. 2018): the PPO loss on a plane through θ.

``L(θ + αx + βy)`` on a ``resolution × resolution`` grid of α, β over ``[−span, span]`` (default 11 × 11 over
[−10, 10], the paper's range), for every chosen checkpoint θ. ``x``, ``y`` are Gaussian, filter-normalised,
orthogonal directions (:mod:`tolman.probes.directions`), drawn once with ``seed`` against the reference checkpoint
and saved (``probes/landscape_directions.pt``), then reused for every checkpoint. ``L`` is RecurrentPPO's clipped
objective on the frozen probe batch (:mod:`tolman.probes.ppo_loss`), collected by the reference checkpoint.

Scale: a filter-normalised direction has, row by row, the norm of the weights, so ``|α| = 1`` already moves each
filter by its own size. The paper's ±10 came with unit-length directions; ``--span 1`` gives Li et al.'s view.

* single run: the reference is the run's newest valid checkpoint;
* ``--pair RUN_A RUN_B``: two runs that branch from a common checkpoint (e.g. S2D and Only Sparse with one seed).
  The reference is the newest checkpoint both runs hold *with identical parameters*; the batch and the directions
  are made there, so both runs' checkpoints from then on are measured in the same parameter directions on the same
  data.

Writes ``probes/landscape.npz`` (``alphas``, ``betas``, ``steps``, one ``(steps, α, β)`` array per loss term, and
``meta``), ``landscape_surface.png`` (3-D) and ``landscape_contour.png``; in pair mode ``landscape_pair.npz`` and
the PNGs per run, and the cross-density overlay into ``--out``.
"""

from __future__ import annotations

import io
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from tolman.atomic import write_bytes_atomic
from tolman.probes.directions import (
    Directions,
    ParameterSpace,
    load_directions,
    parameters,
    random_directions,
    save_directions,
)
from tolman.probes.loader import Agent, ProbeRun
from tolman.probes.plots import panel_title, plt, save_figure
from tolman.probes.ppo_loss import DEFAULT_BATCH, TERMS, BatchLoss, BatchSettings, frozen_batch

__all__ = ["LandscapeResult", "landscape", "landscape_pair", "shared_checkpoint", "surface"]

#: At most this many checkpoints are drawn per figure (evenly spaced, first and last included).
MAX_PANELS = 6
#: Filled contours and 3-D surfaces make heavy PNGs: a lower resolution keeps each under 200 KB.
DPI = 72


@dataclass
class LandscapeResult:
    """Loss surfaces ``surfaces[term]`` of shape ``(len(steps), len(alphas), len(betas))``."""

    run: ProbeRun
    steps: list[int]
    alphas: np.ndarray
    betas: np.ndarray
    surfaces: dict[str, np.ndarray]
    term: str
    meta: dict[str, Any] = field(default_factory=dict)

    def save(self, path: Path) -> Path:
        buffer = io.BytesIO()
        np.savez_compressed(buffer, alphas=self.alphas, betas=self.betas, steps=np.array(self.steps),
                            meta=np.array(json.dumps(self.meta)), **self.surfaces)
        return write_bytes_atomic(path, buffer.getvalue())


def grid(resolution: int, span: float) -> np.ndarray:
    if resolution < 2 or not span > 0:
        raise ValueError(f"--resolution must be >= 2 and --span > 0, got {resolution} and {span}")
    return np.linspace(-span, span, resolution)


def surface(agent: Agent, loss_fn: BatchLoss, x: Directions, y: Directions, alphas: np.ndarray, betas: np.ndarray,
            progress: bool = False) -> dict[str, np.ndarray]:
    """Every loss term at ``θ + αx + βy`` for the grid, on a private copy of the agent's policy."""
    space = ParameterSpace(agent.model.policy)
    base = parameters(agent.model.policy)
    out = {t: np.zeros((len(alphas), len(betas))) for t in TERMS}
    points = [(i, j) for i in range(len(alphas)) for j in range(len(betas))]
    with torch.no_grad():
        for i, j in tqdm(points, desc=f"grid step {agent.step}", unit="pt", disable=not progress, leave=False):
            with space.at(base, (float(alphas[i]), x), (float(betas[j]), y)) as policy:
                values = loss_fn(policy)
            for t in TERMS:
                out[t][i, j] = float(values[t])
    return out


def directions_for(reference: Agent, seed: int, path: Path, explicit: Path | None = None
                   ) -> tuple[Directions, Directions, dict[str, Any]]:
    """``explicit`` if given; else ``path`` when it was drawn for this reference and seed; else new ones saved there."""
    weights = parameters(reference.model.policy)
    if explicit is not None:
        return load_directions(explicit, weights)
    meta = {"seed": seed, "reference_step": reference.step, "reference": str(reference.path)}
    if path.is_file():
        try:
            x, y, stored = load_directions(path, weights)
            if all(stored.get(k) == v for k, v in meta.items()):
                return x, y, stored
        except ValueError:
            pass
    x, y = random_directions(weights, seed)
    save_directions(path, x, y, meta)
    return x, y, meta


def _evaluate(run: ProbeRun, steps: Sequence[int], loss_fn: BatchLoss, x: Directions, y: Directions,
              alphas: np.ndarray, term: str, meta: dict[str, Any], progress: bool) -> LandscapeResult:
    done: list[int] = []
    per_step: list[dict[str, np.ndarray]] = []
    for agent in run.iter_load(steps, "landscape", progress):
        per_step.append(surface(agent, loss_fn, x, y, alphas, alphas, progress))
        done.append(agent.step)
    surfaces = {t: np.stack([s[t] for s in per_step]) for t in TERMS}
    return LandscapeResult(run, done, alphas, alphas.copy(), surfaces, term, meta)


def landscape(run: ProbeRun, steps: Sequence[int], *, resolution: int = 11, span: float = 10.0, seed: int = 0,
              batch: BatchSettings = DEFAULT_BATCH, term: str = "loss", directions: Path | None = None,
              progress: bool = True) -> LandscapeResult:
    """One run's landscapes around each checkpoint of ``steps``; writes the npz and the PNGs."""
    run.require_hidden_states("landscape")
    if term not in TERMS:
        raise ValueError(f"--term must be one of {', '.join(TERMS)}, got {term!r}")
    alphas = grid(resolution, span)
    reference = run.load_newest()
    data = frozen_batch(run, reference, batch)
    loss_fn = BatchLoss(data, reference)
    x, y, dmeta = directions_for(reference, seed, run.probe_dir / "landscape_directions.pt", directions)
    meta = {"term": term, "span": span, "resolution": resolution, "directions": dmeta, "batch": data.meta}
    result = _evaluate(run, steps, loss_fn, x, y, alphas, term, meta, progress)
    result.save(run.probe_dir / "landscape.npz")
    plot_surfaces(run.probe_dir / "landscape_surface.png", result)
    plot_contours(run.probe_dir / "landscape_contour.png", result)
    return result


def _state_hash(agent: Agent) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in agent.model.policy.state_dict().items()}


def shared_checkpoint(run_a: ProbeRun, run_b: ProbeRun) -> int:
    """The newest step at which both runs hold a checkpoint with identical parameters.

    :raises ValueError: different envs, or no such step.
    """
    if run_a.env_spec() != run_b.env_spec():
        raise ValueError(f"--pair: {run_a.name} and {run_b.name} were trained on different envs "
                         f"({run_a.env_spec()} vs {run_b.env_spec()})")
    common = sorted(set(run_a.steps) & set(run_b.steps), reverse=True)
    for step in common:
        a, b = _state_hash(run_a.load(step)), _state_hash(run_b.load(step))
        if a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a):
            return step
    raise ValueError(f"--pair: {run_a.name} and {run_b.name} share no checkpoint with identical parameters "
                     f"(common steps: {sorted(common) or 'none'}); pair runs that branch from one run, e.g. the same "
                     "seed under S2D and Only Sparse with a checkpoint before the switch")


def landscape_pair(run_a: ProbeRun, run_b: ProbeRun, out: Path, *, spec: str = "all", resolution: int = 11,
                   span: float = 10.0, seed: int = 0, batch: BatchSettings = DEFAULT_BATCH, term: str = "loss",
                   progress: bool = True) -> tuple[LandscapeResult, LandscapeResult]:
    """Both runs' landscapes in the directions and on the batch of their shared checkpoint (module docstring)."""
    run_a.require_hidden_states("landscape")
    run_b.require_hidden_states("landscape")
    if term not in TERMS:
        raise ValueError(f"--term must be one of {', '.join(TERMS)}, got {term!r}")
    alphas = grid(resolution, span)
    shared = shared_checkpoint(run_a, run_b)
    reference = run_a.load(shared)
    out = Path(out)
    data = frozen_batch(run_a, reference, batch, out / "landscape_pair_batch.npz")
    loss_fn = BatchLoss(data, reference)
    x, y, dmeta = directions_for(reference, seed, out / "landscape_pair_directions.pt")
    meta = {"term": term, "span": span, "resolution": resolution, "directions": dmeta, "batch": data.meta,
            "pair": [str(run_a.run_dir), str(run_b.run_dir)], "shared_step": shared}
    results = []
    for run in (run_a, run_b):
        steps = [s for s in run.select(spec) if s >= shared]
        result = _evaluate(run, steps or [shared], loss_fn, x, y, alphas, term, meta, progress)
        result.save(run.probe_dir / "landscape_pair.npz")
        plot_surfaces(run.probe_dir / "landscape_pair_surface.png", result)
        plot_contours(run.probe_dir / "landscape_pair_contour.png", result)
        results.append(result)
    plot_pair(out / "landscape_pair_surface.png", out / "landscape_pair_contour.png", results[0], results[1], shared)
    return results[0], results[1]


# ---------------------------------------------------------------------------------------------- figures
def _panels(steps: Sequence[int]) -> list[int]:
    """Indices of at most MAX_PANELS steps, evenly spaced, first and last included."""
    n = len(steps)
    if n <= MAX_PANELS:
        return list(range(n))
    return sorted({round(i * (n - 1) / (MAX_PANELS - 1)) for i in range(MAX_PANELS)})


def _title(result: LandscapeResult) -> str:
    m = result.meta
    return (f"{result.run.label}: PPO {result.term} on a frozen {m['batch']['n_envs']}×{m['batch']['n_steps']}-step "
            f"batch ({m['batch']['reward']} reward), θ+αx+βy, filter-normalised directions")


def _layout(n: int) -> tuple[int, int]:
    """(rows, columns) for ``n`` panels, at most three a row."""
    cols = min(n, 3)
    return (n + cols - 1) // cols, cols


def _levels(*surfaces: np.ndarray) -> np.ndarray:
    """Contour levels over all ``surfaces``: log-spaced when the range spans over two decades (far grid points
    dwarf the basin around θ), else linear."""
    low = min(float(z.min()) for z in surfaces)
    high = max(float(z.max()) for z in surfaces)
    if high <= low:
        return np.linspace(low, low + 1e-9, 3)
    if low > 0 and high / low > 100:
        return np.geomspace(low, high, 16)
    return np.linspace(low, high, 16)


def _contour(fig: Any, ax: Any, alphas: np.ndarray, betas: np.ndarray, z: np.ndarray, levels: np.ndarray) -> None:
    from matplotlib.colors import BoundaryNorm

    norm = BoundaryNorm(levels, plt.get_cmap("viridis").N)
    cs = ax.contourf(alphas, betas, z.T, levels=levels, cmap="viridis", norm=norm)
    ax.contour(alphas, betas, z.T, levels=levels, colors="k", linewidths=0.3)
    ax.plot([0], [0], marker="+", color="red", markersize=8)
    ax.tick_params(labelsize=6)
    bar = fig.colorbar(cs, ax=ax, shrink=0.85, format="%.3g")
    bar.ax.tick_params(labelsize=6)


def plot_surfaces(path: Path, result: LandscapeResult) -> Path:
    idx = _panels(result.steps)
    rows, cols = _layout(len(idx))
    a, b = np.meshgrid(result.alphas, result.betas, indexing="ij")
    fig = plt.figure(figsize=(3.3 * cols, 3.2 * rows + 0.4))
    z = result.surfaces[result.term]
    for k, i in enumerate(idx):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        ax.plot_surface(a, b, z[i], cmap="viridis", linewidth=0, antialiased=True)
        ax.set_title(f"step {result.steps[i]}", fontsize=8)
        ax.set_xlabel("α", fontsize=7)
        ax.set_ylabel("β", fontsize=7)
        ax.tick_params(labelsize=6)
    fig.suptitle(_title(result), fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, DPI)


def plot_contours(path: Path, result: LandscapeResult) -> Path:
    """Contours of each drawn checkpoint on one shared (log-spaced where needed) scale; + marks θ."""
    idx = _panels(result.steps)
    rows, cols = _layout(len(idx))
    z = result.surfaces[result.term]
    levels = _levels(*[z[i] for i in idx])
    fig, axes = plt.subplots(rows, cols, figsize=(3.3 * cols, 2.9 * rows + 0.4), squeeze=False)
    for ax, i in zip(axes.flat, idx, strict=False):
        _contour(fig, ax, result.alphas, result.betas, z[i], levels)
        ax.set_title(f"step {result.steps[i]}", fontsize=8)
        ax.set_xlabel("α", fontsize=7)
        ax.set_ylabel("β", fontsize=7)
    for ax in list(axes.flat)[len(idx):]:
        ax.set_visible(False)
    fig.suptitle(_title(result), fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, DPI)


def plot_pair(surface_path: Path, contour_path: Path, a: LandscapeResult, b: LandscapeResult, shared: int
              ) -> tuple[Path, Path]:
    """The Cross-Density view: both runs' last landscapes on one 3-D axes; contours of shared, A and B."""
    grid_a, grid_b = np.meshgrid(a.alphas, a.betas, indexing="ij")
    za, zb = a.surfaces[a.term][-1], b.surfaces[b.term][-1]
    fig = plt.figure(figsize=(5.6, 4.4))
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    ax.plot_surface(grid_a, grid_b, za, cmap="Blues", alpha=0.75, linewidth=0)
    ax.plot_surface(grid_a, grid_b, zb, cmap="Reds", alpha=0.55, linewidth=0)
    ax.set_xlabel("α")
    ax.set_ylabel("β")
    ax.set_title(f"blue: {a.run.label} @ {a.steps[-1]}\nred: {b.run.label} @ {b.steps[-1]}\n"
                 f"directions and batch of the shared checkpoint, step {shared}", fontsize=8)
    fig.tight_layout()
    save_figure(fig, surface_path, DPI)
    zs = a.surfaces[a.term][a.steps.index(shared)] if shared in a.steps else None
    panels = [(f"shared @ {shared}", zs), (f"{panel_title(a.run.label)} @ {a.steps[-1]}", za),
              (f"{panel_title(b.run.label)} @ {b.steps[-1]}", zb)]
    panels = [(t, z) for t, z in panels if z is not None]
    levels = _levels(*[z for _, z in panels])
    fig, axes = plt.subplots(1, len(panels), figsize=(3.3 * len(panels), 3.0), squeeze=False)
    for axis, (title, z) in zip(axes[0], panels, strict=True):
        _contour(fig, axis, a.alphas, a.betas, z, levels)
        axis.set_title(title, fontsize=7)
    fig.suptitle(f"PPO {a.term}, one colour scale", fontsize=8)
    fig.tight_layout()
    return surface_path, save_figure(fig, contour_path, DPI)


def plot_runs(path: Path, results: Sequence[LandscapeResult]) -> Path:
    """Several runs' landscapes at their last checkpoint, side by side (each in its own directions)."""
    fig = plt.figure(figsize=(3.4 * len(results), 3.4))
    for k, result in enumerate(results):
        a, b = np.meshgrid(result.alphas, result.betas, indexing="ij")
        ax = fig.add_subplot(1, len(results), k + 1, projection="3d")
        ax.plot_surface(a, b, result.surfaces[result.term][-1], cmap="viridis", linewidth=0)
        ax.set_title(f"{panel_title(result.run.label)}\nstep {result.steps[-1]}", fontsize=7)
        ax.set_xlabel("α", fontsize=7)
        ax.set_ylabel("β", fontsize=7)
        ax.tick_params(labelsize=6)
    fig.suptitle(f"PPO {results[0].term} around each run's last checkpoint (frozen batch of its own)", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, DPI)
