"""The goal-use probe: the rooms' ``info["touched"]``, the goal-shift wrapper and the scoring of both passes."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from test_leaderboard import fake_run

import tolman  # noqa: F401  (registers the ids)
from tolman.agents.leaderboard.tables import GOAL_USE_COLUMNS, build_board, collect
from tolman.agents.rundir.files import atomic_write_csv
from tolman.probes.goal_use import COLUMNS, GoalShift, goal_use, score
from tolman.probes.loader import ProbeRun
from tolman.probes.trajectory import Episode

ROOMS = ["Tolman/RoomSeen-v0", "Tolman/FourObjects-Level1-v0"]


def _walk_into(env: gym.Env, kind: int) -> tuple[float, dict]:
    """Put the agent 0.5 m west of object ``kind``, facing it, and step forward into it."""
    room = env.unwrapped
    ox, oy = room._episode.extra["objects"][kind]
    room._x, room._y, room._yaw = ox - 0.5, oy, 0.0
    _, reward, terminated, truncated, info = env.step(0)
    assert terminated and not truncated
    return reward, info


@pytest.mark.parametrize("env_id", ROOMS)
def test_touched_names_the_object_that_ended_the_episode(env_id: str) -> None:
    env = gym.make(env_id, obs_width=16, obs_height=16)
    n_objects = 0
    try:
        for seed in range(3):
            _, info = env.reset(seed=seed)
            assert info["touched"] == -1
            n_objects = len(env.unwrapped._episode.extra["objects"])
            for kind in range(n_objects):
                env.reset(seed=seed)
                goal = env.unwrapped._episode.goal_index
                reward, info = _walk_into(env, kind)
                assert info["touched"] == kind
                assert info["is_success"] == (kind == goal) and (reward > 0) == (kind == goal)
    finally:
        env.close()
    assert n_objects == (2 if "Room" in env_id else 4)


@pytest.mark.parametrize("env_id", ROOMS)
def test_goal_shift_shows_the_next_goal_and_the_env_pays_the_true_one(env_id: str) -> None:
    plain, shifted = gym.make(env_id, obs_width=16, obs_height=16), GoalShift(gym.make(env_id, obs_width=16,
                                                                                      obs_height=16), 1)
    try:
        n = shifted.n_goals
        for seed in range(4):
            obs, info = plain.reset(seed=seed)
            shown, shown_info = shifted.reset(seed=seed)
            assert int(shown["goal"]) == (int(obs["goal"]) + 1) % n
            assert shown_info["goal_index"] == info["goal_index"] == int(obs["goal"])
            np.testing.assert_array_equal(shown["image"], obs["image"])
            target = info["goal_index"]
            reward, step_info = _walk_into(shifted, target)
            assert step_info["is_success"] and reward > 0, "the env still pays for the true target"
    finally:
        plain.close()
        shifted.close()


def test_goal_shift_refuses_an_env_without_a_discrete_goal() -> None:
    env = gym.make("Tolman/CrossMaze-v0", obs_width=16, obs_height=16)
    try:
        with pytest.raises(ValueError, match="goal-use needs a Dict observation with a Discrete 'goal' key"):
            GoalShift(env, 1)
    finally:
        env.close()


def test_goal_use_refuses_a_maze_run_before_playing(tmp_path: Path) -> None:
    run = ProbeRun(tmp_path, {"env": {"id": "Tolman/CrossMaze-v0", "kwargs": {"obs_width": 16, "obs_height": 16}}},
                   [])
    with pytest.raises(ValueError, match="goal-use needs a Dict observation"):
        goal_use(run, [0], episodes=2, progress=False)
    assert not (tmp_path / "probes").exists()


def _episodes(outcomes: list[tuple[int, int]]) -> list[Episode]:
    """Episodes from (true goal, touched object) pairs."""
    return [Episode([], [0], [np.zeros(2)], [0.0], [goal], [np.zeros(2)], np.zeros(2), touched == goal,
                    {"touched": touched}) for goal, touched in outcomes]


def test_a_goal_blind_policy_scores_zero_and_a_goal_follower_one() -> None:
    layouts = [(0, 0), (1, 0), (0, 1), (1, 1), (0, 0), (1, -1)]  # true goal, object met first (-1: nothing)
    blind = score(100, 2, _episodes(layouts), _episodes(layouts))  # the same touches under either goal
    assert [r["goal_shift"] for r in blind] == [0, 1]
    assert blind[0]["n_touched"] == 5 and blind[0]["true_target"] == 3 and blind[0]["goal_use"] == 0.0
    assert blind[0]["true_share"] == blind[1]["true_share"] == pytest.approx(0.6)
    assert blind[0]["true_share_ci_low"] < 0.6 < blind[0]["true_share_ci_high"]
    # A follower touches the shown target: the true one with the true goal, the other one when shifted.
    follower = score(100, 2, _episodes([(g, g) for g, _ in layouts]),
                     _episodes([(g, (g + 1) % 2) for g, _ in layouts]))
    assert follower[0]["goal_use"] == 1.0 and follower[1]["shown_share"] == 1.0 and follower[1]["true_share"] == 0.0
    # Four objects: the shifted goal points at object (g + 1) mod 4.
    four = score(0, 4, _episodes([(3, 3), (2, 2)]), _episodes([(3, 0), (2, 3)]))
    assert four[1]["shown_target"] == 2 and four[0]["goal_use"] == 1.0


def test_a_pass_without_touches_has_no_share() -> None:
    rows = score(0, 2, _episodes([(0, -1), (1, -1)]), _episodes([(0, 1)]))
    assert rows[0]["n_touched"] == 0 and rows[0]["true_share"] is None and rows[0]["goal_use"] is None
    assert math.isclose(rows[1]["true_share"], 0.0)


def test_the_plot_is_written_from_the_rows(tmp_path: Path) -> None:
    from tolman.probes.goal_use import plot

    run = ProbeRun(tmp_path, {"env": {"id": "Tolman/RoomSeen-v0", "kwargs": {}}, "run_name": "r"}, [])
    rows = score(0, 2, _episodes([(0, 0), (1, 0)]), _episodes([(0, 1), (1, 1)]))
    rows += score(100, 2, _episodes([(0, 0), (1, -1)]), _episodes([(0, 0)]))
    out = plot(tmp_path / "goal_use.png", run, rows, 2)
    assert out.is_file() and out.stat().st_size > 0


def test_the_leaderboard_reads_goal_use_at_the_final_step_only(tmp_path: Path) -> None:
    blind = _episodes([(0, 0), (1, 0)])
    follower = (_episodes([(0, 0), (1, 1)]), _episodes([(0, 1), (1, 0)]))
    for seed, passes in enumerate([(blind, blind), follower, follower]):
        run = fake_run(tmp_path / "runs", "dense", seed, [0.0, 0.5], steps=100)
        atomic_write_csv(run / "probes" / "goal_use.csv", score(50, 2, *follower) + score(100, 2, *passes), COLUMNS)
    stale = fake_run(tmp_path / "runs", "sparse", 0, [0.0, 0.5], steps=100)
    atomic_write_csv(stale / "probes" / "goal_use.csv", score(50, 2, *follower), COLUMNS)  # an earlier checkpoint
    runs, _ = collect([tmp_path / "runs"])
    by = {(r["schedule"], r["seed"]): r for r in runs}
    assert (by[("dense", 0)]["goal_use"], by[("dense", 0)]["goal_use_n_touched"]) == (0.0, 2)
    assert by[("dense", 0)]["goal_use_value_gap"] is None  # rows scored without the critic's values
    assert by[("dense", 1)]["goal_use"] == 1.0
    assert all(by[("sparse", 0)][c] is None for c in GOAL_USE_COLUMNS)
    board = {(r["schedule"], r["metric"]): r for r in build_board(runs, reps=200).rows}
    assert board[("dense", "goal_use")]["n_runs"] == 3 and ("sparse", "goal_use") not in board


def test_the_value_columns_average_the_critic_before_each_kind_of_touch() -> None:
    played = _episodes([(0, 0), (1, 1), (0, 1), (1, -1)])  # target, target, wrong, nothing
    rows = score(0, 2, played, played, last_values=([10.0, 8.0, -1.0, 99.0], [1.0, 1.0, 3.0, 99.0]))
    assert (rows[0]["value_before_target"], rows[0]["value_before_wrong"], rows[0]["value_gap"]) == (9.0, -1.0, 10.0)
    assert rows[1]["value_gap"] == -2.0, "a critic that reads the shifted goal expects less from the true target"
    no_wrong = score(0, 2, _episodes([(0, 0)]), _episodes([(0, 0)]), last_values=([5.0], [5.0]))
    assert no_wrong[0]["value_before_wrong"] is None and no_wrong[0]["value_gap"] is None
    blind = score(0, 2, played, played)
    assert all(blind[0][c] is None for c in ("value_before_target", "value_before_wrong", "value_gap"))
    with pytest.raises(ValueError, match="last_values has 1 values for 4 episodes"):
        score(0, 2, played, played, last_values=([1.0], [1.0, 2.0, 3.0, 4.0]))


def test_goal_use_on_a_checkpoint_replays_its_critic(tmp_path: Path) -> None:
    import torch
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from tolman.agents.learners.networks import CompactCNN
    from tolman.probes.replay import critic_values
    from tolman.probes.trajectory import Trajectory, play_episodes

    kwargs = {"obs_width": 16, "obs_height": 16, "max_episode_steps": 40}
    env = DummyVecEnv([lambda: gym.make("Tolman/RoomSeen-v0", **kwargs)])
    model = RecurrentPPO("MultiInputLstmPolicy", env, n_steps=16, seed=0, device="cpu", policy_kwargs={
        "features_extractor_class": CompactCNN, "lstm_hidden_size": 8, "net_arch": [],
        "features_extractor_kwargs": {"features_dim": 8, "convs": [[4, 3, 2]]}})
    env.close()
    path = tmp_path / "checkpoints" / "step_0.zip"
    path.parent.mkdir()
    model.save(path)
    run = ProbeRun(tmp_path, {"env": {"id": "Tolman/RoomSeen-v0", "kwargs": kwargs}, "run_name": "tiny"}, [(0, path)])
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        rows = goal_use(run, [0], episodes=12, seed=3, progress=False)
        agent = run.load(0)
        replay_env = GoalShift(run.make_env("train"), 0)
        played = play_episodes(agent, replay_env, 12, 3)
        replay_env.close()
        trajectory = Trajectory.from_episodes(played)
        last = critic_values(agent, trajectory.obs, trajectory.episode_starts)[np.cumsum(trajectory.lengths) - 1]
    finally:
        torch.set_num_threads(threads)
    expected = score(0, 2, played, played, last_values=(list(last), list(last)))[0]
    assert rows[0]["n_touched"] == expected["n_touched"] > 0
    for column in ("value_before_target", "value_before_wrong"):
        assert rows[0][column] == pytest.approx(expected[column], abs=1e-5)
    assert rows[0]["value_before_target"] is not None or rows[0]["value_before_wrong"] is not None
    header = (tmp_path / "probes" / "goal_use.csv").read_text().splitlines()[0].split(",")
    assert header == list(COLUMNS) and header[-3:] == ["value_before_target", "value_before_wrong", "value_gap"]
    assert (tmp_path / "probes" / "goal_use.png").stat().st_size > 0


def test_the_leaderboard_reads_the_critics_gap_beside_goal_use(tmp_path: Path) -> None:
    played = _episodes([(0, 0), (1, 0)])  # a target touch and a wrong one
    for seed, (target, wrong) in enumerate([(10.0, -1.0), (8.0, 0.0), (4.5, 4.5)]):
        run = fake_run(tmp_path / "runs", "sparse", seed, [0.0, 0.5], steps=100)
        atomic_write_csv(run / "probes" / "goal_use.csv",
                         score(100, 2, played, played, last_values=([target, wrong], [wrong, target])), COLUMNS)
    runs, _ = collect([tmp_path / "runs"])
    assert sorted(r["goal_use_value_gap"] for r in runs) == [0.0, 8.0, 11.0]
    board = {r["metric"]: r for r in build_board(runs, reps=200).rows}
    assert board["goal_use_value_gap"]["n_runs"] == 3
