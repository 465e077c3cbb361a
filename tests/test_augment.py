"""Per-episode colour jitter of the training frames (agents/learners/augment.py, the recipe key, the trainer).

One draw per episode and env, the colour channels only (depth untouched), the finished episode's jitter on its
terminal observation, seeded, and never on the evaluation envs.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv

from tolman.agents.learners.augment import Augment, ColourJitter
from tolman.agents.train import TrainConfig, train
from tolman.agents.train.recipes import load_recipe

FAKE = "Fake/AugmentMaze-v0"
if FAKE not in gym.registry:
    gym.register(FAKE, entry_point="tolman.testing:FakeMazeEnv")

pytestmark = pytest.mark.usefixtures("one_torch_thread")


class FlatFrames(gym.Env):
    """Frames of one grey level (RGB, plus a depth channel when ``depth``), ``length``-step episodes that end by
    truncation, and the step count in ``info`` so a test can tell episodes apart."""

    def __init__(self, depth: bool = True, length: int = 3, level: int = 100, as_dict: bool = True) -> None:
        channels = 4 if depth else 3
        frame = spaces.Box(0, 255, (6, 5, channels), np.uint8)
        self.observation_space = spaces.Dict({"image": frame, "goal": spaces.Discrete(2)}) if as_dict else frame
        self.action_space = spaces.Discrete(3)
        self.length, self.level, self.as_dict, self.channels = length, level, as_dict, channels
        self._t = 0

    def _obs(self) -> Any:
        frame = np.full((6, 5, self.channels), self.level, np.uint8)
        if self.channels == 4:
            frame[..., 3] = 77  # depth
        return {"image": frame, "goal": 1} if self.as_dict else frame

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self._t = 0
        return self._obs(), {}

    def step(self, action: int) -> tuple[Any, float, bool, bool, dict]:
        self._t += 1
        return self._obs(), 0.0, False, self._t >= self.length, {}


def _jittered(n_envs: int = 3, augment: Augment | None = None, seed: int = 0, start: int = 0, **env: Any):
    venv = DummyVecEnv([lambda: FlatFrames(**env) for _ in range(n_envs)])
    return ColourJitter(venv, augment or Augment(channel_gain=0.3, brightness=0.1), seed=seed, start=start)


def _colour(obs: Any) -> np.ndarray:
    return (obs["image"] if isinstance(obs, dict) else obs)[..., :3]


# ------------------------------------------------------------------------------------------------------ the value


def test_parse_and_round_trip() -> None:
    augment = Augment.parse({"channel_gain": 0.3, "brightness": 0.1})
    assert augment == Augment(0.3, 0.1, 1.0)
    assert Augment.parse(augment.to_dict()) == augment
    assert Augment.parse({"brightness": 0.2, "p": 0.5}) == Augment(0.0, 0.2, 0.5)


@pytest.mark.parametrize(("value", "match"), [
    ({"channel_gain": 0.3, "hue": 0.1}, "keys from channel_gain, brightness, p"),
    ([0.3, 0.1], "must be a mapping"),
    ({}, "must be a mapping"),
    ({"channel_gain": 1.0}, r"augment\.channel_gain must be a number in \[0, 1\)"),
    ({"brightness": -0.1}, r"augment\.brightness must be a number"),
    ({"channel_gain": "0.3"}, r"augment\.channel_gain must be a number"),
    ({"channel_gain": 0.3, "p": 0}, r"augment\.p must be a number in \(0, 1\]"),
    ({"channel_gain": 0.3, "p": 1.5}, r"augment\.p must be a number"),
    ({"channel_gain": 0.0, "brightness": 0.0}, "changes nothing"),
])
def test_parse_rejects(value: Any, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Augment.parse(value)


# ------------------------------------------------------------------------------------------------------ the wrapper


def test_one_draw_per_episode_colour_only() -> None:
    venv = _jittered()
    first = venv.reset()
    assert np.all(first["image"][..., 3] == 77), "the depth channel is never jittered"
    assert np.array_equal(first["goal"], np.ones(3))
    colour = _colour(first).astype(float)
    # 100 x [0.7, 1.3] + [-25.5, 25.5]
    assert colour.min() >= 44 and colour.max() <= 156 and not np.all(colour == 100)
    # each env's channels are constant over the frame, and the envs drew differently
    per_env = colour.reshape(3, -1, 3)
    assert np.all(per_env == per_env[:, :1, :])
    assert len({tuple(row) for row in per_env[:, 0, :]}) == 3
    second, *_ = venv.step(np.zeros(3, dtype=int))
    assert np.array_equal(_colour(second), _colour(first)), "the same jitter through an episode"
    venv.step(np.zeros(3, dtype=int))
    third, _, dones, infos = venv.step(np.zeros(3, dtype=int))  # the 3-step episodes end here
    assert dones.all()
    for env in range(3):
        terminal = infos[env]["terminal_observation"]
        assert np.array_equal(_colour(terminal), _colour(first)[env]), "the finished episode's jitter"
        assert np.all(terminal["image"][..., 3] == 77)
    assert not np.array_equal(_colour(third), _colour(first)), "a new episode, a new draw"


def test_plain_frames_and_rgb_only() -> None:
    venv = _jittered(as_dict=False, depth=False)
    obs = venv.reset()
    assert obs.shape == (3, 6, 5, 3) and obs.dtype == np.uint8 and not np.all(obs == 100)


def test_seeded_and_start_salted() -> None:
    a, b = _jittered(seed=4), _jittered(seed=4)
    assert np.array_equal(a.reset()["image"], b.reset()["image"])
    other_seed, resumed = _jittered(seed=5), _jittered(seed=4, start=1024)
    assert not np.array_equal(other_seed.reset()["image"], a.reset()["image"])
    assert not np.array_equal(resumed.reset()["image"], _jittered(seed=4).reset()["image"])


def test_p_is_the_share_of_jittered_episodes() -> None:
    venv = _jittered(n_envs=1, augment=Augment(brightness=0.5, p=0.25), length=1)
    venv.reset()
    clean = []
    for _ in range(400):
        _, _, _, infos = venv.step(np.zeros(1, dtype=int))
        clean.append(bool(np.all(_colour(infos[0]["terminal_observation"]) == 100)))
    assert 0.65 < np.mean(clean) < 0.85


def test_rejects_observations_without_a_frame() -> None:
    venv = DummyVecEnv([lambda: gym.make("CartPole-v1")])
    with pytest.raises(ValueError, match="augment needs an H x W x C uint8 frame"):
        ColourJitter(venv, Augment(brightness=0.1), seed=0)


# ------------------------------------------------------------------------------------------------------ the trainer

RECIPE = """
"*":
  policy: MlpLstmPolicy
  n_steps: 32
  n_epochs: 1
  batch_size: 32
  gamma: 0.9
  policy_kwargs: {lstm_hidden_size: 8, net_arch: []}
  eval: {episodes: 4}
