"""Directions in parameter space for loss landscapes (Li et al. 2018, "Visualizing the Loss Landscape of Neural
Nets"), written here rather than taken from the ``loss-landscapes`` package, which draws uniform directions and
normalises biases twice (its issues #3 and #4).

* **Gaussian**: every entry ``N(0, 1)`` from a seeded ``torch.Generator``.
* **Filter-normalised**: each *row* (a conv filter ``W[i]``, a linear or LSTM weight row) of a direction is rescaled
  to the norm of the same row of the weights; 1-D parameters (biases) are zeroed, as in Li et al.'s ``biasbn``
  setting.
* **Orthogonal**: the second direction is made orthogonal to the first row by row (Gram–Schmidt within each row,
  then the row is rescaled to the weight row's norm), so it stays filter-normalised *and* ``⟨x, y⟩ = 0`` exactly.
  (A row of a single entry cannot be both; such rows are zero in ``y``.)

The weights whose rows set the scale are those of a reference checkpoint; the saved directions are then reused
unchanged for every checkpoint, so all landscapes of a run (or of a ``--pair``) lie in the same plane directions.
"""

from __future__ import annotations

import copy
import io
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch
from torch import nn

from tolman.atomic import write_bytes_atomic

__all__ = ["Directions", "ParameterSpace", "filter_normalize", "load_directions", "parameters", "random_directions",
           "save_directions"]

Directions = dict[str, torch.Tensor]


def parameters(module: nn.Module) -> dict[str, torch.Tensor]:
    """Named parameters, each once (a shared features extractor appears under one name only)."""
    return {name: p.detach() for name, p in module.named_parameters()}


def _rows(t: torch.Tensor) -> torch.Tensor:
    return t.reshape(t.shape[0], -1)


def filter_normalize(direction: Directions, weights: dict[str, torch.Tensor]) -> Directions:
    """Each row of every ≥2-D direction rescaled to its weight row's norm; 1-D directions zeroed."""
    out = {}
    for name, d in direction.items():
        w = weights[name]
        if w.dim() <= 1:
            out[name] = torch.zeros_like(w)
            continue
        rows = _rows(d)
        norms = _rows(w).norm(dim=1, keepdim=True)
        scale = norms / rows.norm(dim=1, keepdim=True).clamp_min(1e-12)
        out[name] = (rows * scale).reshape(w.shape)
    return out


def random_directions(weights: dict[str, torch.Tensor], seed: int) -> tuple[Directions, Directions]:
    """Two Gaussian, filter-normalised, mutually orthogonal directions for ``weights`` (see the module docstring)."""
    generator = torch.Generator().manual_seed(int(seed))
    raw_x = {n: torch.randn(w.shape, generator=generator, dtype=torch.float64) for n, w in weights.items()}
    raw_y = {n: torch.randn(w.shape, generator=generator, dtype=torch.float64) for n, w in weights.items()}
    w64 = {n: w.to(torch.float64) for n, w in weights.items()}
    x = filter_normalize(raw_x, w64)
    y: Directions = {}
    for name, w in w64.items():
        if w.dim() <= 1:
            y[name] = torch.zeros_like(w)
            continue
        xr, yr = _rows(x[name]), _rows(raw_y[name])
        xx = (xr * xr).sum(dim=1, keepdim=True)
        yr = yr - (yr * xr).sum(dim=1, keepdim=True) / xx.clamp_min(1e-300) * xr
        if xr.shape[1] == 1:
            yr = torch.zeros_like(yr)
        y[name] = yr.reshape(w.shape)
    y = filter_normalize(y, w64)  # a zero row stays zero
    dtype = {n: w.dtype for n, w in weights.items()}
    return ({n: t.to(dtype[n]) for n, t in x.items()}, {n: t.to(dtype[n]) for n, t in y.items()})


def save_directions(path: Path, x: Directions, y: Directions, meta: dict[str, Any]) -> Path:
    buffer = io.BytesIO()
    torch.save({"x": x, "y": y, "meta": meta}, buffer)
    return write_bytes_atomic(path, buffer.getvalue())


def load_directions(path: Path, weights: dict[str, torch.Tensor]) -> tuple[Directions, Directions, dict[str, Any]]:
    """:raises ValueError: unreadable, or the parameter names/shapes differ from ``weights``."""
    try:
        data = torch.load(Path(path), weights_only=True)
        x, y, meta = data["x"], data["y"], data["meta"]
    except Exception as exc:  # torch raises many types for a bad file
        raise ValueError(f"--directions: cannot read {path} ({type(exc).__name__}: {exc})") from None
    shapes = {n: tuple(w.shape) for n, w in weights.items()}
    if {n: tuple(t.shape) for n, t in x.items()} != shapes or {n: tuple(t.shape) for n, t in y.items()} != shapes:
        raise ValueError(f"--directions: {path} was made for a network with other parameters")
    return x, y, meta


class ParameterSpace:
    """A private copy of a policy whose parameters are set to ``θ + Σ c_k d_k``; the original is never touched."""

    def __init__(self, policy: nn.Module) -> None:
        self.module = copy.deepcopy(policy)
        self.module.eval()  # no dropout or batch-norm updates while the loss is measured
        self._params = dict(self.module.named_parameters())

    def set(self, base: dict[str, torch.Tensor], *terms: tuple[float, Directions]) -> None:
        with torch.no_grad():
            for name, p in self._params.items():
                value = base[name].clone()
                for coef, direction in terms:
                    if coef:
                        value += coef * direction[name]
                p.copy_(value)

    @contextmanager
    def at(self, base: dict[str, torch.Tensor], *terms: tuple[float, Directions]) -> Iterator[nn.Module]:
        self.set(base, *terms)
        yield self.module
