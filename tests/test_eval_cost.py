"""What a held-out evaluation costs, and that the savings change nothing they must not.

* Finished lanes are not stepped: every episode :func:`run_episodes` returns is the one the loop that stepped
  every lane to the end returned (a copy of that loop is the reference here), for the cross maze's split and a
  room's dict observations, under a seeded stochastic actor; and the env steps are the episodes' lengths.
* Protocol version 2 runs all the episodes of an evaluation side by side, lane ``i`` starting at goal ``i % 3``
  (CrossMaze's reset option ``eval_goal_offset``), so every goal still gets equal episodes; version 1 (every
  earlier run) is unchanged.
* Version 2 forwards only the running lanes (``compact``): an actor whose randomness and memory are its lanes' own
  plays every episode as in the full batch, the rows forwarded are the episodes' lengths, a model's LSTM state of
  a lane is untouched while it has no row, ``tolman evaluate``'s per-lane policies get their own lanes' rows, and
  an actor without ``lanes`` still gets the full batch.
"""

from __future__ import annotations

import csv
import math
import pickle
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
from torch.distributions import Categorical

import tolman  # noqa: F401  (registers the Tolman/* ids)
from tolman.agents.train.evaluation import (
    EVAL_PROTOCOL_VERSION,
    HeldOutEvaluator,
    ModelActor,
    env_episode_limit,
    eval_protocol,
    run_episodes,
    run_protocol_version,
)
from tolman.spec import EvalSplit

CROSS = "Tolman/CrossMaze-v0"
ROOM = "Tolman/RoomSeen-v0"
SMALL = {"obs_width": 24, "obs_height": 16}


# ------------------------------------------------------------------------------------------------ references
def all_lanes_run_episodes(actor: Any, venv: VecEnv, episodes: int, *, seed: int = 0,
                           cut_at: int | None = None) -> list[dict[str, Any]]:
    """``run_episodes`` as it was before finished lanes were skipped: every lane stepped until the slowest is
    done (kept verbatim as the reference)."""
    n = venv.num_envs
    per_env = max(1, math.ceil(episodes / n))
    venv.seed(seed)
    obs = venv.reset()
    last_infos: list[dict[str, Any]] = list(getattr(venv, "reset_infos", None) or [{} for _ in range(n)])
    starts = np.ones((n,), dtype=bool)
    done_count = np.zeros(n, dtype=int)
    returns = np.zeros(n)
    lengths = np.zeros(n, dtype=int)
    results: list[dict[str, Any]] = []
    while (done_count < per_env).any():
        actions = actor.act(obs, starts, last_infos)
        obs, _, dones, infos = venv.step(actions)
        reset_infos = getattr(venv, "reset_infos", None)
        for i in range(n):
            returns[i] += float(infos[i].get("sparse_reward", 0.0))
            lengths[i] += 1
            if dones[i]:
                if done_count[i] < per_env:
                    truncated = bool(infos[i].get("TimeLimit.truncated", False))
                    results.append({
                        "goal": infos[i].get("goal_index"),
                        "success": bool(infos[i].get("is_success", False)),
                        "length": int(lengths[i]),
                        "return": float(returns[i]),
                        "unfinished": truncated and cut_at is not None and lengths[i] == cut_at,
                        "terminated": not truncated,
                    })
                done_count[i] += 1
                returns[i] = 0.0
                lengths[i] = 0
            last_infos[i] = (reset_infos[i] if dones[i] and reset_infos else infos[i])
        starts = dones
    return results


class NoisyPilot:
    """Steers toward ``info["goal_pos"]`` (along y first, then x), and takes a random action instead with
    probability ``noise``: a numpy draw picks the lanes, torch samples their actions from logits that depend on
    the frame. Episodes succeed after different lengths or time out, and each depends on both RNGs, which draw a
    fixed count per call (one per lane), as a model's sampled actions do."""

    def __init__(self, seed: int, noise: float = 0.35) -> None:
        self.rng = np.random.default_rng(seed)
        torch.manual_seed(seed)
        self.noise = noise

    def act(self, obs: Any, episode_start: np.ndarray, infos: Sequence[dict[str, Any]]) -> np.ndarray:
        frames = obs["image"] if isinstance(obs, dict) else obs
        n = len(frames)
        bright = torch.as_tensor(frames.reshape(n, -1).mean(axis=1) / 255.0, dtype=torch.float32)
        logits = torch.stack([2.0 * bright, torch.zeros(n), torch.zeros(n)], dim=1)
        sampled = Categorical(logits=logits).sample().numpy()
        random = self.rng.random(n) < self.noise
        steered = np.array([self._steer(info) for info in infos])
        return np.where(random, sampled, steered)

    @staticmethod
    def _steer(info: dict[str, Any]) -> int:
        if "agent_pos" not in info:
            return 0
        (x, y), (gx, gy) = info["agent_pos"], info["goal_pos"]
        heading = (np.pi / 2 if gy > y else -np.pi / 2) if abs(gy - y) > 0.5 else (0.0 if gx > x else np.pi)
        turn = (heading - float(info["agent_yaw"]) + np.pi) % (2 * np.pi) - np.pi
        return 0 if abs(turn) < 0.1 else (1 if turn > 0 else 2)


