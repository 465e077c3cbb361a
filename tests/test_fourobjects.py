"""The FourObjects rooms: levels, time limits, Level 3's walls, the three reward stages and their schedules.

(Every registered id, these three too, also runs the env suite: tests/test_envs.py and tests/test_pbrs.py.)"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from conftest import SMALL

from tolman.agents.train.trainer import check_env_builds
from tolman.agents.train.transition_points import schedule_for_env
from tolman.registry import get_spec

IDS = [f"Tolman/FourObjects-Level{level}-v0" for level in (1, 2, 3)]


@pytest.mark.parametrize(("env_id", "limit"), list(zip(IDS, (25, 25, 37), strict=True)))
def test_time_limits_and_timeout_penalty_are_the_papers(env_id: str, limit: int, make_env) -> None:
    env = make_env(env_id, **SMALL)
    assert env.spec.max_episode_steps == limit and env.unwrapped.timeout_steps == limit
    env.reset(seed=0)
    for step in range(1, limit + 1):  # turning in place never touches anything
        _, reward, terminated, truncated, info = env.step(1)
        assert not terminated and truncated == (step == limit)
    assert info["sparse_reward"] == pytest.approx(-0.01 - 0.1)


def test_level_3_walls_are_in_the_top_down_map(make_env) -> None:
    maps = {}
    for env_id in (IDS[0], IDS[2]):
        u = make_env(env_id, **SMALL).unwrapped
        u.reset(seed=0)
        maps[env_id] = u.top_down(16), u.layout
    (plain, plain_layout), (walled, layout) = maps[IDS[0]], maps[IDS[2]]
    wall_rgb = walled[0, 0]  # the outer wall's colour
    stubs = [(r, c) for r, c in layout.cells("#") if 0 < r < layout.height - 1 and 0 < c < layout.width - 1]
    assert len(stubs) == 8  # a 2 m stub from the middle of each wall
    for r, c in stubs:
        centre = walled[r * 16 + 8, c * 16 + 8]
        assert np.array_equal(centre, wall_rgb), (r, c)
        assert not np.array_equal(plain[r * 16 + 8, c * 16 + 8], wall_rgb), (r, c)
    assert plain_layout.hash != layout.hash


def test_level_1_places_are_fixed_and_levels_2_3_random(make_env) -> None:
    for env_id, fixed in zip(IDS, (True, False, False), strict=True):
        u = make_env(env_id, **SMALL).unwrapped
        places = []
        for seed in range(3):
            u.reset(seed=seed)
            places.append(np.array(u._episode.extra["objects"]))
        same = all(np.allclose(p, places[0]) for p in places)
        assert same == fixed, env_id


def test_the_three_stages_are_potential_based_on_the_right_objects(make_env) -> None:
    env = make_env(IDS[1], **SMALL)
    u = env.unwrapped
    env.reset(seed=4)
    ep = u._episode
    goal = np.array(ep.goal_xy)
    wrong = [np.array(p) for k, p in enumerate(ep.extra["objects"]) if k != ep.goal_index]
    near_goal, near_wrong = goal, wrong[0]  # the objects' own places: inside their 2 m rings only
    stage = {}
    for mode in ("sparse", "goal", "dense"):
        u.set_reward(mode)
        env.reset(seed=4)
        stage[mode] = (u.potential(*near_goal), u.potential(*near_wrong))
    assert stage["goal"] == (5.0, 0.0)  # Stage-2: +5 within 2 m of the target only
    assert stage["dense"] == (5.0, -5.0) == stage["sparse"]  # Stage-3 also −5 within 2 m of a wrong object
    # The shaping is paid in goal mode too, on Stage-2's Φ: a step is γΦ(s') − Φ(s) of the goal ring alone.
    u.set_reward("goal")
    env.reset(seed=4)
    _, reward, terminated, _, info = env.step(1)
    assert not terminated and info["reward_mode"] == "goal"
    assert info["shaping"] == pytest.approx(0.99 * u.potential() - u.potential(*info["agent_pos"]) * 1.0, abs=1e-12)
    assert reward == info["sparse_reward"] + info["shaping"]


@pytest.mark.parametrize("k", [1, 2, 3])
def test_s2d_ck_is_three_stage_on_the_papers_points(k: int) -> None:
    budget = get_spec(IDS[0]).budget
    assert budget.stages == ("sparse", "goal", "dense") and budget.c_points == (1_000_000, 2_000_000, 3_000_000)
    schedule = schedule_for_env(f"s2d-c{k}", IDS[0], budget.total_steps)
    assert schedule.name == f"s2d-c{k}" and schedule.stages == ("sparse", "goal", "dense")
    assert schedule.switch_steps == (k * 1_000_000, (k + 1) * 1_000_000)
    assert schedule.is_sparse_to_dense
    small = schedule_for_env(f"s2d-c{k}", IDS[2], 50_000)  # scaled with --steps, as every budget is
    assert small.switch_steps == (k * 10_000, (k + 1) * 10_000)
    assert schedule_for_env("d2s-c1", IDS[0], 5_000_000).stages == ("dense", "sparse")
    assert schedule_for_env("s2d-c1", "Tolman/RoomSeen-v0", 1_000_000).stages == ("sparse", "dense")


def test_goal_mode_is_refused_where_an_env_has_no_such_stage() -> None:
    with pytest.raises(ValueError, match="reward must be one of"):
        gym.make("Tolman/CrossMaze-v0", reward="goal", **SMALL)
    with pytest.raises(ValueError, match="does not take the schedule's stage 'goal'"):
        check_env_builds("Tolman/RoomSeen-v0", {"reward": "sparse", **SMALL}, modes=("goal", "dense"))
    check_env_builds(IDS[0], {"reward": "sparse", **SMALL}, modes=("goal", "dense"))
