"""Random walks with a forward bias on the cross maze: how often a walk that goes forward with probability ``p``
(and turns left or right with (1 - p) / 2 each) reaches a trained goal within 500 and 5,000 steps.

The figures behind the default recipe's ``action_prior`` (results/tuning-maze/README.md): 24 episodes each,
goal 2 held out (so the training goals 0 and 1), the env's own motion model, one numpy generator of seed 0:

    python scripts/forward_walk.py 0.333 0.5 0.7 --episodes 24
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import tolman  # noqa: F401  (registers the Tolman/* ids)


def walk_success(p_forward: float, episodes: int, limit: int = 5000, tight: int = 500) -> tuple[float, float, float]:
    """(success within ``limit``, success within ``tight``, median length capped at ``limit``) over ``episodes``."""
    env = gym.make("Tolman/CrossMaze-v0", held_out_goal=2, obs_width=16, obs_height=16)
    rng = np.random.default_rng(0)
    lengths, wins = [], []
    try:
        for episode in range(episodes):
            env.reset(seed=episode)
            steps, terminated, truncated = 0, False, False
            while steps < limit and not (terminated or truncated):
                action = 0 if rng.random() < p_forward else int(rng.integers(1, 3))
                _, _, terminated, truncated, _ = env.step(action)
                steps += 1
            lengths.append(steps)
            wins.append(bool(terminated))
    finally:
        env.close()
    lengths_a, wins_a = np.array(lengths), np.array(wins)
    return float(wins_a.mean()), float((wins_a & (lengths_a <= tight)).mean()), float(np.median(lengths_a))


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