class CountSteps(gym.Wrapper):
    """Counts the env's ``step`` and ``reset`` calls (each renders a frame)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.steps = 0
        self.resets = 0

    def step(self, action: Any) -> Any:
        self.steps += 1
        return self.env.step(action)

    def reset(self, **kwargs: Any) -> Any:
        self.resets += 1
        return self.env.reset(**kwargs)


def counted_venv(env_id: str, kwargs: dict[str, Any], lanes: int, cls: type[DummyVecEnv] = DummyVecEnv) -> Any:
    return cls([lambda: CountSteps(gym.make(env_id, **kwargs)) for _ in range(lanes)])


def steps_of(venv: DummyVecEnv) -> list[int]:
    counts = [env.steps for env in venv.envs]
    for env in venv.envs:
        env.steps = env.resets = 0
    return counts


# ------------------------------------------------------------------------------- finished lanes: not stepped
@pytest.mark.parametrize(("env_id", "kwargs", "lanes", "episodes", "offsets"), [
    # Version 1's layout (4 lanes x 3 episodes, every lane from goal 0) and version 2's (lane i from goal i % 3).
    (CROSS, {**SMALL, "split": "eval", "max_episode_steps": 75}, 4, 12, False),
    (CROSS, {**SMALL, "split": "eval", "max_episode_steps": 75}, 6, 12, True),
    (ROOM, {**SMALL, "max_episode_steps": 50}, 4, 12, False),  # dict observations: {"image", "goal"}
], ids=["cross-v1", "cross-v2", "room-dict"])
def test_skipping_finished_lanes_leaves_every_episode_as_it_was(
        env_id: str, kwargs: dict[str, Any], lanes: int, episodes: int, offsets: bool) -> None:
    venv = counted_venv(env_id, kwargs, lanes)
    options = [{"eval_goal_offset": i % 3} for i in range(lanes)] if offsets else None
    cut_at = kwargs["max_episode_steps"]
    try:
        if options:
            venv.set_options(options)
        reference = all_lanes_run_episodes(NoisyPilot(7), venv, episodes, seed=11, cut_at=cut_at)
        stepped_before = steps_of(venv)
        mine = run_episodes(NoisyPilot(7), venv, episodes, seed=11, cut_at=cut_at, reset_options=options)
        stepped_now = steps_of(venv)
    finally:
        venv.close()
    assert mine == reference  # every key of every episode, in the same order
    assert [type(v) for e in mine for v in e.values()] == [type(v) for e in reference for v in e.values()]
    lengths = [e["length"] for e in mine]
    assert {e["success"] for e in mine} == {True, False} and len(set(lengths)) > 2, "a mixed evaluation"
    # Every lane was stepped to the slowest lane's end before; now exactly its own episodes' steps.
    assert len(mine) == episodes and sum(stepped_now) == sum(lengths)
    assert stepped_before == [max(stepped_before)] * lanes and sum(stepped_before) > sum(stepped_now)


# A fake per-goal env: goal 0 succeeds after 5 steps, goal 1 after 30, goal 2 never (limit 40).
_LENGTHS = (5, 30, None)


class _Goals(gym.Env):
    """Goals cycle 0, 1, 2 per env from a seeded reset, from ``options["eval_goal_offset"]`` where given (as
    CrossMaze's eval split does) unless ``honour_offset`` is False."""

    def __init__(self, reward: str = "sparse", honour_offset: bool = True) -> None:
        self.observation_space = spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
        self.action_space = spaces.Discrete(3)
        self.honour_offset = honour_offset
        self._counter = self._goal = self._t = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if seed is not None:
            self._counter = 0
        if options and self.honour_offset:
            self._counter = options["eval_goal_offset"]
        self._goal, self._counter, self._t = self._counter % 3, self._counter + 1, 0
        return np.zeros(1, np.float32), {"goal_index": self._goal}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self._t += 1
        done = _LENGTHS[self._goal] == self._t
        info = {"goal_index": self._goal, "is_success": done, "sparse_reward": 1.0 if done else -0.01}
        return np.zeros(1, np.float32), info["sparse_reward"], done, False, info


_FAKE, _DEAF = "Test/EvalCostGoals-v0", "Test/EvalCostDeafGoals-v0"
for _id, _kwargs in ((_FAKE, {}), (_DEAF, {"honour_offset": False})):
    if _id not in gym.registry:
        gym.register(_id, entry_point=_Goals, kwargs=_kwargs, max_episode_steps=40)


class _Recorder:
    """Always action 0; records each lane's goals in the order its episodes start."""

    def __init__(self) -> None:
        self.goals: dict[int, list[int]] = {}

    def act(self, obs: Any, episode_start: np.ndarray, infos: Sequence[dict[str, Any]]) -> np.ndarray:
        for i in np.flatnonzero(episode_start):
            self.goals.setdefault(int(i), []).append(int(infos[i]["goal_index"]))
        return np.zeros(len(episode_start), dtype=np.int64)


def _fake_evaluator(tmp_path: Path, env_id: str = _FAKE, *, episodes: int = 12,
                    version: int = EVAL_PROTOCOL_VERSION) -> HeldOutEvaluator:
    split = EvalSplit(env_id, {}, "eval", per_goal=True, held_out_kwarg="held_out_goal")
    return HeldOutEvaluator(split, {}, max_episode_steps=env_episode_limit(env_id), episodes=episodes,
                            deterministic=False, seed=0, csv_path=tmp_path / "eval.csv", held_out_goal=2,
                            version=version)


def test_finished_lanes_are_not_stepped(tmp_path: Path) -> None:
    """12 lanes of one episode each: 4 of 5 steps, 4 of 30, 4 of 40. Stepping every lane to the slowest's end
    cost 12 x 40 env steps; skipping, the episodes' 300. The actor still gets all 12 lanes every step."""
    evaluator = _fake_evaluator(tmp_path)
    try:
        venv = evaluator.venv
        venv.envs = [CountSteps(env) for env in venv.envs]
        batches: list[int] = []

        class Sizes(_Recorder):
            def act(self, obs: Any, episode_start: np.ndarray, infos: Sequence[dict[str, Any]]) -> np.ndarray:
                batches.append(len(obs))
                return super().act(obs, episode_start, infos)

        skipped = evaluator.run(Sizes())
        assert steps_of(venv) == [[5, 30, 40][i % 3] for i in range(12)]
        assert set(batches) == {12} and len(batches) == 40
        stepped = evaluator.run(_Recorder(), skip_finished=False)
        assert steps_of(venv) == [40] * 12
    finally:
        evaluator.close()
    assert skipped == stepped
    assert sorted(e["length"] for e in skipped) == sorted([5, 30, 40] * 4)


def test_another_vec_env_steps_every_lane_and_gives_the_same_episodes() -> None:
    class OwnStep(DummyVecEnv):  # a step_wait of its own: its semantics are not SB3's to replicate
        def step_wait(self) -> Any:
            return super().step_wait()

    plain, own = counted_venv(_FAKE, {}, 3), counted_venv(_FAKE, {}, 3, OwnStep)
    options = [{"eval_goal_offset": i} for i in range(3)]
    try:
        assert run_episodes(_Recorder(), own, 6, reset_options=options) == run_episodes(
            _Recorder(), plain, 6, reset_options=options)
        assert steps_of(own) == [70, 70, 70] and sorted(steps_of(plain)) == [35, 45, 70]
        with pytest.raises(ValueError, match="reset_options"):
            run_episodes(_Recorder(), plain, 6, reset_options=options[:2])
    finally:
        plain.close()
        own.close()


# -------------------------------------------------------------------------------------- protocol version 2
@pytest.mark.parametrize(("per_goal", "requested", "version", "lanes", "episodes"), [
    (True, 12, 1, 4, 12), (True, 12, 2, 12, 12),  # the mazes' default: 4 lanes x 3, or 12 lanes x 1
    (True, 3, 1, 3, 9), (True, 3, 2, 3, 3), (True, 5, 2, 6, 6), (True, 20, 2, 12, 24), (True, 40, 2, 12, 48),
    (False, 40, 1, 4, 40), (False, 40, 2, 10, 40), (False, 8, 2, 8, 8), (False, 13, 2, 7, 14), (False, 1, 2, 1, 1),
])
def test_lanes_and_episodes_per_version(per_goal: bool, requested: int, version: int, lanes: int,
                                        episodes: int) -> None:
    protocol = eval_protocol(EvalSplit(CROSS, per_goal=per_goal), 20_000, requested, version=version)
    assert (protocol.lanes, protocol.episodes, protocol.version) == (lanes, episodes, version)
    assert protocol.episodes % protocol.lanes == 0 and protocol.to_dict()["version"] == version
    if per_goal and version == 2:
        assert protocol.lanes % 3 == 0 and protocol.goal_offsets == [i % 3 for i in range(lanes)]
    if version == 1:
        assert protocol.goal_offsets is None


def test_a_run_keeps_the_version_its_manifest_records() -> None:
    assert run_protocol_version(None) == EVAL_PROTOCOL_VERSION == 2  # a new run
    old = {"episodes": 12, "lanes": 4, "max_episode_steps": 20000, "episode_limit": 5000, "tight_limit": 500,
           "deterministic": False, "step_budget": 60000}
    assert run_protocol_version({"evaluation": old}) == 1  # every run started before version 2
    assert run_protocol_version({"config": {}}) == 1
    assert run_protocol_version({"evaluation": {**old, "lanes": 12, "version": 2}}) == 2
    for bad in (3, 0, "2", True):
        with pytest.raises(ValueError, match="evaluation.version"):
            run_protocol_version({"evaluation": {**old, "version": bad}})
    with pytest.raises(ValueError, match="version"):
        eval_protocol(EvalSplit(CROSS), 20_000, 12, version=3)


def test_twelve_lanes_give_every_goal_equal_episodes_in_the_cross_maze(tmp_path: Path) -> None:
    kwargs = {**SMALL, "max_episode_steps": 20}
    for version, lanes, goals in ((2, 12, [[i % 3] for i in range(12)]), (1, 4, [[0, 1, 2]] * 4)):
        evaluator = HeldOutEvaluator.for_run(CROSS, kwargs, episodes=12, deterministic=False, run_seed=0,
                                             csv_path=tmp_path / "eval.csv", version=version)
        recorder = _Recorder()
        try:
            rows = {r["goal"]: r for r in evaluator.measure(0, recorder)}
        finally:
            evaluator.close()
        assert (evaluator.protocol.lanes, evaluator.protocol.episodes) == (lanes, 12)
        assert [recorder.goals[i] for i in range(lanes)] == goals, version
        assert [rows[g]["n_episodes"] for g in ("0", "1", "2", "train", "held_out", "all")] == [4, 4, 4, 8, 4, 12]


def test_a_per_goal_env_that_ignores_the_offset_is_refused(tmp_path: Path) -> None:
    evaluator = _fake_evaluator(tmp_path, _DEAF)
    try:
        with pytest.raises(ValueError, match="eval_goal_offset") as caught:
            evaluator.measure(0, _Recorder())
        assert "{0: 12}" in str(caught.value)
    finally:
        evaluator.close()
    old = _fake_evaluator(tmp_path, _DEAF, version=1)  # version 1 needs only the env's own cycle
    try:
        rows = {r["goal"]: r for r in old.measure(0, _Recorder())}
    finally:
        old.close()
    assert [rows[g]["n_episodes"] for g in ("0", "1", "2")] == [4, 4, 4]


# ---------------------------------------------------------------------------- CrossMaze's eval_goal_offset
def _goal(env: gym.Env, **reset: Any) -> int:
    return int(env.reset(**reset)[1]["goal_index"])


def test_the_goal_offset_restarts_the_eval_cycle_and_survives_a_pickle() -> None:
    env = gym.make(CROSS, split="eval", obs_width=8, obs_height=8)
    try:
        assert [_goal(env, seed=0), _goal(env), _goal(env)] == [0, 1, 2]  # without the option: as before
        assert [_goal(env, seed=0, options={"eval_goal_offset": 2}), _goal(env), _goal(env)] == [2, 0, 1]
        assert _goal(env, options={"eval_goal_offset": np.int64(1)}) == 1  # unseeded too
        first = env.unwrapped
        clone = pickle.loads(pickle.dumps(first))  # the cycle's position is in _extra_state
        try:
            assert clone.reset()[1]["goal_index"] == first.reset()[1]["goal_index"] == 2
        finally:
            clone.close()
    finally:
        env.close()


@pytest.mark.parametrize("value", [3, -1, True, "1", 1.0, None])
def test_a_bad_goal_offset_names_the_option(value: Any) -> None:
    env = gym.make(CROSS, split="eval", obs_width=8, obs_height=8)
    try:
        env.reset(seed=0)
        before = env.unwrapped._eval_counter
        with pytest.raises(ValueError, match="eval_goal_offset must be 0, 1 or 2"):
            env.reset(seed=0, options={"eval_goal_offset": value})
        assert env.unwrapped._eval_counter == before  # rejected before anything changed
    finally:
        env.close()


def test_the_goal_offset_is_for_the_eval_split_only() -> None:
    env = gym.make(CROSS, split="train", obs_width=8, obs_height=8)
    try:
        with pytest.raises(ValueError, match="eval_goal_offset applies to split='eval' only"):
            env.reset(seed=0, options={"eval_goal_offset": 0})
        env.reset(seed=0, options={"something_else": 1})  # other options are the env's to ignore, as before
    finally:
        env.close()


# ------------------------------------------------------------------------- version 2: running lanes only
class LanePilot:
    """:class:`NoisyPilot`'s steering, but with each lane's randomness and memory its own: a generator per lane,
    and a per-lane step count (reset by ``episode_start``) that makes every 9th step of an episode a random one.
    Its actions depend on the lane's frame, info, start flag and history, so a row given to the wrong lane, or a
    lane's start flag or info lost, changes episodes; and it plays each lane alike whatever rows it gets with it.
    Records the size of every batch."""

    def __init__(self, seed: int, lanes: int, noise: float = 0.2) -> None:
        self.rngs = [np.random.default_rng([seed, lane]) for lane in range(lanes)]
        self.t = np.zeros(lanes, dtype=int)
        self.noise = noise
        self.batches: list[int] = []

    def act(self, obs: Any, episode_start: np.ndarray, infos: Sequence[dict[str, Any]],
            lanes: np.ndarray | None = None) -> np.ndarray:
        frames = obs["image"] if isinstance(obs, dict) else obs
        ids = np.arange(len(self.rngs)) if lanes is None else lanes
        assert len(frames) == len(episode_start) == len(infos) == len(ids)
        self.batches.append(len(ids))
        actions = []
        for row, lane in enumerate(ids):
            self.t[lane] = 0 if episode_start[row] else self.t[lane] + 1
            rng = self.rngs[lane]
            bright = int(frames[row].mean())  # the frame's part: a wrong row is another frame
            if rng.random() < self.noise or self.t[lane] % 9 == 8:
                actions.append(int(bright + rng.integers(3)) % 3)
            else:
                actions.append(NoisyPilot._steer(infos[row]))
        return np.array(actions)


@pytest.mark.parametrize(("env_id", "kwargs", "lanes", "episodes"), [
    (CROSS, {**SMALL, "split": "eval", "max_episode_steps": 75}, 12, 12),  # version 2's layout: 12 lanes of 1
    (CROSS, {**SMALL, "split": "eval", "max_episode_steps": 75}, 6, 18),  # 6 lanes of 3: episode starts mid-run
    (ROOM, {**SMALL, "max_episode_steps": 50}, 4, 12),  # dict observations
], ids=["cross-12x1", "cross-6x3", "room-dict"])
def test_forwarding_only_running_lanes_leaves_each_lanes_episodes_as_in_the_full_batch(
        env_id: str, kwargs: dict[str, Any], lanes: int, episodes: int) -> None:
    venv = counted_venv(env_id, kwargs, lanes)
    options = [{"eval_goal_offset": i % 3} for i in range(lanes)] if env_id == CROSS else None
    cut_at = kwargs["max_episode_steps"]
    try:
        if options:
            venv.set_options(options)
        reference = all_lanes_run_episodes(LanePilot(5, lanes), venv, episodes, seed=11, cut_at=cut_at)
        full_pilot, compact_pilot = LanePilot(5, lanes), LanePilot(5, lanes)
        full = run_episodes(full_pilot, venv, episodes, seed=11, cut_at=cut_at, reset_options=options)
        steps_of(venv)
        compact = run_episodes(compact_pilot, venv, episodes, seed=11, cut_at=cut_at, reset_options=options,
                               compact=True)
        stepped = steps_of(venv)
    finally:
        venv.close()
    lengths = [e["length"] for e in compact]
    assert {e["success"] for e in compact} == {True, False} and len(set(lengths)) > 2, "a mixed evaluation"
    assert compact == full == reference  # every key of every episode, in the same order
    # Each running lane-step was forwarded once (and stepped once); the full batch forwarded every lane each time.
    assert sum(compact_pilot.batches) == sum(lengths) == sum(stepped)
    assert full_pilot.batches == [lanes] * len(full_pilot.batches) == [lanes] * len(compact_pilot.batches)
    assert min(compact_pilot.batches) < lanes and compact_pilot.batches[0] == lanes


def test_an_actor_without_lanes_gets_the_full_batch() -> None:
    """:class:`NoisyPilot` (``act`` without ``lanes``) draws torch and numpy numbers per row: its episodes under
    ``compact=True`` are the full batch's only if it got every lane's row at every step."""
    kwargs = {**SMALL, "split": "eval", "max_episode_steps": 75}
    venv = counted_venv(CROSS, kwargs, 6)
    options = [{"eval_goal_offset": i % 3} for i in range(6)]
    sizes: list[int] = []

    class Sized(NoisyPilot):
        def act(self, obs: Any, episode_start: np.ndarray, infos: Sequence[dict[str, Any]]) -> np.ndarray:
            sizes.append(len(episode_start))
            return super().act(obs, episode_start, infos)

    try:
        full = run_episodes(NoisyPilot(7), venv, 12, seed=11, cut_at=75, reset_options=options)
        compact = run_episodes(Sized(7), venv, 12, seed=11, cut_at=75, reset_options=options, compact=True)
    finally:
        venv.close()
    assert compact == full and len({e["length"] for e in full}) > 2
    assert set(sizes) == {6} and sum(sizes) > sum(e["length"] for e in full)  # finished lanes' rows too


class _LaneRecorder(_Recorder):
    """:class:`_Recorder` that takes ``lanes``: records each batch's lanes."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[list[int]] = []

    def act(self, obs: Any, episode_start: np.ndarray, infos: Sequence[dict[str, Any]],
            lanes: np.ndarray | None = None) -> np.ndarray:
        ids = list(range(len(episode_start))) if lanes is None else [int(i) for i in lanes]
        self.rows.append(ids)
        for row in np.flatnonzero(episode_start):
            self.goals.setdefault(ids[row], []).append(int(infos[row]["goal_index"]))
        return np.zeros(len(episode_start), dtype=np.int64)


def test_version_2_forwards_the_running_lanes_only_and_version_1_every_lane(tmp_path: Path) -> None:
    """12 lanes of one episode each (4 of 5 steps, 4 of 30, 4 of 40): version 2 forwards 12 rows 5 times, the 8
    lanes of 30 and 40 until step 30, then the 4 of 40: the episodes' 300 rows. Version 1 (4 lanes of 3, every
    lane from goal 0: 75 steps each) forwards every lane's row every step."""
    new, old = _fake_evaluator(tmp_path), _fake_evaluator(tmp_path, version=1)
    recorder, full = _LaneRecorder(), _LaneRecorder()
    try:
        episodes = new.run(recorder)
        forced = new.run(full, compact=False)
        old.run(v1 := _LaneRecorder())
    finally:
        new.close()
        old.close()
    assert sum(e["length"] for e in episodes) == sum(map(len, recorder.rows)) == 300
    assert [len(r) for r in recorder.rows] == [12] * 5 + [8] * 25 + [4] * 10
    assert recorder.rows[-1] == [i for i in range(12) if i % 3 == 2]  # the goal-2 lanes: 40 steps
    assert recorder.goals == {i: [i % 3] for i in range(12)}
    assert forced == episodes and full.rows == [list(range(12))] * 40
    assert v1.rows == [list(range(4))] * 75


