"""The probes' arithmetic, as small pure functions with known answers (``tests/test_probes_units.py``).

* :func:`mean_pairwise_distance`: the paper's "Measuring Mean Distance Between RNN Features";
* :func:`action_frequency`: the paper's f_a over rollout episodes;
* :func:`decode`: a linear ridge probe, cross-validated over held-out *episodes* (group k-fold, so the
  strong correlation of consecutive steps never leaks from training into test data), for position (R²) and goal
  (accuracy). Ridge is closed-form numpy; the penalty is chosen per outer fold by an inner group k-fold on the
  training episodes only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

__all__ = ["ALPHAS", "Decoding", "action_frequency", "decode", "group_folds", "mean_pairwise_distance",
           "r2_score", "ridge_predict"]

#: Ridge penalties tried (on standardised features).
ALPHAS: tuple[float, ...] = tuple(float(a) for a in np.logspace(-2, 5, 8))


def mean_pairwise_distance(vectors: np.ndarray | torch.Tensor, chunk: int = 1024) -> float:
    """Mean ℓ2 distance ``‖v_i − v_j‖`` over all pairs ``i ≠ j`` of the rows of ``vectors`` (float64)."""
    x = torch.as_tensor(np.asarray(vectors), dtype=torch.float64)
    x = x.reshape(len(x), -1)
    n = len(x)
    if n < 2:
        raise ValueError(f"mean_pairwise_distance needs at least 2 vectors, got {n}")
    total = 0.0
    for start in range(0, n, chunk):
        block = torch.cdist(x[start: start + chunk], x)
        rows = torch.arange(len(block))
        block[rows, rows + start] = 0.0  # exactly 0, not the matmul formula's rounding
        total += float(block.sum())
    return total / (n * (n - 1))


def action_frequency(episodes: Sequence[Sequence[int]], n_actions: int) -> np.ndarray:
    """``f_a = (1/n) Σ_i (1/T_i) Σ_t 1[a_t^i = a]``: each episode's action shares, averaged over episodes."""
    if not episodes or any(len(e) == 0 for e in episodes):
        raise ValueError("action_frequency needs at least one episode and no empty episode")
    shares = [np.bincount(np.asarray(e, dtype=np.int64), minlength=n_actions)[:n_actions] / len(e)
              for e in episodes]
    return np.mean(shares, axis=0)


def group_folds(groups: np.ndarray, k: int, seed: int = 0) -> list[np.ndarray]:
    """``k`` (at most one per group) test-group sets: groups shuffled with ``seed``, dealt round-robin."""
    unique = np.unique(groups)
    if len(unique) < 2:
        raise ValueError(f"cross-validation over episodes needs at least 2 episodes, got {len(unique)}")
    order = np.random.default_rng(seed).permutation(unique)
    k = min(k, len(unique))
    return [order[i::k] for i in range(k)]


def _standardise(train: np.ndarray, *others: np.ndarray) -> list[np.ndarray]:
    mean = train.mean(axis=0)
    std = train.std(axis=0)
    std[std == 0] = 1.0
    return [(a - mean) / std for a in (train, *others)]


