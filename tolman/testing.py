"""Test fakes shipped with the package (like SB3's ``FakeImageEnv``).

:class:`FakeMazeEnv` implements the tolman env *reward contract* without any physics, so schedule,
callback and trainer tests run in milliseconds and in spawned ``SubprocVecEnv`` workers (it lives in
the installed package rather than ``tests/`` so that spawned children can import it by module path).

Contract it mirrors (the real envs must behave the same way):

* ``reward="sparse" | "dense"`` kwarg; ``set_reward(mode)`` changes the mode **from the next
  ``reset()`` on**, never mid-episode;
* every ``reset`` and ``step`` info has ``reward_mode`` (the current episode's mode), ``sparse_reward``
  (unshaped task reward), ``shaping`` (PBRS term, exactly 0 in sparse mode) and ``is_success``;
* step reward = ``sparse_reward + shaping``.

Nothing is registered with Gymnasium at import; tests that need ``gym.make`` register a ``Fake/...`` id
themselves.
"""

from __future__ import annotations

from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tolman.potentials import REWARD_FREE, check_reward_mode

__all__ = ["FakeMazeEnv"]


class FakeMazeEnv(gym.Env[np.ndarray, np.int64]):
    """A 1-D corridor with a goal at the far end and episodes of a known length.

    The agent starts at cell 0 of ``size`` cells; actions are 0 = left, 1 = stay, 2 = right. Reaching
    the last cell gives sparse reward 1 once per episode (``is_success`` stays True afterwards). Dense
    mode adds potential-based shaping ``gamma * phi(s') - phi(s)`` with ``phi = -distance / size``,
    which is non-zero on almost every step, so tests can tell the modes apart from rewards alone.

    Episodes always last exactly ``episode_length`` steps (ending with ``truncated=True``) so episode
    boundaries are predictable regardless of actions; pass a ``(low, high)`` tuple to draw each
    episode's length uniformly from ``[low, high]`` with the env's seeded RNG instead.

    :param reward: reward mode of the first episode.
    :param episode_length: fixed length, or inclusive ``(low, high)`` range drawn at each reset.
    :param obs_type: ``"vector"`` (``Box(3,)`` float32) or ``"image"`` (8x8x3 uint8).
    :param size: corridor length in cells.
    :param gamma: discount used in the shaping term.
    :param ignore_set_reward: simulate a broken env that accepts ``set_reward`` but never applies it
        (for testing that schedule code detects it).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        reward: str = "sparse",
        episode_length: int | tuple[int, int] = 10,
        obs_type: Literal["vector", "image"] = "vector",
        size: int = 6,
        gamma: float = 0.99,
        ignore_set_reward: bool = False,
    ) -> None:
        super().__init__()
        self._check_mode(reward)
        if isinstance(episode_length, tuple):
            low, high = episode_length
            if not 1 <= low <= high:
                raise ValueError(f"episode_length range must satisfy 1 <= low <= high, got {episode_length}")
        elif episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {episode_length}")
        if obs_type not in ("vector", "image"):
            raise ValueError(f"obs_type must be 'vector' or 'image', got {obs_type!r}")
        if size < 2:
            raise ValueError(f"size must be >= 2, got {size}")
        self.episode_length = episode_length
        self.obs_type = obs_type
        self.size = size
        self.gamma = gamma
        self.ignore_set_reward = ignore_set_reward
        self.action_space = spaces.Discrete(3)
        if obs_type == "image":
            self.observation_space = spaces.Box(0, 255, shape=(8, 8, 3), dtype=np.uint8)
        else:
            self.observation_space = spaces.Box(0.0, 1.0, shape=(3,), dtype=np.float32)
        # _pending_mode is what set_reward asked for; reward_mode is the running episode's mode. Keeping
        # them apart is what makes "applies from the next reset" true by construction.
        self._pending_mode = reward
        self.reward_mode = reward
        self.reset_count = 0
        self._pos = 0
        self._t = 0
        self._length = episode_length if isinstance(episode_length, int) else episode_length[0]
        self._succeeded = False

    @staticmethod
    def _check_mode(mode: str) -> None:
        check_reward_mode(mode)  # the same vocabulary as the real envs

    def set_reward(self, mode: str) -> None:
        """Use reward ``mode`` from the next ``reset()`` on; the running episode keeps its mode."""
        self._check_mode(mode)
        if not self.ignore_set_reward:
            self._pending_mode = mode

    def _phi(self, pos: int) -> float:
        return -float(self.size - 1 - pos) / self.size

    def _obs(self) -> np.ndarray:
        frac = self._pos / (self.size - 1)
        if self.obs_type == "image":
            img = np.zeros((8, 8, 3), dtype=np.uint8)
            img[0, min(int(frac * 7), 7), 0] = 255
            img[1, min(int(self._t * 8 / max(self._length, 1)), 7), 1] = 255
            return img
        return np.array([frac, self._t / self._length, 1.0 if self._succeeded else 0.0], dtype=np.float32)

    def _info(self, sparse_reward: float, shaping: float) -> dict[str, Any]:
        return {
            "reward_mode": self.reward_mode,
            "sparse_reward": sparse_reward,
            "shaping": shaping,
            "is_success": self._succeeded,
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.reward_mode = self._pending_mode
        self.reset_count += 1
        self._pos = 0
        self._t = 0
        self._succeeded = False
        if isinstance(self.episode_length, tuple):
            low, high = self.episode_length
            self._length = int(self.np_random.integers(low, high + 1))
        else:
            self._length = self.episode_length
        return self._obs(), self._info(0.0, 0.0)

    def step(self, action: np.int64 | int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = int(action)
        if not 0 <= action < 3:
            raise ValueError(f"invalid action {action}")
        old_pos = self._pos
        self._pos = int(np.clip(self._pos + action - 1, 0, self.size - 1))
        self._t += 1
        sparse_reward = 0.0
        if self._pos == self.size - 1 and not self._succeeded:
            self._succeeded = True
            sparse_reward = 1.0
        shaping = 0.0
        if self.reward_mode == "dense":
            shaping = self.gamma * self._phi(self._pos) - self._phi(old_pos)
        truncated = self._t >= self._length
        paid = 0.0 if self.reward_mode == REWARD_FREE else sparse_reward + shaping  # as TolmanEnv.step
        return self._obs(), paid, False, truncated, self._info(sparse_reward, shaping)