def test_version_1_forwards_every_lane_where_lanes_finish_apart(tmp_path: Path) -> None:
    """The cross maze under version 1 (4 lanes of 3 episodes, which end apart): a lanes-taking actor still gets
    all 4 rows at every step, a finished lane's too, so version 1's sampled actions stay as they were."""
    evaluator = HeldOutEvaluator.for_run(CROSS, {**SMALL, "max_episode_steps": 75}, episodes=12, deterministic=False,
                                         run_seed=0, csv_path=tmp_path / "eval.csv", version=1)
    pilot = LanePilot(5, 4)
    try:
        episodes = evaluator.run(pilot)
    finally:
        evaluator.close()
    assert evaluator.protocol.lanes == 4 and set(pilot.batches) == {4}
    assert sum(pilot.batches) > sum(e["length"] for e in episodes)  # some lane finished before the slowest


def _lstm_model(env_id: str, recurrent: bool = True) -> Any:
    from sb3_contrib import RecurrentPPO
    from stable_baselines3 import PPO

    venv = DummyVecEnv([lambda: gym.make(env_id)])
    if recurrent:
        model = RecurrentPPO("MlpLstmPolicy", venv, n_steps=8, batch_size=8, seed=0, device="cpu",
                             policy_kwargs={"lstm_hidden_size": 8, "net_arch": []})
    else:
        model = PPO("MlpPolicy", venv, n_steps=8, batch_size=8, seed=0, device="cpu")
    venv.close()
    return model


