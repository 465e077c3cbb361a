"""The maze protocol of the paper: 20,000-step episodes, a bounded evaluation that reports what does not saturate,
the switch rule under long episodes, and the random-policy horizon bench."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from conftest import drive
from gymnasium import spaces

import tolman  # noqa: F401  (registers the ids)
from tolman.agents.train import TrainConfig, train
from tolman.agents.train.evaluation import EVAL_COLUMNS, HeldOutEvaluator, env_episode_limit, eval_protocol
from tolman.agents.train.manifest import SWITCH_RULE
from tolman.bench import horizon_limits, measure_horizon, random_walk
from tolman.cli import main as cli_main
from tolman.registry import get_spec
from tolman.spec import EvalSplit

TINY = {"obs_width": 8, "obs_height": 8}


# ------------------------------------------------------------------------------------------------ the limits
@pytest.mark.parametrize(("env_id", "limit"), [
    ("Tolman/CrossMaze-v0", 20_000), ("Tolman/Playroom-v0", 20_000),
    ("Tolman/RoomSeen-v0", 50), ("Tolman/RoomUnseen-v0", 50),
])
def test_registered_limits_are_the_papers(env_id: str, limit: int) -> None:
    """The paper's appendix table, "Maximum # of Steps": 20,000 in the Minecraft mazes, 50 in ViZDoom."""
    assert get_spec(env_id).max_episode_steps == limit
    assert gym.spec(env_id).max_episode_steps == limit


def _walk_in_then_turn(env: gym.Env, seed: int) -> list[tuple[float, bool, bool, dict[str, Any]]]:
    """Walk into the potential's radius (not into the goal), then turn in place until the episode ends."""
    u = env.unwrapped
    high = 0.4 * u.potential_fn(0.0, 0.0)
    _, steps = drive(env, seed=seed, stop=lambda info: info["potential"] >= high)
    out = [(s.reward, s.terminated, s.truncated, s.info) for s in steps]
    while not (out[-1][1] or out[-1][2]):
        _, reward, terminated, truncated, info = env.step(1)
        out.append((float(reward), terminated, truncated, info))
    return out


def test_a_truncated_20000_step_episode_behaves_like_a_500_step_one(make_env) -> None:
    gamma = 0.99
    long = _walk_in_then_turn(make_env("Tolman/CrossMaze-v0", reward="dense", shaping_gamma=gamma, **TINY), 3)
    short_env = make_env("Tolman/CrossMaze-v0", reward="dense", shaping_gamma=gamma, max_episode_steps=500, **TINY)
    short = _walk_in_then_turn(short_env, 3)
    assert len(long) == 20_000 and len(short) == 500
    for steps in (long, short):
        *before, (reward, terminated, truncated, info) = steps
        assert truncated and not terminated and not info["is_success"]
        assert not any(s[1] or s[2] for s in before)
        phi_prev, phi_last = before[-1][3]["potential"], info["potential"]
        assert phi_last > 0, "the episode ends inside the potential's radius, so keeping Φ matters"
        # Φ(s_T) kept on truncation: the last shaping is γΦ(s_T) − Φ(s_T−1), not −Φ(s_T−1).
        assert info["shaping"] == pytest.approx(gamma * phi_last - phi_prev)
        assert reward == pytest.approx(info["sparse_reward"] + info["shaping"])
        assert info["sparse_reward"] == pytest.approx(-short_env.unwrapped.living_penalty)
    # The same episode up to step 500: only the TimeLimit's verdict differs.
    for (r_long, _, _, i_long), (r_short, _, _, i_short) in zip(long[:500], short, strict=True):
        assert r_long == r_short and np.array_equal(i_long["agent_pos"], i_short["agent_pos"])
    assert not long[499][2] and short[499][2]


# ------------------------------------------------------------------------------------------- the evaluation
_LENGTHS = (5, 30, None)  # goal 0 ends with success after 5 steps, goal 1 after 30, goal 2 never


