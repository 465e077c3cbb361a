"""Bad input is refused with a ``ValueError`` that names the argument: constructor kwargs (checked on the env
class itself, so Gymnasium's own handling of e.g. ``render_mode`` in ``gym.make`` is not what is tested),
malformed layouts, actions and ``set_reward``. Edge values that are valid must still be accepted."""

from __future__ import annotations

import inspect
import math
import re
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from conftest import SMALL
from gymnasium.envs.registration import load_env_creator

from tolman import maze_env
from tolman.registry import env_ids


def _ctor(env_id: str) -> Callable[..., gym.Env]:
    """The registered env class with its registered kwargs, without Gymnasium's wrappers."""
    spec = gym.spec(env_id)
    cls = load_env_creator(spec.entry_point)
    return lambda **kwargs: cls(**{**spec.kwargs, **kwargs})


def _accepts(env_id: str, arg: str) -> bool:
    return arg in inspect.signature(load_env_creator(gym.spec(env_id).entry_point)).parameters


BAD_KWARGS: dict[str, list[Any]] = {
    "obs_width": [0, -3, 1.5, "64", None, True, maze_env.MAX_OBS_SIZE + 1, 10**6],
    "obs_height": [0, 2.0, None, maze_env.MAX_OBS_SIZE + 1],
    "obs_mode": ["rgba", "RGB", None],
    "render_mode": ["human", "rgb", 1],
    "reward": ["foo", None, "Dense"],
    "shaping_gamma": [0.0, -0.5, 1.5, math.nan, "0.99", None, True],
    "held_out_goal": [5, -1, 1.0, "1", True, None],
    "split": ["test", None, 0],
    "texture_seed": [-1, 1.5, "a", None, True],
    "renderer": ["opengl", None],
    "wall_set": ["foo"],
    "timeout_steps": [0, 2.5],
    "min_objects": [-1],
    "max_objects": [10_000],
}
CASES = [(env_id, arg, value) for env_id in env_ids() for arg, values in BAD_KWARGS.items() if _accepts(env_id, arg)
         for value in values]


def test_every_bad_kwarg_is_tried_on_some_id() -> None:
    assert {arg for _, arg, _ in CASES} == set(BAD_KWARGS)


@pytest.mark.parametrize(("env_id", "arg", "value"), CASES, ids=[f"{i}-{a}={v!r}" for i, a, v in CASES])
def test_bad_kwarg_raises_value_error_naming_it(env_id: str, arg: str, value: Any, monkeypatch) -> None:
    if arg != "renderer":  # the World checks that one itself; everything else is refused before a client opens
        def no_world(*args: Any, **kwargs: Any) -> None:
            raise AssertionError(f"a Bullet client was opened before {arg}={value!r} was refused")

        monkeypatch.setattr(maze_env, "World", no_world)
    with pytest.raises(ValueError, match=rf"\b{arg}\b"):
        _ctor(env_id)(**{**SMALL, arg: value})


@pytest.mark.parametrize(("arg", "value"), [("held_out_goal", 5), ("obs_width", 0), ("reward", "foo")])
def test_issue_examples_raise_through_gym_make(arg: str, value: Any) -> None:
    with pytest.raises(ValueError, match=arg):
        gym.make("Tolman/CrossMaze-v0", **{arg: value})


@pytest.mark.parametrize("env_id", env_ids())
def test_valid_edge_values_are_accepted(env_id: str) -> None:
    """Positive control: numpy scalars, γ = 1 and 1×1 images are legal, so the checks above are not just
    rejecting everything."""
    kwargs: dict[str, Any] = {"obs_width": np.int64(1), "obs_height": 1, "shaping_gamma": np.float32(1.0),
                              "texture_seed": np.int64(3), "reward": "dense", "obs_mode": "rgbd"}
    if _accepts(env_id, "held_out_goal"):
        kwargs["held_out_goal"] = np.int64(0)
    env = _ctor(env_id)(**kwargs)
    try:
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", env_ids())
def test_malformed_layout_kwarg_names_the_file_and_line(env_id: str, tmp_path) -> None:
    path = tmp_path / "bad_maze.txt"
    path.write_text("; comment\n#####\n#S.0#\n#..#\n#####\n")
    with pytest.raises(ValueError, match=re.escape(f"{path}, line 4")):
        _ctor(env_id)(**SMALL, layout=str(path))
    with pytest.raises(ValueError, match="layout"):
        _ctor(env_id)(**SMALL, layout="no_such_layout")


BAD_ACTIONS = [3, -1, 1.5, 2.0, "a", None, True, np.int64(3), np.array(1.0), np.array([0, 1]), [1]]


@pytest.mark.parametrize("env_id", env_ids())
def test_bad_actions_raise_and_leave_the_env_untouched(env_id: str, make_env) -> None:
    env = make_env(env_id, **SMALL)
    u = env.unwrapped
    env.reset(seed=0)
    pose = (u._x, u._y, u._yaw, u._steps)
    for action in BAD_ACTIONS:
        with pytest.raises(ValueError, match="action"):
            env.step(action)
        assert (u._x, u._y, u._yaw, u._steps) == pose, action
    for action in (0, np.int64(1), np.int32(2), np.array(0), np.array([1])):  # accepted forms
        env.step(action)
    assert u._steps == 5


@pytest.mark.parametrize("env_id", env_ids())
def test_step_before_reset_raises(env_id: str) -> None:
    env = _ctor(env_id)(**SMALL)
    try:
        with pytest.raises(RuntimeError, match="reset"):
            env.step(0)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", env_ids())
def test_set_reward_rejects_unknown_modes(env_id: str, make_env) -> None:
    env = make_env(env_id, reward="dense", **SMALL)
    env.reset(seed=0)
    for mode in ("foo", None, "Dense", 1):
        with pytest.raises(ValueError, match="reward"):
            env.unwrapped.set_reward(mode)
    assert env.reset()[1]["reward_mode"] == "dense", "a refused mode must not be scheduled"


@pytest.mark.parametrize("env_id", env_ids())
def test_a_closed_env_says_it_is_closed(env_id: str) -> None:
    env = gym.make(env_id, **SMALL)
    env.reset(seed=0)
    env.close()
    for call in (lambda: env.step(0), lambda: env.reset(seed=1), lambda: env.unwrapped.render()):
        with pytest.raises(RuntimeError, match="is closed; make a new env"):
            call()


def test_largest_observation_size_is_accepted() -> None:
    env = gym.make("Tolman/RoomSeen-v0", obs_width=maze_env.MAX_OBS_SIZE, obs_height=8)
    try:
        obs, _ = env.reset(seed=0)
        assert obs["image"].shape == (8, maze_env.MAX_OBS_SIZE, 4)
    finally:
        env.close()