def _state_after(model: Any, steps: int) -> np.ndarray:
    """The LSTM state (h and c, stacked) of one lane after ``steps`` forwards of the fake env's zero observation
    from an episode start, forwarded alone."""
    actor = ModelActor(model)
    for t in range(steps):
        actor.act(np.zeros((1, 1), np.float32), np.array([t == 0]), [{}])
    return np.stack(actor.state)[:, :, 0]


def test_a_models_lstm_state_is_kept_per_lane(tmp_path: Path) -> None:
    """12 lanes of 2 episodes (the fake env's zero observations: a lane's LSTM state depends only on the steps
    since its episode started). After a compact evaluation, each lane's state is that of its last episode's
    length forwarded alone: untouched while the slower lanes ran on, and reset at its second episode. The full
    batch (version 1's way) forwards finished lanes on, so there their states are the slowest lane's."""
    model = _lstm_model(_FAKE)
    assert not np.allclose(_state_after(model, 5), _state_after(model, 40), atol=1e-4)  # the test can tell
    evaluator = _fake_evaluator(tmp_path, episodes=24)
    compact, full = ModelActor(model), ModelActor(model)
    try:
        episodes = evaluator.run(compact)
        assert evaluator.run(full, compact=False) == episodes
    finally:
        evaluator.close()
    assert (evaluator.protocol.lanes, len(episodes)) == (12, 24)
    # Lane i runs goals i % 3, then (i + 1) % 3: its state saw the second episode's steps since its reset.
    length = {0: 5, 1: 30, 2: 40}
    last = [length[(i + 1) % 3] for i in range(12)]
    total = [length[i % 3] + length[(i + 1) % 3] for i in range(12)]  # 35, 70 or 45 steps
    mine, theirs = np.stack(compact.state), np.stack(full.state)  # (h and c, layers, lanes, hidden)
    assert mine.shape[2] == theirs.shape[2] == 12
    for lane in range(12):
        np.testing.assert_allclose(mine[:, :, lane], _state_after(model, last[lane]), atol=1e-5)
        # The full batch forwarded it on to step 70 (episode_start False): the state of last + 70 - total steps.
        np.testing.assert_allclose(theirs[:, :, lane], _state_after(model, last[lane] + 70 - total[lane]),
                                   atol=1e-5)