class _GoalCycleEnv(gym.Env):
    """Goals cycle 0, 1, 2 from a seeded reset (like CrossMaze's eval split); goal g succeeds after
    ``_LENGTHS[g]`` steps. ``steps_taken`` counts every env step of every instance (the evaluation's cost)."""

    steps_taken = 0

    def __init__(self, reward: str = "sparse") -> None:  # the evaluator asks every env for reward="sparse"
        self.observation_space = spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
        self.action_space = spaces.Discrete(3)
        self.held_out_goal = 2
        self._counter = 0
        self._goal = 0
        self._t = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if seed is not None:
            self._counter = 0
        self._goal, self._counter, self._t = self._counter % 3, self._counter + 1, 0
        return np.zeros(1, np.float32), {"goal_index": self._goal}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        type(self).steps_taken += 1
        self._t += 1
        done = _LENGTHS[self._goal] == self._t
        info = {"goal_index": self._goal, "is_success": done, "sparse_reward": 1.0 if done else -0.01}
        return np.zeros(1, np.float32), info["sparse_reward"], done, False, info


_CYCLE = "Test/GoalCycle-v0"
if _CYCLE not in gym.registry:
    gym.register(_CYCLE, entry_point=_GoalCycleEnv, max_episode_steps=40)


class _Idle:
    """``model.predict``-compatible: always action 0 (the fake's episodes do not depend on actions)."""

    num_timesteps = 100

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False) -> Any:
        return np.zeros(len(obs), dtype=np.int64), state


