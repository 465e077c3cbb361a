"""The one test that shows learning happens (sb3-contrib's tests/test_lstm.py asserts a reward threshold too).

On ``Tolman/RoomSeen-v0`` the ``default`` recipe, after ``BUDGET`` env steps, must touch the target more often
than a uniformly random policy does on the same episodes (6.25 % of 400 episodes, measured), by 5 points of 200
episodes. Marked slow: ``python -m pytest -m slow``; CI runs it after the fast suite.

BUDGET: 150k steps, seed 0. Measured 2026-12-16 with the re-tuned default (shuffled 32-step chunks, 4 minibatches,
4 epochs; rooms lr 5e-4, entropy 0.03): trained 0.440 vs random 0.060 of 200 episodes, 17 min 23 s wall with two
other training runs sharing the 2 cores (about 8 min alone, from the tuning runs' 300-380 steps/s per core). The
same recipe's held-out success at 150k over seeds 0-2 is 0.47 / 0.45 / 0.35 (docs/training.md, "Re-tuning the
default"), so the 0.11 this test needs leaves a wide margin. The previous default measured 0.335 (seeds 1, 2:
0.340, 0.325).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.vec_env import DummyVecEnv

import tolman  # noqa: F401
from tolman.agents.train import TrainConfig, train
from tolman.agents.train.callbacks import evaluate

ENV = "Tolman/RoomSeen-v0"
BUDGET = 150_000
EPISODES = 200


class _RandomPolicy:
    """``model.predict``-compatible uniform random policy."""

    def __init__(self, n_actions: int, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.n = n_actions

    def predict(self, obs, state=None, episode_start=None, deterministic=False):  # noqa: ANN001, ANN201
        n_envs = len(obs["goal"]) if isinstance(obs, dict) else len(obs)
        return self.rng.integers(self.n, size=n_envs), state


def _success(model: object, seed: int) -> float:
    venv = DummyVecEnv([lambda: gym.make(ENV) for _ in range(4)])
    try:
        episodes = evaluate(model, venv, EPISODES, deterministic=False, seed=seed)
    finally:
        venv.close()
    return float(np.mean([e["success"] for e in episodes]))


@pytest.mark.slow
def test_default_recipe_beats_random_on_room_seen(tmp_path: Path) -> None:
    result = train(TrainConfig(env_id=ENV, schedule="sparse", steps=BUDGET, out=tmp_path / "run", recipe="default",
                               seed=0, eval_every=0, eval_episodes=8, progress=False))
    assert result.status == "complete"
    model = RecurrentPPO.load(tmp_path / "run" / "checkpoints" / f"step_{result.num_timesteps}.zip", device="cpu")
    trained = _success(model, seed=123)
    random = _success(_RandomPolicy(3, seed=0), seed=123)
    print(f"RoomSeen success after {result.num_timesteps} steps: trained {trained:.3f}, random {random:.3f}")
    assert trained > random + 0.05, (trained, random)