def test_a_feed_forward_model_runs_compact_too(tmp_path: Path) -> None:
    """SB3's ``PPO`` returns no state: a compact evaluation keeps none and plays every episode."""
    evaluator = _fake_evaluator(tmp_path)
    actor = ModelActor(_lstm_model(_FAKE, recurrent=False))
    try:
        episodes = evaluator.run(actor)
    finally:
        evaluator.close()
    assert actor.state is None and sorted(e["length"] for e in episodes) == sorted([5, 30, 40] * 4)


class _LaneTag(gym.Wrapper):
    """Puts its lane's index into every info (reset and step), for the policies to check."""

    def __init__(self, env: gym.Env, lane: int) -> None:
        super().__init__(env)
        self.lane = lane

    def reset(self, **kwargs: Any) -> Any:
        obs, info = self.env.reset(**kwargs)
        return obs, {**info, "lane": self.lane}

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {**info, "lane": self.lane}


class _OwnLane:
    """A ``tolman evaluate`` policy that knows the lane it was built for and records what it is given."""

    def __init__(self, lane: int) -> None:
        self.lane = lane
        self.seeds: list[int] = []
        self.calls = 0
        self.foreign: list[int] = []

    def reset(self, seed: int) -> None:
        self.seeds.append(seed)

    def act(self, obs: Any, info: dict[str, Any]) -> int:
        self.calls += 1
        if info["lane"] != self.lane:
            self.foreign.append(info["lane"])
        return 0