def _ridge_solutions(x: np.ndarray, y: np.ndarray, alphas: Sequence[float]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Closed-form ridge ``(W, b)`` for every alpha from one eigendecomposition of the centred Gram matrix
    ``XᵀX`` (``W = V diag(1/(λ+α)) Vᵀ Xᵀy``; the intercept is unpenalised). A D×D ``eigh`` is much cheaper than
    an SVD of the tall N×D design and exact in float64 for standardised features."""
    x_mean, y_mean = x.mean(axis=0), y.mean(axis=0)
    xc = x - x_mean
    eigvals, eigvecs = np.linalg.eigh(xc.T @ xc)
    projected = eigvecs.T @ (xc.T @ (y - y_mean))
    out = []
    for alpha in alphas:
        w = eigvecs @ (projected / np.maximum(eigvals + alpha, 1e-12)[:, None])
        out.append((w, y_mean - x_mean @ w))
    return out


def ridge_predict(x_train: np.ndarray, y_train: np.ndarray, x_test: np.ndarray, groups_train: np.ndarray,
                  alphas: Sequence[float] = ALPHAS, inner_folds: int = 3, seed: int = 0) -> np.ndarray:
    """Ridge predictions for ``x_test``, the penalty chosen by group k-fold on the training data alone."""
    xs_train, xs_test = _standardise(x_train, x_test)
    if len(alphas) > 1 and len(np.unique(groups_train)) >= 2:
        errors = np.zeros(len(alphas))
        for test_groups in group_folds(groups_train, inner_folds, seed + 1):
            test = np.isin(groups_train, test_groups)
            a, b = _standardise(x_train[~test], x_train[test])
            for i, (w, c) in enumerate(_ridge_solutions(a, y_train[~test], alphas)):
                errors[i] += float(((b @ w + c - y_train[test]) ** 2).sum())
        alpha = alphas[int(np.argmin(errors))]
    else:
        alpha = alphas[0]
    w, c = _ridge_solutions(xs_train, y_train, [alpha])[0]
    return xs_test @ w + c


def r2_score(y: np.ndarray, prediction: np.ndarray) -> float:
    """Coefficient of determination per target column, averaged over columns."""
    y = np.asarray(y, dtype=np.float64).reshape(len(y), -1)
    prediction = np.asarray(prediction, dtype=np.float64).reshape(len(y), -1)
    ss_res = ((y - prediction) ** 2).sum(axis=0)
    ss_tot = ((y - y.mean(axis=0)) ** 2).sum(axis=0)
    return float(np.mean(1.0 - ss_res / np.where(ss_tot == 0, np.nan, ss_tot)))


@dataclass(frozen=True)
class Decoding:
    """Held-out-episode decoding scores: ``r2_position`` (mean R² of x and y), ``goal_accuracy`` (NaN with a
    single goal), the majority-class ``goal_chance``, and sample/episode counts."""

    r2_position: float
    goal_accuracy: float
    goal_chance: float
    n_samples: int
    n_episodes: int


def decode(features: np.ndarray, positions: np.ndarray, goals: np.ndarray, episodes: np.ndarray, folds: int = 5,
           alphas: Sequence[float] = ALPHAS, seed: int = 0) -> Decoding:
    """Cross-validated linear decoding of ``positions`` ``(N, 2)`` (ridge regression) and ``goals`` ``(N,)``
    (ridge on one-hot targets, argmax) from ``features`` ``(N, D)``; folds hold out whole ``episodes``."""
    x = np.asarray(features, dtype=np.float64).reshape(len(features), -1)
    pos = np.asarray(positions, dtype=np.float64).reshape(len(x), -1)
    goals = np.asarray(goals)
    episodes = np.asarray(episodes)
    classes = np.unique(goals)
    onehot = (goals[:, None] == classes[None, :]).astype(np.float64)
    pred_pos = np.empty_like(pos)
    pred_goal = np.empty(len(x), dtype=goals.dtype)
    for test_groups in group_folds(episodes, folds, seed):
        test = np.isin(episodes, test_groups)
        train = ~test
        pred_pos[test] = ridge_predict(x[train], pos[train], x[test], episodes[train], alphas, seed=seed)
        if len(classes) > 1:
            scores = ridge_predict(x[train], onehot[train], x[test], episodes[train], alphas, seed=seed)
            pred_goal[test] = classes[np.argmax(scores, axis=1)]
    counts = np.array([(goals == c).sum() for c in classes])
    accuracy = float(np.mean(pred_goal == goals)) if len(classes) > 1 else float("nan")
    return Decoding(r2_score(pos, pred_pos), accuracy, float(counts.max() / len(goals)), int(len(x)),
                    int(len(np.unique(episodes))))
