"""Reward schedules: parsing, transition points, and exact episode-boundary switching in SB3."""

from __future__ import annotations

import functools
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from sb3_contrib import RecurrentPPO
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from tolman.agents.train.schedule_callback import RewardScheduleCallback
from tolman.agents.train.transition_points import resolve_c_points, schedule_for_env
from tolman.registry import get_spec
from tolman.schedules import BUILTIN_SCHEDULES, STAGE_MODES, Schedule, parse_schedule, parse_steps
from tolman.testing import FakeMazeEnv

LENGTHS = (7, 11, 13)  # distinct episode lengths so each env's boundaries differ
C_POINTS = (10, 20, 30)


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    # The machine's cores are shared; tiny nets gain nothing from intra-op threads.
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


# ---------------------------------------------------------------------------------------------- parsing


@pytest.mark.parametrize(
    ("spec", "stages", "steps", "intrinsic"),
    [
        ("sparse", ("sparse",), (), None),
        ("dense", ("dense",), (), None),
        ("rnd", ("sparse",), (), "rnd"),
        ("s2d-c1", ("sparse", "dense"), (10,), None),
        ("s2d-c2", ("sparse", "dense"), (20,), None),
        ("s2d-c3", ("sparse", "dense"), (30,), None),
        ("d2s-c1", ("dense", "sparse"), (10,), None),
        ("d2s-c2", ("dense", "sparse"), (20,), None),
        ("d2s-c3", ("dense", "sparse"), (30,), None),
    ],
)
def test_builtin_schedules(spec, stages, steps, intrinsic):
    sched = parse_schedule(spec, total_steps=100, c_points=C_POINTS)
    assert (sched.name, sched.stages, sched.switch_steps, sched.intrinsic) == (spec, stages, steps, intrinsic)


def test_builtin_list_is_complete():
    assert set(BUILTIN_SCHEDULES) == {"sparse", "dense", "rnd"} | {
        f"{d}-c{k}" for d in ("s2d", "d2s") for k in (1, 2, 3)
    }
    assert STAGE_MODES == ("sparse", "dense", "none", "goal")


@pytest.mark.parametrize(
    ("spec", "total", "stages", "steps"),
    [
        ("s2d@250000", 1_000_000, ("sparse", "dense"), (250_000,)),
        ("d2s@1.5M", 2_000_000, ("dense", "sparse"), (1_500_000,)),
        ("s2d@250k", 1_000_000, ("sparse", "dense"), (250_000,)),
        (" S2D@1e5 ", 1_000_000, ("sparse", "dense"), (100_000,)),
        ("sparse>dense@100>sparse@300", 1000, ("sparse", "dense", "sparse"), (100, 300)),
        ("dense > sparse@2_000", 10_000, ("dense", "sparse"), (2000,)),
        ("sparse>dense@1M>sparse@2.5M", 10_000_000, ("sparse", "dense", "sparse"), (1_000_000, 2_500_000)),
    ],
)
def test_custom_schedules(spec, total, stages, steps):
    sched = parse_schedule(spec, total_steps=total)
    assert sched.stages == stages
    assert sched.switch_steps == steps
    assert sched.intrinsic is None
    assert sched.name == spec.strip()


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("250000", 250_000),
        ("250k", 250_000),
        ("1M", 1_000_000),
        ("1.5M", 1_500_000),
        ("1e6", 1_000_000),
        ("2.5e3", 2500),
        ("1_000", 1000),
        ("0.5k", 500),
        ("3G", 3_000_000_000),
    ],
)
def test_parse_steps(text, value):
    assert parse_steps(text) == value


@pytest.mark.parametrize(
    ("text", "match"),
    [("-5", "negative"), ("1.5", "whole number"), ("abc", "cannot parse"), ("", "cannot parse")],
)
def test_parse_steps_errors(text, match):
    with pytest.raises(ValueError, match=match):
        parse_steps(text)


def test_stage_at_boundaries():
    sched = parse_schedule("sparse>dense@100>sparse@300", total_steps=1000)
    expected = {0: 0, 99: 0, 100: 1, 101: 1, 299: 1, 300: 2, 301: 2, 999: 2}
    assert {step: sched.stage_at(step) for step in expected} == expected
    assert [sched.mode_at(s) for s in (99, 100, 299, 300)] == ["sparse", "dense", "dense", "sparse"]
    assert parse_schedule("dense", total_steps=10).stage_at(10**9) == 0