@pytest.mark.parametrize("version", [2, 1])
def test_lane_actor_gives_each_lane_its_own_policy(tmp_path: Path, version: int) -> None:
    """24 episodes: version 2, 12 lanes of 2 (lanes finish after 35, 45 or 70 steps); version 1, 4 lanes of 6
    (every lane 150 steps, so nothing is compacted there). Each policy gets only its own lane's rows, the lane's
    seeds, and (version 2) only while its lane runs."""
    from tolman.agents.evaluate.policies import LaneActor

    evaluator = _fake_evaluator(tmp_path, episodes=24, version=version)
    lanes = evaluator.protocol.lanes
    policies = [_OwnLane(i) for i in range(lanes)]
    try:
        venv = evaluator.venv
        venv.envs = [_LaneTag(env, i) for i, env in enumerate(venv.envs)]
        episodes = evaluator.run(LaneActor(policies, venv.action_space, evaluator.seed, "test"))
    finally:
        evaluator.close()
    per_lane = len(episodes) // lanes
    assert [p.foreign for p in policies] == [[]] * lanes
    assert [p.seeds for p in policies] == [[evaluator.seed + i + lanes * k for k in range(per_lane)]
                                           for i in range(lanes)]
    steps = {0: 5, 1: 30, 2: 40}
    if version == 2:
        assert lanes == 12
        assert [p.calls for p in policies] == [steps[i % 3] + steps[(i + 1) % 3] for i in range(lanes)]
    else:
        assert lanes == 4 and [p.calls for p in policies] == [2 * 75] * 4


