"""The one test that shows learning happens (sb3-contrib's tests/test_lstm.py asserts a reward threshold too).

On ``Tolman/RoomSeen-v0`` the ``default`` recipe, after ``BUDGET`` env steps, must touch the target more often
than a uniformly random policy does on the same episodes (6.25 % of 400 episodes, measured) and than the same run
after one rollout (its forward ``action_prior`` already beats a uniform walk), by 5 points of 200 episodes. Marked
slow: ``python -m pytest -m slow``; CI runs it after the fast suite.

With the room section's action prior and prior_kl (issue 23), measured 2026-12-17: after 150,528 steps 0.400, after
1,024 0.140, random 0.060; 20 min 44 s wall beside two training runs. With its replayed outcome task as well
(b2c9032), measured 2026-12-18: 0.420, 0.115, 0.060; 23 min 42 s wall beside two training runs. With its 64-step
rollouts as well (K-room-auxr-n64), measured 2026-12-18: after 150,016 steps 0.515, after 512 0.105, random 0.060;
26 min 03 s wall beside two or three training runs. With eight epochs per room rollout (K-room-auxr-e8), passed
2026-12-25 in 20 min 20 s wall beside one training run (run with -q, so its figures were not printed).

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


def _trained(tmp_path: Path, name: str, steps: int) -> tuple[RecurrentPPO, int]:
    result = train(TrainConfig(env_id=ENV, schedule="sparse", steps=steps, out=tmp_path / name, recipe="default",
                               seed=0, eval_every=0, eval_episodes=8, progress=False))
    assert result.status == "complete"
    path = tmp_path / name / "checkpoints" / f"step_{result.num_timesteps}.zip"
    return RecurrentPPO.load(path, device="cpu"), result.num_timesteps


@pytest.mark.slow
def test_default_recipe_beats_random_on_room_seen(tmp_path: Path) -> None:
    # The room section's forward action_prior already makes the untrained network touch the target more often than
    # a uniform walk, so learning is measured against that start too: the same run after one rollout.
    model, steps = _trained(tmp_path, "run", BUDGET)
    start, start_steps = _trained(tmp_path, "start", 1)
    trained = _success(model, seed=123)
    untrained = _success(start, seed=123)
    random = _success(_RandomPolicy(3, seed=0), seed=123)
    print(f"RoomSeen success: after {steps} steps {trained:.3f}, after {start_steps} {untrained:.3f}, "
          f"random {random:.3f}")
    assert trained > max(random, untrained) + 0.05, (trained, untrained, random)