def _evaluate_fake(tmp_path: Path, **limits: int) -> dict[str, dict[str, str]]:
    split = EvalSplit(_CYCLE, {}, "eval", per_goal=True, held_out_kwarg="held_out_goal")
    # Protocol version 1: 3 lanes of whole goal cycles from the env's own cycle (this fake has no reset options).
    evaluator = HeldOutEvaluator(split, {}, max_episode_steps=env_episode_limit(_CYCLE), episodes=3,
                                 deterministic=False, seed=0, csv_path=tmp_path / "eval.csv", tight_limit=10,
                                 held_out_goal=2, version=1, **limits)
    _GoalCycleEnv.steps_taken = 0
    try:
        evaluator.evaluate(_Idle())
    finally:
        evaluator.close()
    assert _GoalCycleEnv.steps_taken <= evaluator.protocol.step_budget
    with (tmp_path / "eval.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == EVAL_COLUMNS
    for row in rows:
        assert int(row["n_finished"]) + int(row["n_unfinished"]) == int(row["n_episodes"])
    return {row["goal"]: row for row in rows}


def test_episodes_the_evaluation_stops_count_as_failures_at_the_full_limit(tmp_path: Path) -> None:
    rows = _evaluate_fake(tmp_path, episode_limit=20)  # full limit 40: goal 1 (30 steps) and goal 2 are cut at 20
    assert {g: int(rows[g]["n_episodes"]) for g in ("0", "1", "2", "train", "held_out", "all")} == {
        "0": 3, "1": 3, "2": 3, "train": 6, "held_out": 3, "all": 9}
    assert rows["0"]["success_rate"] == rows["0"]["success_tight"] == "1.0" and rows["0"]["n_unfinished"] == "0"
    for goal in ("1", "2"):
        assert float(rows[goal]["success_rate"]) == 0.0 and rows[goal]["n_unfinished"] == "3"
        assert float(rows[goal]["episode_length"]) == float(rows[goal]["episode_length_median"]) == 40.0
    everything = rows["all"]
    assert float(everything["success_rate"]) == pytest.approx(1 / 3)
    assert float(everything["episode_length"]) == pytest.approx((3 * 5 + 6 * 40) / 9, abs=1e-3)
    assert float(everything["episode_length_median"]) == 40.0
    assert (everything["n_finished"], everything["n_unfinished"]) == ("3", "6")
    assert (everything["max_episode_steps"], everything["episode_limit"], everything["tight_limit"]) == (
        "40", "20", "10")
    # Goal 0 ends by termination; the evaluation cuts goals 1 and 2 (truncation).
    assert [float(rows[g]["terminated_rate"]) for g in ("0", "1", "2")] == [1.0, 0.0, 0.0]
    assert float(everything["terminated_rate"]) == pytest.approx(1 / 3, abs=1e-6)


def test_with_the_full_limit_nothing_is_unfinished_and_success_within_the_tight_limit_differs(
        tmp_path: Path) -> None:
    rows = _evaluate_fake(tmp_path)  # default episode limit 5,000 is capped at the env's 40
    assert rows["1"]["success_rate"] == "1.0" and float(rows["1"]["success_tight"]) == 0.0  # 30 steps > 10
    assert float(rows["2"]["success_rate"]) == 0.0 and float(rows["2"]["episode_length"]) == 40.0
    assert rows["2"]["n_finished"] == "3", "a time-out at the env's own limit is a finished failure"
    assert rows["all"]["n_unfinished"] == "0" and rows["all"]["episode_limit"] == "40"
    assert float(rows["train"]["success_rate"]) == 1.0 and float(rows["train"]["success_tight"]) == 0.5
    assert float(rows["2"]["terminated_rate"]) == 0.0, "a time-out at the env's own limit is a truncation"


class _WrongTouchEnv(_GoalCycleEnv):
    """Goal 2's episodes terminate after 7 steps without success, as touching the wrong object in a room does."""

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        obs, reward, done, truncated, info = super().step(action)
        if self._goal == 2 and self._t == 7:
            done, reward = True, -1.0
            info.update(is_success=False, sparse_reward=reward)
        return obs, reward, done, truncated, info


_WRONG = "Test/WrongTouch-v0"
if _WRONG not in gym.registry:
    gym.register(_WRONG, entry_point=_WrongTouchEnv, max_episode_steps=40)


def test_terminated_rate_counts_failed_terminations_so_success_over_it_is_the_touch_accuracy(
        tmp_path: Path) -> None:
    split = EvalSplit(_WRONG, {}, "eval", per_goal=True, held_out_kwarg="held_out_goal")
    evaluator = HeldOutEvaluator(split, {}, max_episode_steps=40, episodes=3, deterministic=False, seed=0,
                                 csv_path=tmp_path / "eval.csv", tight_limit=10, held_out_goal=2, version=1)
    try:
        evaluator.evaluate(_Idle())
    finally:
        evaluator.close()
    with (tmp_path / "eval.csv").open() as f:
        rows = {row["goal"]: row for row in csv.DictReader(f)}
    assert (rows["2"]["success_rate"], rows["2"]["terminated_rate"]) == ("0.0", "1.0")
    assert float(rows["2"]["episode_length"]) == 7.0
    everything = rows["all"]  # goals 0 and 1 succeed, goal 2 touches the wrong object: accuracy 2/3
    assert float(everything["terminated_rate"]) == 1.0
    assert float(everything["success_rate"]) / float(everything["terminated_rate"]) == pytest.approx(2 / 3, abs=1e-5)


def test_the_protocol_of_the_mazes_is_bounded_and_the_rooms_keep_their_limit() -> None:
    cross = eval_protocol(get_spec("Tolman/CrossMaze-v0").eval_split.resolved("Tolman/CrossMaze-v0"),
                          env_episode_limit("Tolman/CrossMaze-v0"), 12)
    assert (cross.max_episode_steps, cross.episode_limit, cross.tight_limit) == (20_000, 5_000, 500)
    assert cross.episodes == 12 and cross.step_budget == 60_000
    shorter = eval_protocol(EvalSplit("Tolman/CrossMaze-v0", per_goal=True),
                            env_episode_limit("Tolman/CrossMaze-v0", {"max_episode_steps": 300}), 12)
    assert (shorter.max_episode_steps, shorter.episode_limit, shorter.tight_limit) == (300, 300, 300)
    room = eval_protocol(EvalSplit("Tolman/RoomUnseen-v0"), env_episode_limit("Tolman/RoomSeen-v0"), 40)
    assert (room.max_episode_steps, room.episode_limit, room.tight_limit, room.episodes) == (50, 50, 50, 40)


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"episode_limit": 0}, "episode_limit"), ({"tight_limit": -5}, "tight_limit"), ({"episode_limit": 2.5},
                                                                                    "episode_limit"),
])
def test_bad_evaluation_limits_name_the_argument(kwargs: dict[str, Any], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        eval_protocol(EvalSplit("Tolman/CrossMaze-v0"), 20_000, 12, **kwargs)


# -------------------------------------------------------------------------------- switches in long episodes
FAKE = "Fake/LongEpisodes-v0"
if FAKE not in gym.registry:
    gym.register(FAKE, entry_point="tolman.testing:FakeMazeEnv")

_FAKE_RECIPE = """
"*":
  policy: MlpLstmPolicy
  n_steps: 64
  batch_size: 128
  n_epochs: 1
  policy_kwargs: {lstm_hidden_size: 8, shared_lstm: true, enable_critic_lstm: false, net_arch: []}
  eval: {episodes: 2}
"""


def test_long_episodes_switch_at_their_boundary_and_the_limit_kwarg_reaches_gym_make(tmp_path: Path) -> None:
    """1,000-step episodes cut by ``max_episode_steps=600`` (passed like ``--env-kwargs``): T = 200 falls in
    every env's first episode, many rollouts before its end, and each env switches only there, at 2 × 600."""
    recipe = tmp_path / "fake.yaml"
    recipe.write_text(_FAKE_RECIPE)
    out = tmp_path / "run"
    train(TrainConfig(env_id=FAKE, schedule="s2d@200", steps=1280, out=out, recipe=str(recipe), n_envs=2,
                      vec_env="dummy", eval_every=0, progress=False,
                      env_kwargs={"episode_length": 1000, "max_episode_steps": 600}))
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["env"]["max_episode_steps"] == 600
    assert manifest["schedule"]["switch_rule"] == SWITCH_RULE and SWITCH_RULE.startswith("episode_boundary")
    assert sorted((s["env"], s["step"], s["mode"]) for s in manifest["stage_switches"]) == [
        (0, 1200, "dense"), (1, 1200, "dense")]
    assert manifest["evaluation"]["max_episode_steps"] == manifest["evaluation"]["episode_limit"] == 600
    with (out / "eval.csv").open() as f:
        (row,) = list(csv.DictReader(f))
    assert (row["n_episodes"], row["n_finished"], row["n_unfinished"]) == ("2", "2", "0")
    assert float(row["episode_length"]) == 600.0


# ------------------------------------------------------------------------------------------- bench horizon
def test_the_horizon_walk_is_the_env_episode(make_env) -> None:
    """``random_walk`` (motion model and task, no rendering) ends where ``env.step`` would, with the same verdict."""
    env = make_env("Tolman/CrossMaze-v0", split="eval", **TINY)
    for seed in (0, 1):
        _, steps = drive(env, seed=seed)
        actions = [s.action for s in steps]
        assert steps[-1].terminated and steps[-1].info["is_success"]
        env.reset(seed=seed)
        env.unwrapped._yaw = (round(env.unwrapped._yaw / (np.pi / 2)) % 4) * (np.pi / 2)  # as drive snaps it
        assert random_walk(env, actions + [0] * 50) == (len(actions), True)
    env.reset(seed=5)
    actions = np.random.default_rng(0).integers(3, size=400)
    start = env.unwrapped._x, env.unwrapped._y, env.unwrapped._yaw
    length, success = random_walk(env, actions)
    end_pose = None
    for t, a in enumerate(actions, 1):
        _, _, terminated, truncated, info = env.step(int(a))
        if terminated:
            assert (t, info["is_success"]) == (length, success)
            break
    else:
        end_pose = env.unwrapped._x, env.unwrapped._y
        assert (length, success) == (400, False) and end_pose != start[:2]


def test_horizon_reports_each_limit_up_to_the_registered_one() -> None:
    assert horizon_limits(20_000) == [500, 2_000, 5_000, 20_000]
    assert horizon_limits(50) == [50]
    assert horizon_limits(1_000, [500, 2_000]) == [500, 1_000]
    rows = measure_horizon("Tolman/CrossMaze-v0", episodes=6, seed=0)
    assert sorted({r.goal for r in rows}) == [0, 1, 2]
    for goal in (0, 1, 2):
        mine = sorted((r for r in rows if r.goal == goal), key=lambda r: r.max_episode_steps)
        assert [r.max_episode_steps for r in mine] == [500, 2_000, 5_000, 20_000]
        assert [r.registered for r in mine] == [False, False, False, True]
        assert all(r.random_episodes == 2 and 40 <= (r.shortest_steps or 0) <= 60 for r in mine)
        success = [r.random_success for r in mine]
        assert success == sorted(success), "success within L can only grow with L"
        assert all(r.random_mean_length <= r.max_episode_steps for r in mine)


def test_bench_horizon_rejects_a_bad_limit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["bench", "horizon", "--ids", "Tolman/RoomSeen-v0", "--limits", "0",
                     "--csv", str(tmp_path / "h.csv")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tolman: error:") and "--limits" in err and "\n" not in err
    assert not (tmp_path / "h.csv").exists()