# ----------------------------------------------------------------------------------------------- the bench
def test_bench_eval_times_the_old_and_the_new_protocol(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from tolman.cli import main as cli_main

    out = tmp_path / "eval.csv"
    assert cli_main(["bench", "eval", "--episode-limit", "5", "--rounds", "1", "--setups", "v1-all", "v1-skip", "v2",
                     "v2-full", "--csv", str(out)]) == 0
    rows = {r["setup"]: r for r in csv.DictReader(out.open())}
    assert list(rows) == ["v1-all", "v1-skip", "v2", "v2-full"]
    # An untrained agent's 12 episodes all run to the limit: 60 env steps each way, in 3 x 5 forwards of 4 lanes
    # or 5 of 12, 60 rows (its lanes all finish together, so compacting leaves nothing out).
    assert {s: (r["lanes"], r["env_steps"], r["forwards"], r["rows_forwarded"]) for s, r in rows.items()} == {
        "v1-all": ("4", "60", "15", "60"), "v1-skip": ("4", "60", "15", "60"), "v2": ("12", "60", "5", "60"),
        "v2-full": ("12", "60", "5", "60")}
    assert rows["v1-skip"]["same_episodes"] == "True" and rows["v1-all"]["speedup"] == "1.0"
    assert all(float(r["ms_per_eval"]) > 0 for r in rows.values())
    assert "v2-full" in capsys.readouterr().out.splitlines()[-1]
    assert cli_main(["bench", "eval", "--setups", "v3", "--csv", str(out)]) == 2
    assert "--setups must name some of v1-all, v1-skip, v2, v2-full" in capsys.readouterr().err


def test_bench_eval_takes_a_saved_model(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from tolman.agents.bench.evaluation import _untrained_model
    from tolman.agents.train.envs import learner_env_kwargs
    from tolman.agents.train.recipes import load_recipe
    from tolman.cli import main as cli_main

    recipe = load_recipe("default", CROSS)
    kwargs = learner_env_kwargs(CROSS, recipe.gamma, recipe.env_kwargs, {"held_out_goal": 2})
    _untrained_model(CROSS, "default", kwargs, seed=0).save(tmp_path / "step_0.zip")
    out = tmp_path / "eval.csv"
    assert cli_main(["bench", "eval", "--episode-limit", "5", "--rounds", "1", "--model",
                     str(tmp_path / "step_0.zip"), "--csv", str(out)]) == 0
    assert str(tmp_path / "step_0.zip") in capsys.readouterr().out.splitlines()[-1]
    assert [r["setup"] for r in csv.DictReader(out.open())] == ["v1-all", "v2"]
    assert cli_main(["bench", "eval", "--model", str(tmp_path / "nope.zip"), "--csv", str(out)]) == 2
    assert "--model: no such file" in capsys.readouterr().err
