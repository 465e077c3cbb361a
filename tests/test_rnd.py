"""The RND bonus wrapper on its own: reward = task reward + coef * normalised bonus, the terminal frame's bonus,
the terminal bootstrap, checkpoint state and bad settings."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from tolman.agents.learners.rnd import RNDRewardWrapper

LENGTH = 3


class Frames(gym.Env):
    """Random 8x8 RGB frames from the env's own RNG; reward 1 per step; each episode ends after LENGTH steps on a
    white frame, terminated or truncated."""

    def __init__(self, end: str) -> None:
        self.observation_space = gym.spaces.Box(0, 255, (8, 8, 3), np.uint8)
        self.action_space = gym.spaces.Discrete(2)
        self.end = end
        self.t = 0

    def _frame(self) -> np.ndarray:
        return self.np_random.integers(0, 256, (8, 8, 3), dtype=np.uint8)

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.t = 0
        return self._frame(), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.t += 1
        last = self.t == LENGTH
        frame = np.full((8, 8, 3), 255, np.uint8) if last else self._frame()
        return frame, 1.0, last and self.end == "terminate", last and self.end == "truncate", {}


def wrapped(**kwargs: Any) -> RNDRewardWrapper:
    venv = DummyVecEnv([lambda: Frames("terminate"), lambda: Frames("truncate")])
    venv.seed(0)
    rnd = RNDRewardWrapper(venv, seed=0, **kwargs)
    rnd.reset()
    return rnd


def run(rnd: RNDRewardWrapper, steps: int) -> list[tuple[np.ndarray, np.ndarray, list[dict[str, Any]]]]:
    out = []
    for _ in range(steps):
        rnd.step_async(np.zeros(2, dtype=np.int64))
        _, rewards, dones, infos = rnd.step_wait()
        out.append((rewards, dones, infos))
    return out


def test_reward_is_task_reward_plus_coef_times_the_logged_bonus() -> None:
    for rewards, _, infos in run(wrapped(coef=2.0), 2 * LENGTH):
        bonus = np.array([i["intrinsic_reward"] for i in infos])
        assert np.all(bonus > 0)
        np.testing.assert_allclose(rewards, 1.0 + 2.0 * bonus, rtol=1e-6)


def test_the_last_step_is_scored_on_the_terminal_frame_not_the_next_episodes_first() -> None:
    rnd = wrapped()
    *_, (_, dones, infos) = run(rnd, LENGTH)
    assert dones.all()
    assert (infos[0]["terminal_observation"] == 255).all()
    # Both envs ended on the same white frame but start their next episodes on different random ones: equal
    # bonuses mean the terminal frames were scored.
    assert infos[0]["intrinsic_reward"] == pytest.approx(infos[1]["intrinsic_reward"], rel=1e-6)


def test_terminal_bootstrap_pays_the_mean_intrinsic_return_at_terminations_only() -> None:
    plain, boot = wrapped(coef=1.0), wrapped(coef=1.0, terminal_bootstrap=True)
    ends = 0
    for t in range(2 * LENGTH):
        (r0, d0, i0), = run(plain, 1)
        (r1, _, i1), = run(boot, 1)
        # The bootstrap leaves the intrinsic return (and so its normaliser) alone: both wrappers scale alike.
        assert boot.ret_rms.mean == plain.ret_rms.mean
        extra = boot.gamma * boot.ret_rms.mean / np.sqrt(boot.ret_rms.var + 1e-8)
        ended = bool(d0[0])
        assert ended == ((t + 1) % LENGTH == 0)
        ends += ended
        # env 0 terminates: the bootstrap is added; env 1 is truncated: the learner bootstraps it, nothing added.
        assert r1[0] - r0[0] == pytest.approx(extra if ended else 0.0, abs=1e-5)
        assert i1[0]["intrinsic_reward"] - i0[0]["intrinsic_reward"] == pytest.approx(extra if ended else 0.0,
                                                                                      abs=1e-6)
        assert r1[1] == pytest.approx(r0[1], abs=1e-7)
    assert ends == 2 and extra > 0


def test_state_dict_continues_the_same_bonus() -> None:
    a = wrapped()
    run(a, 4)
    a.update()
    b = wrapped()
    b.load_state_dict(a.state_dict())
    frames = np.random.default_rng(1).integers(0, 256, (5, 8, 8, 3), dtype=np.uint8)
    np.testing.assert_array_equal(a.bonus(frames), b.bonus(frames))
    assert a.update() == a.update()  # nothing buffered: the last loss again


@pytest.mark.parametrize(("kwargs", "needle"), [({"coef": -1.0}, "coef"), ({"update_proportion": 0.0},
                                                                            "update_proportion")])
def test_bad_settings_are_value_errors_naming_them(kwargs: dict[str, Any], needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        wrapped(**kwargs)
