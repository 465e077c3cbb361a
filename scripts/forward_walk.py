"""Random walks with a forward bias on the cross maze: how often a walk that goes forward with probability ``p``
(and turns left or right with (1 - p) / 2 each) reaches a trained goal within 500 and 5,000 steps.

The figures behind the default recipe's ``action_prior`` (results/tuning-maze/README.md): 24 episodes each,
goal 2 held out (so the training goals 0 and 1), the env's own motion model, one numpy generator of seed 0:

    python scripts/forward_walk.py 0.333 0.5 0.7 --episodes 24
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator

import gymnasium as gym
import numpy as np

import tolman  # noqa: F401  (registers the Tolman/* ids)
from tolman.bench import random_walk


class _Actions:
    """Up to ``limit`` actions, each drawn when the walk asks for it, so a walk that ends early draws no more
    (``random_walk`` takes a sequence: it iterates, and reads ``len`` only when no step ended the walk)."""

    def __init__(self, rng: np.random.Generator, p_forward: float, limit: int) -> None:
        self.rng, self.p_forward, self.limit = rng, p_forward, limit

    def __len__(self) -> int:
        return self.limit

    def __iter__(self) -> Iterator[int]:
        for _ in range(self.limit):
            yield 0 if self.rng.random() < self.p_forward else int(self.rng.integers(1, 3))


def walk_success(p_forward: float, episodes: int, limit: int = 5000, tight: int = 500) -> tuple[float, float, float]:
    """(success within ``limit``, success within ``tight``, median length capped at ``limit``) over ``episodes``,
    each walked with :func:`tolman.bench.random_walk` (the env's motion and task, without rendering)."""
    env = gym.make("Tolman/CrossMaze-v0", held_out_goal=2, obs_width=16, obs_height=16)
    rng = np.random.default_rng(0)
    walks = []
    try:
        for episode in range(episodes):
            env.reset(seed=episode)
            walks.append(random_walk(env, _Actions(rng, p_forward, limit)))
    finally:
        env.close()
    lengths = np.array([length for length, _ in walks])
    wins = np.array([success for _, success in walks])
    return float(wins.mean()), float((wins & (lengths <= tight)).mean()), float(np.median(lengths))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("p_forward", type=float, nargs="+", help="probabilities of the forward action")
    parser.add_argument("--episodes", type=int, default=24)
    args = parser.parse_args()
    for p in args.p_forward:
        within, tight, median = walk_success(p, args.episodes)
        print(f"p_forward {p:.3f}: success within 5,000 steps {within:.3f}, within 500 {tight:.3f}, "
              f"median length {median:.1f}")


if __name__ == "__main__":
    main()