"""


class FirstFrames(BaseCallback):
    """The frames the learner got in its first rollout steps (``new_obs``, as the model sees them)."""

    def __init__(self) -> None:
        super().__init__()
        self.frames: list[np.ndarray] = []

    def _on_step(self) -> bool:
        if len(self.frames) < 16:
            self.frames.append(np.array(self.locals["new_obs"]))
        return True


def _train(tmp_path: Path, name: str, extra: str = "") -> tuple[Path, FirstFrames]:
    recipe = tmp_path / f"{name}.yaml"
    recipe.write_text(RECIPE + extra)
    seen = FirstFrames()
    out = tmp_path / name
    train(TrainConfig(env_id=FAKE, schedule="sparse", steps=128, out=out, recipe=str(recipe), n_envs=2,
                      vec_env="dummy", eval_every=64, env_kwargs={"obs_type": "image", "episode_length": 5},
                      progress=False), callbacks=[seen])
    return out, seen


def test_recipe_key_and_bad_values(tmp_path: Path) -> None:
    good = tmp_path / "good.yaml"
    good.write_text(RECIPE + "  augment: {channel_gain: 0.2}\n")
    recipe = load_recipe(str(good), FAKE)
    assert recipe.augment == {"channel_gain": 0.2, "brightness": 0.0, "p": 1.0}
    assert recipe.to_dict()["augment"] == recipe.augment
    assert load_recipe("default", "Tolman/RoomSeen-v0").augment is None
    bad = tmp_path / "bad.yaml"
    bad.write_text(RECIPE + "  augment: {channel_gain: 2}\n")
    with pytest.raises(ValueError, match=r"\[\*\]: augment\.channel_gain must be a number"):
        load_recipe(str(bad), FAKE)


def test_trainer_jitters_training_frames_not_evaluations(tmp_path: Path) -> None:
    plain, plain_seen = _train(tmp_path, "plain")
    jittered, jittered_seen = _train(tmp_path, "jittered", "  augment: {brightness: 0.5}\n")
    # FakeMazeEnv's frames are 0 and 255 only; a brightness offset moves the zeros.
    assert set(np.unique(np.concatenate(plain_seen.frames))) <= {0, 255}
    assert set(np.unique(np.concatenate(jittered_seen.frames))) - {0, 255}
    m = json.loads((jittered / "manifest.json").read_text())
    assert m["recipe"]["augment"] == {"channel_gain": 0.0, "brightness": 0.5, "p": 1.0}

    def step0(run: Path) -> dict[str, str]:
        with open(run / "eval.csv", newline="") as f:
            return next(r for r in csv.DictReader(f) if int(r["step"]) == 0)

    # The same initial policy on clean evaluation frames: the step-0 evaluation is identical.
    assert step0(plain) == step0(jittered)