def test_schedule_dict_round_trip():
    sched = parse_schedule("rnd", total_steps=10)
    assert sched.to_dict() == {"name": "rnd", "stages": ["sparse"], "switch_steps": [], "intrinsic": "rnd"}
    multi = parse_schedule("sparse>dense@100>sparse@300", total_steps=1000)
    assert Schedule.from_dict(multi.to_dict()) == multi


@pytest.mark.parametrize(
    ("spec", "total", "c_points", "match"),
    [
        ("s2d@-5", 100, None, r"schedule 's2d@-5': step count '-5' is negative"),
        ("foo", 100, None, r"unknown schedule 'foo'.*known schedules: sparse, dense, rnd, s2d-c1"),
        ("s2d", 100, None, r"s2d needs a switch step"),
        ("sparse>dense@300>sparse@100", 1000, None, r"strictly increasing, got 300 then 100"),
        ("sparse>dense@100>sparse@100", 1000, None, r"strictly increasing, got 100 then 100"),
        ("s2d@100", 100, None, r"step 100 is >= total_steps=100.*never happen"),
        ("s2d-c3", 30, C_POINTS, r"step 30 is >= total_steps=30.*never happen"),
        ("sparse>dense", 100, None, r"stage 'dense' is missing '@T'"),
        ("s2d@", 100, None, r"missing step after '@'"),
        ("sparse>>dense@5", 100, None, r"empty stage at position 2"),
        ("dense>", 100, None, r"empty stage at position 2"),
        ("sparse>shaped@5", 100, None, r"unknown stage mode 'shaped'.*sparse, dense"),
        ("sparse@5>dense@10", 100, None, r"first stage 'sparse@5' starts at step 0"),
        ("", 100, None, r"empty schedule spec"),
        ("s2d@0", 100, None, r"must be > 0"),
        ("s2d@1.5", 100, None, r"not a whole number"),
        ("s2d@10x", 100, None, r"cannot parse step count '10x'"),
        ("dense", 0, None, r"total_steps must be a positive int, got 0"),
        ("dense", -10, None, r"total_steps must be a positive int"),
        ("s2d-c1", 100, None, r"no c_points were given"),
        ("s2d-c1", 100, (20, 10, 30), r"strictly increasing"),
    ],
)
def test_parse_errors(spec, total, c_points, match):
    with pytest.raises(ValueError, match=match):
        parse_schedule(spec, total_steps=total, c_points=c_points)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"stages": (), "switch_steps": ()}, "at least one stage"),
        ({"stages": ("sparse", "dense"), "switch_steps": ()}, "need 1 switch steps"),
        ({"stages": ("sparse", "wet"), "switch_steps": (5,)}, "unknown stage mode 'wet'"),
        ({"stages": ("sparse", "dense", "sparse"), "switch_steps": (5, 5)}, "strictly increasing"),
        ({"stages": ("sparse", "dense"), "switch_steps": (-1,)}, "must be > 0"),
    ],
)
def test_schedule_validates_itself(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Schedule(name="x", **kwargs)


# ------------------------------------------------------------------------------------ transition points


def test_specs_hold_paper_figures():
    for env_id in ("Tolman/CrossMaze-v0", "Tolman/Playroom-v0"):
        assert get_spec(env_id).budget.total_steps == 10_000_000
        assert get_spec(env_id).budget.c_points == (1_000_000, 2_000_000, 3_000_000)
    for env_id in ("Tolman/RoomSeen-v0", "Tolman/RoomUnseen-v0"):
        assert get_spec(env_id).budget.total_steps == 1_000_000
        assert get_spec(env_id).budget.c_points == (50_000, 100_000, 250_000)


@pytest.mark.parametrize(
    ("env_id", "steps", "expected"),
    [
        ("Tolman/CrossMaze-v0", 10_000_000, (1_000_000, 2_000_000, 3_000_000)),
        ("Tolman/CrossMaze-v0", 100_000, (10_000, 20_000, 30_000)),
        ("Tolman/CrossMaze-v0", 20_000_000, (2_000_000, 4_000_000, 6_000_000)),
        ("Tolman/Playroom-v0", 1_000_000, (100_000, 200_000, 300_000)),
        ("Tolman/Playroom-v0", 10, (1, 2, 3)),
        ("Tolman/RoomSeen-v0", 1_000_000, (50_000, 100_000, 250_000)),
        ("Tolman/RoomSeen-v0", 100_000, (5_000, 10_000, 25_000)),
        ("Tolman/RoomUnseen-v0", 200_000, (10_000, 20_000, 50_000)),
        ("Tolman/RoomUnseen-v0", 10, (1, 2, 3)),  # 0.5, 1, 2.5 -> lifted to stay >= 1 and increasing
        ("Tolman/RoomUnseen-v0", 30, (2, 3, 8)),  # 1.5 -> 2 (half-even), 3, 7.5 -> 8
    ],
)
def test_resolve_c_points(env_id, steps, expected):
    points = resolve_c_points(env_id, steps)
    assert points == expected
    assert 1 <= points[0] < points[1] < points[2]


def test_resolve_c_points_errors():
    with pytest.raises(ValueError, match=r"no transition points for env 'Fake/Maze-v0'.*Tolman/CrossMaze-v0"):
        resolve_c_points("Fake/Maze-v0", 1000)
    with pytest.raises(ValueError, match="steps must be a positive int"):
        resolve_c_points("Tolman/CrossMaze-v0", 0)


def test_schedule_for_env():
    sched = schedule_for_env("s2d-c2", "Tolman/CrossMaze-v0", 100_000)
    assert (sched.stages, sched.switch_steps) == (("sparse", "dense"), (20_000,))
    room = schedule_for_env("d2s-c3", "Tolman/RoomSeen-v0", 1_000_000)
    assert (room.stages, room.switch_steps) == (("dense", "sparse"), (250_000,))
    # Explicit specs need no table entry.
    assert schedule_for_env("s2d@50", "Fake/Maze-v0", 100).switch_steps == (50,)
    with pytest.raises(ValueError, match="no transition points"):
        schedule_for_env("s2d-c1", "Fake/Maze-v0", 100)


# ------------------------------------------------------------------------------------------ fake env


def test_fake_env_contract():
    from gymnasium.utils.env_checker import check_env

    check_env(FakeMazeEnv(obs_type="image"), skip_render_check=True)
    env = FakeMazeEnv(reward="sparse", episode_length=4)
    _, info = env.reset(seed=0)
    assert info["reward_mode"] == "sparse"
    env.set_reward("dense")
    for _ in range(4):  # the running episode keeps its mode
        _, reward, terminated, truncated, info = env.step(1)
        assert info["reward_mode"] == "sparse" and info["shaping"] == 0.0
        assert reward == info["sparse_reward"] + info["shaping"]
    assert truncated and not terminated
    _, info = env.reset()
    assert info["reward_mode"] == "dense"
    _, reward, *_, info = env.step(2)
    assert info["shaping"] != 0.0 and reward == pytest.approx(info["sparse_reward"] + info["shaping"])
    with pytest.raises(ValueError, match="reward must be one of"):
        env.set_reward("wet")
    # Seed-drawn lengths are reproducible: count the steps of 6 episodes, twice from the same seed.
    runs = []
    for _ in range(2):
        drawn = FakeMazeEnv(episode_length=(3, 9))
        drawn.reset(seed=123)
        lengths = []
        for _ in range(6):
            steps, truncated = 0, False
            while not truncated:
                *_, truncated, _ = drawn.step(0)
                steps += 1
            lengths.append(steps)
            drawn.reset()
        runs.append(lengths)
    assert runs[0] == runs[1]
    assert all(3 <= n <= 9 for n in runs[0]) and len(set(runs[0])) > 1


def test_fake_env_via_gym_make():
    env_id = "Fake/Maze-v0"
    if env_id not in gym.registry:
        gym.register(env_id, entry_point="tolman.testing:FakeMazeEnv")
    try:
        env = gym.make(env_id, reward="dense", episode_length=3)
        _, info = env.reset(seed=0)
        assert info["reward_mode"] == "dense"
        env.unwrapped.set_reward("sparse")
        env.close()
    finally:
        gym.registry.pop(env_id, None)


# ------------------------------------------------------------------------------------- SB3 harness


class Recorder(BaseCallback):
    """Splits every env's stream into episodes: start boundary, reset-info mode, step modes, shaping."""

    def __init__(self) -> None:
        super().__init__()
        self.episodes: list[list[dict[str, Any]]] = []
        self.ent_coefs: list[tuple[int, float]] = []

    def _reset_modes(self) -> list[str]:
        base = self.training_env
        while hasattr(base, "venv"):
            base = base.venv
        return [info["reward_mode"] for info in base.reset_infos]

    def _new_episode(self, env: int, start: int, mode: str) -> None:
        self.episodes[env].append({"start": start, "reset_mode": mode, "modes": [], "shaping": []})

    def _on_training_start(self) -> None:
        n = self.model.num_timesteps
        modes = self._reset_modes()
        self.episodes = [[] for _ in modes]
        # After learn()'s reset every episode starts at n; in a consecutive learn() the running
        # episodes started earlier, at a step this recorder never saw (None).
        fresh = bool(np.all(self.model._last_episode_starts))
        for i, mode in enumerate(modes):
            self._new_episode(i, n if fresh else None, mode)
        self.ent_coefs.append((n, float(self.model.ent_coef)))

    def _on_step(self) -> bool:
        n = self.model.num_timesteps
        reset_modes = None
        for i, (done, info) in enumerate(zip(self.locals["dones"], self.locals["infos"], strict=True)):
            self.episodes[i][-1]["modes"].append(info["reward_mode"])
            self.episodes[i][-1]["shaping"].append(info["shaping"])
            if done:
                reset_modes = reset_modes or self._reset_modes()
                self._new_episode(i, n, reset_modes[i])
        self.ent_coefs.append((n, float(self.model.ent_coef)))
        return True


def make_venv(reward: str = "sparse", kind: str = "dummy", lengths=LENGTHS, **kwargs: Any) -> VecEnv:
    fns = [functools.partial(FakeMazeEnv, reward=reward, episode_length=n, **kwargs) for n in lengths]
    if kind == "subproc":
        return SubprocVecEnv(fns, start_method="spawn")
    return DummyVecEnv(fns)


def make_ppo(venv: VecEnv, recurrent: bool = False, **kwargs: Any) -> PPO:
    common = {"n_steps": 8, "batch_size": 8 * venv.num_envs, "n_epochs": 1, "seed": 0, "device": "cpu"}
    if recurrent:
        return RecurrentPPO(
            "MlpLstmPolicy", venv, policy_kwargs={"lstm_hidden_size": 8, "net_arch": [8]}, **common, **kwargs
        )
    return PPO("MlpPolicy", venv, policy_kwargs={"net_arch": [8]}, **common, **kwargs)


def run(model, sched: Schedule, steps: int, reset_num_timesteps: bool = True, **cb_kwargs: Any):
    callback = RewardScheduleCallback(sched, **cb_kwargs)
    recorder = Recorder()
    model.learn(steps, callback=CallbackList([callback, recorder]), reset_num_timesteps=reset_num_timesteps)
    return callback, recorder


def boundaries(length: int, n_envs: int, start: int, until: int) -> list[int]:
    """Global steps at which an env of fixed ``length`` starts episodes (all envs reset at ``start``)."""
    return list(range(start + length * n_envs, until + 1, length * n_envs))


def expected_entries(sched: Schedule, lengths, start: int, until: int) -> list[tuple[int, int, int]]:
    """(stage, step, env) of every stage entry: each episode starting at b runs stage_at(b)."""
    entries = []
    for env, length in enumerate(lengths):
        stage = sched.stage_at(start)
        for b in boundaries(length, len(lengths), start, until):
            if sched.stage_at(b) != stage:
                stage = sched.stage_at(b)
                entries.append((stage, b, env))
    return sorted(entries, key=lambda e: (e[1], e[2]))


def assert_episodes_follow(sched: Schedule, recorder: Recorder) -> None:
    """Every episode has a single mode, equal to its reset mode and to the schedule's mode at its start."""
    for env_episodes in recorder.episodes:
        for ep in env_episodes:
            if not ep["modes"]:
                continue  # the episode that began at the final step
            assert set(ep["modes"]) == {ep["reset_mode"]}, ep
            if ep["start"] is not None:
                assert ep["reset_mode"] == sched.mode_at(ep["start"]), ep
            if ep["reset_mode"] == "sparse":
                assert all(s == 0.0 for s in ep["shaping"])
            else:
                assert any(s != 0.0 for s in ep["shaping"])


def as_tuples(switches: list[dict[str, Any]]) -> list[tuple[int, int, int]]:
    return [(e["stage"], e["step"], e["env"]) for e in switches]


# ----------------------------------------------------------------------------------- switch exactness


@pytest.mark.parametrize("switch", [3, 100, 105, 117, 132])  # 105/117/132 are exact boundaries of envs 0/2/1
def test_s2d_switches_at_first_boundary_at_or_after_t(switch):
    sched = parse_schedule(f"s2d@{switch}", total_steps=1000)
    total = 192
    model = make_ppo(make_venv("sparse"))
    callback, recorder = run(model, sched, total)
    n = model.num_timesteps
    assert n == total
    expected = expected_entries(sched, LENGTHS, 0, n)
    assert as_tuples(callback.stage_switches) == expected
    # One entry per env, at that env's first boundary >= T (computed independently of the helper).
    for env, length in enumerate(LENGTHS):
        first = next(b for b in boundaries(length, 3, 0, n) if b >= switch)
        assert [e["step"] for e in callback.stage_switches if e["env"] == env] == [first]
    assert {e["mode"] for e in callback.stage_switches} == {"dense"}
    assert_episodes_follow(sched, recorder)
    assert callback.forced_resets == 0


def test_switch_exact_with_subproc_spawn():
    sched = parse_schedule("sparse>dense@40>sparse@105", total_steps=1000)
    venv = make_venv("sparse", kind="subproc")
    try:
        model = make_ppo(venv)
        callback, recorder = run(model, sched, 168)
        expected = expected_entries(sched, LENGTHS, 0, model.num_timesteps)
        assert as_tuples(callback.stage_switches) == expected
        assert len(expected) == 6  # two switches per env
        assert_episodes_follow(sched, recorder)
    finally:
        venv.close()


@pytest.mark.parametrize(
    ("spec", "first_mode", "order"),
    [
        ("d2s@60", "dense", ["dense", "sparse"]),
        ("s2d@60", "sparse", ["sparse", "dense"]),
        ("sparse>dense@40>sparse@100", "sparse", ["sparse", "dense", "sparse"]),
        ("dense>sparse@30>dense@90", "dense", ["dense", "sparse", "dense"]),
    ],
)
def test_stage_order(spec, first_mode, order):
    sched = parse_schedule(spec, total_steps=1000)
    model = make_ppo(make_venv(RewardScheduleCallback(sched).initial_mode(0)))
    callback, recorder = run(model, sched, 168)
    assert sched.stages[0] == first_mode
    for env, episodes in enumerate(recorder.episodes):
        modes = [ep["reset_mode"] for ep in episodes if ep["modes"]]
        collapsed = [m for k, m in enumerate(modes) if k == 0 or m != modes[k - 1]]
        assert collapsed == order, (env, modes)
        assert [e["stage"] for e in callback.stage_switches if e["env"] == env] == list(range(1, len(order)))
    assert_episodes_follow(sched, recorder)


def test_two_switches_in_one_episode_go_straight_to_last_stage():
    # Env 2 (length 13 -> boundaries 39, 78) sees both T=40 and T=50 inside one episode.
    sched = parse_schedule("sparse>dense@40>sparse@50", total_steps=1000)
    model = make_ppo(make_venv("sparse"))
    callback, recorder = run(model, sched, 96)
    env2 = [(e["stage"], e["step"]) for e in callback.stage_switches if e["env"] == 2]
    assert env2 == [(2, 78)]
    assert as_tuples(callback.stage_switches) == expected_entries(sched, LENGTHS, 0, model.num_timesteps)
    assert_episodes_follow(sched, recorder)


def test_recurrent_ppo():
    sched = parse_schedule("s2d@50", total_steps=1000)
    model = make_ppo(make_venv("sparse"), recurrent=True)
    callback, recorder = run(model, sched, 96)
    assert as_tuples(callback.stage_switches) == expected_entries(sched, LENGTHS, 0, model.num_timesteps)
    assert_episodes_follow(sched, recorder)


def test_logger_records_stage():
    class Capture(KVWriter):
        def __init__(self) -> None:
            self.rows: list[tuple[int, dict[str, Any]]] = []

        def write(self, key_values, key_excluded, step=0) -> None:
            self.rows.append((step, dict(key_values)))

    capture = Capture()
    model = make_ppo(make_venv("sparse"))
    model.set_logger(Logger(folder=None, output_formats=[capture]))
    sched = parse_schedule("s2d@50", total_steps=1000)
    run(model, sched, 120)
    stages = {step: row["schedule/stage"] for step, row in capture.rows if "schedule/stage" in row}
    assert stages == {24: 0, 48: 0, 72: 1, 96: 1, 120: 1}


# --------------------------------------------------------------------------------------------- guards


def test_env_ignoring_set_reward_is_detected():
    sched = parse_schedule("s2d@30", total_steps=1000)
    model = make_ppo(make_venv("sparse", ignore_set_reward=True))
    with pytest.raises(RuntimeError, match=r"reports reward_mode 'sparse'.*expects 'dense'"):
        run(model, sched, 96)


def test_wrong_initial_mode_and_ignored_set_reward_is_detected():
    sched = parse_schedule("dense", total_steps=1000)
    model = make_ppo(make_venv("sparse", ignore_set_reward=True))
    with pytest.warns(UserWarning, match="re-resetting"):
        with pytest.raises(RuntimeError, match="set_reward contract"):
            run(model, sched, 24)


def test_entropy_schedule():
    sched = parse_schedule("s2d@60", total_steps=1000)
    model = make_ppo(make_venv("sparse"), ent_coef=0.5)
    callback, recorder = run(model, sched, 120, ent_before=0.1, ent_after=0.01)
    assert recorder.ent_coefs[0] == (0, 0.1)  # set at training start, before the first update
    for step, coef in recorder.ent_coefs:
        assert coef == (0.1 if step < 60 else 0.01), step
    assert model.ent_coef == 0.01
    assert callback.current_stage == 1 and RewardScheduleCallback(sched).current_stage == 0
    with pytest.raises(ValueError, match="ent_before must be >= 0"):
        RewardScheduleCallback(sched, ent_before=-1.0)


# --------------------------------------------------------------------------------------------- resume


@pytest.mark.parametrize("built_right", [True, False])
def test_resume_past_t_starts_in_later_stage(built_right):
    sched = parse_schedule("s2d@100", total_steps=1000)
    start = 150
    earlier = [{"stage": 1, "mode": "dense", "step": 105 + i, "env": i} for i in range(3)]
    reward = sched.mode_at(start) if built_right else "sparse"
    venv = make_venv(reward)
    model = make_ppo(venv)
    model.num_timesteps = start
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        callback, recorder = run(model, sched, 72, reset_num_timesteps=False, stage_switches=earlier)
    assert model.num_timesteps == start + 72
    assert callback.stage_switches == earlier  # preserved, nothing duplicated or added
    assert all(
        ep["reset_mode"] == "dense" and set(ep["modes"]) <= {"dense"}
        for episodes in recorder.episodes
        for ep in episodes
    )
    assert callback.forced_resets == (0 if built_right else 1)
    assert venv.get_attr("reset_count") == [
        1 + (not built_right) + len(boundaries(n, 3, start, start + 72)) for n in LENGTHS
    ]
    assert any("re-resetting" in str(w.message) for w in caught) == (not built_right)


def test_resume_between_switches_appends_once():
    sched = parse_schedule("sparse>dense@50>sparse@200", total_steps=1000)
    start = 120
    earlier = [{"stage": 1, "mode": "dense", "step": 51 + i, "env": i} for i in range(3)]
    future = [{"stage": 2, "mode": "sparse", "step": 999, "env": 0}]  # from beyond the checkpoint: dropped
    model = make_ppo(make_venv(sched.mode_at(start)))
    model.num_timesteps = start
    callback, recorder = run(model, sched, 144, reset_num_timesteps=False, stage_switches=earlier + future)
    expected = expected_entries(sched, LENGTHS, start, model.num_timesteps)
    assert [e[0] for e in expected] == [2, 2, 2]
    assert callback.stage_switches[:3] == earlier
    assert as_tuples(callback.stage_switches[3:]) == expected
    assert_episodes_follow(sched, recorder)


def test_split_learn_matches_single_learn():
    sched = parse_schedule("sparse>dense@40>sparse@100", total_steps=1000)
    single = make_ppo(make_venv("sparse"))
    whole, _ = run(single, sched, 168)

    split = make_ppo(make_venv("sparse"))
    first, _ = run(split, sched, 72)  # stops at 72, mid-episode for every env, after T_1
    second, recorder = run(split, sched, 96, reset_num_timesteps=False, stage_switches=first.stage_switches)
    assert split.num_timesteps == single.num_timesteps == 168
    assert second.stage_switches == whole.stage_switches
    assert second.forced_resets == 0
    assert_episodes_follow(sched, recorder)
