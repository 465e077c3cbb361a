"""SharedMemoryVecEnv: the same rollouts as SB3's SubprocVecEnv, dead workers named, and the recipe's switch."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from conftest import FAKE_LSTM_RECIPE

import tolman  # noqa: F401  (registers the Tolman/* ids)
from tolman.agents.train import TrainConfig, train
from tolman.agents.train.envs import make_vec_env
from tolman.agents.train.recipes import load_recipe
from tolman.agents.train.vec_env import SharedMemoryVecEnv, split_envs
from tolman.agents.train.vec_env_guard import CLOSE_TIMEOUT_S, worker_failure

FAKE = "Fake/VecMaze-v0"
if FAKE not in gym.registry:
    gym.register(FAKE, entry_point="tolman.testing:FakeMazeEnv")

MAZE = ("Tolman/CrossMaze-v0", {"obs_width": 24, "obs_height": 16, "held_out_goal": 2})
ROOM = ("Tolman/RoomSeen-v0", {"obs_width": 16, "obs_height": 16})  # Dict observations (image + goal)


@pytest.mark.parametrize(("n", "workers", "sizes"), [
    (8, 2, [4, 4]), (10, 3, [4, 3, 3]), (3, 8, [1, 1, 1]), (1, 1, [1]), (5, 1, [5]),
])
def test_split_envs_contiguous_blocks(n: int, workers: int, sizes: list[int]) -> None:
    blocks = split_envs(n, workers)
    assert [len(b) for b in blocks] == sizes
    assert [i for b in blocks for i in b] == list(range(n))


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_split_envs_rejects_bad_counts(bad: Any) -> None:
    with pytest.raises(ValueError, match="workers"):
        split_envs(4, bad)
    with pytest.raises(ValueError, match="n_envs"):
        split_envs(bad, 2)


def rollout(kind: str, env_id: str, kwargs: dict[str, Any], n_envs: int, steps: int, workers: int | None = None,
            seed: int = 3, in_process: bool = True) -> dict[str, Any]:
    """Everything a learner sees over ``steps`` seeded random-action steps."""
    venv = make_vec_env(env_id, kwargs, n_envs, vec_env=kind, workers=workers, in_process=in_process)
    try:
        actions = np.random.default_rng(0).integers(0, venv.action_space.n, size=(steps, n_envs))
        venv.seed(seed)
        obs = [venv.reset()]
        rewards, dones, infos, resets = [], [], [], [list(venv.reset_infos)]
        for a in actions:
            o, r, d, i = venv.step(a)
            obs.append(o)
            rewards.append(r)
            dones.append(d)
            infos.append([_without_wall_clock(x) for x in i])
            resets.append(list(venv.reset_infos))
        return {"obs": obs, "rewards": np.stack(rewards), "dones": np.stack(dones), "infos": infos,
                "resets": resets, "space": venv.observation_space}
    finally:
        venv.close()


def _without_wall_clock(info: dict[str, Any]) -> dict[str, Any]:
    """The Monitor's episode record carries its wall time ``t``: the one field that may differ."""
    if "episode" not in info:
        return info
    return {**info, "episode": {k: v for k, v in info["episode"].items() if k != "t"}}


def assert_same(a: Any, b: Any) -> None:
    """Exact equality, dtypes included, through dicts, lists and arrays."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys()
        for key in a:
            assert_same(a[key], b[key])
    elif isinstance(a, list | tuple):
        assert isinstance(b, list | tuple) and len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_same(x, y)
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    else:
        assert type(a) is type(b) and (a == b or (a != a and b != b)), (a, b)  # NaN == NaN here


@pytest.mark.parametrize("in_process", [True, False], ids=["first-block-in-process", "all-in-workers"])
@pytest.mark.parametrize(("env_id", "kwargs"), [MAZE, ROOM], ids=["cross-maze", "room-dict-obs"])
def test_same_rollout_as_subproc(env_id: str, kwargs: dict[str, Any], in_process: bool, steps: int = 120) -> None:
    """Observations, rewards, dones, infos (terminal observations included) and reset infos equal SB3's
    SubprocVecEnv's, 3 blocks over 5 envs (uneven); the rooms' short episodes end inside the run."""
    ref = rollout("subproc", env_id, kwargs, 5, steps)
    got = rollout("shared", env_id, kwargs, 5, steps, workers=3, in_process=in_process)
    assert got["space"] == ref["space"]
    assert_same(got, {**ref, "space": got["space"]})
    if env_id == ROOM[0]:
        assert ref["dones"].any(), "the test must cross episode ends"
        ended = [i for step in ref["infos"] for i in step if "terminal_observation" in i]
        assert ended and all("TimeLimit.truncated" in i for i in ended)


def test_seeds_consumed_once_and_reset_infos() -> None:
    """seed() applies to the next reset only, as in SB3; a second reset without seeds starts other episodes."""
    venv = make_vec_env(*ROOM, 4, vec_env="shared", workers=2)
    try:
        venv.seed(11)
        first = venv.reset()
        again = venv.reset()
        venv.seed(11)
        seeded = venv.reset()
        assert all(np.array_equal(first[k], seeded[k]) for k in first)
        assert not all(np.array_equal(first[k], again[k]) for k in first)
        assert len(venv.reset_infos) == 4 and all(isinstance(i, dict) for i in venv.reset_infos)
    finally:
        venv.close()


@pytest.mark.parametrize("in_process", [True, False])
def test_per_env_calls_follow_indices(in_process: bool) -> None:
    """Requests reach exactly the envs named, across the in-process block and the workers' blocks."""
    venv = make_vec_env(*MAZE, 5, vec_env="shared", workers=2, in_process=in_process)
    try:
        assert venv.get_attr("reward_mode") == ["sparse"] * 5
        venv.env_method("set_reward", "dense", indices=[4, 0])  # takes effect from each env's next reset
        assert venv.get_attr("_next_reward_mode", indices=[4, 1, 0]) == ["dense", "sparse", "dense"]
        venv.set_attr("marker", 7, indices=[2, 3])
        assert venv.get_attr("marker", indices=[3, 2]) == [7, 7]
        assert venv.has_attr("reward_mode") and not venv.has_attr("no_such_attribute")
        assert venv.env_is_wrapped(gym.wrappers.TimeLimit) == [True] * 5
    finally:
        venv.close()


def test_dead_worker_is_named_and_close_is_bounded() -> None:
    venv = make_vec_env(*MAZE, 5, vec_env="shared", workers=3)  # blocks 0-1 (here), 2-3 and 4 (workers 0, 1)
    assert isinstance(venv, SharedMemoryVecEnv) and len(venv.processes) == 2
    pids = [p.pid for p in venv.processes]
    try:
        venv.reset()
        os.kill(pids[1], signal.SIGKILL)
        with pytest.raises((EOFError, ConnectionError)) as info:
            for _ in range(50):
                venv.step(np.zeros(5, dtype=np.int64))
        message = worker_failure(venv, info.value)
        assert message == f"env worker 1 (env 4) (PID {pids[1]}) killed by SIGKILL"
    finally:
        t0 = time.monotonic()
        venv.close()
        assert time.monotonic() - t0 < CLOSE_TIMEOUT_S + 2
    assert not any(p.is_alive() for p in venv.processes)


def test_close_unlinks_shared_memory() -> None:
    venv = make_vec_env(*MAZE, 3, vec_env="shared", workers=3)
    assert len(venv._shms) == 2
    names = [shm.name for shm in venv._shms]
    venv.close()
    venv.close()  # idempotent
    for name in names:
        assert not Path("/dev/shm", name.lstrip("/")).exists()


def test_recipe_vec_env_section(tmp_path: Path) -> None:
    recipe = load_recipe("default", "Tolman/CrossMaze-v0")
    assert recipe.vec_env == {"kind": "shared", "workers": "auto", "in_process": True}
    assert recipe.vec_env_workers() is None
    path = tmp_path / "r.yaml"
    for bad, match in (({"kind": "threads"}, "vec_env.kind"), ({"workers": 0}, "vec_env.workers"),
                       ({"in_process": "yes"}, "vec_env.in_process"),
                       ({"shared_memory": True}, "unknown vec_env keys")):
        path.write_text(FAKE_LSTM_RECIPE.replace("  n_steps:", f"  vec_env: {json.dumps(bad)}\n  n_steps:", 1))
        with pytest.raises(ValueError, match=match):
            load_recipe(str(path), FAKE)


def run_files(out: Path) -> tuple[list[list[str]], list[list[str]]]:
    """eval.csv's rows, and progress.csv's without its wall-clock columns (time/fps, time/time_elapsed)."""
    evals = [line.split(",") for line in (out / "eval.csv").read_text().splitlines()]
    lines = (out / "progress.csv").read_text().splitlines()
    header = lines[0].split(",")
    keep = [i for i, h in enumerate(header) if h not in ("time/fps", "time/time_elapsed")]
    return evals, [[row[i] for i in keep] for row in (line.split(",") for line in lines)]


def test_seeded_run_identical_to_subproc(tmp_path: Path) -> None:
    """A seeded training run on SharedMemoryVecEnv writes the same eval.csv and progress.csv (but for wall-clock
    columns) as on SubprocVecEnv: the LSTM sees the same episode starts, the schedule switches at the same steps."""
    recipe = tmp_path / "fake.yaml"
    recipe.write_text(FAKE_LSTM_RECIPE)
    outs = {}
    for kind in ("subproc", "shared"):
        outs[kind] = tmp_path / kind
        train(TrainConfig(env_id=FAKE, schedule="s2d@700", steps=1536, out=outs[kind], recipe=str(recipe),
                          n_envs=4, vec_env=kind, eval_every=512, eval_episodes=2, seed=5, progress=False,
                          env_kwargs={"episode_length": (5, 60)}))
    manifests = {k: json.loads((o / "manifest.json").read_text()) for k, o in outs.items()}
    assert manifests["shared"]["vec_env"] == "shared" and manifests["shared"]["vec_env_workers"] >= 1
    assert manifests["shared"]["stage_switches"] == manifests["subproc"]["stage_switches"]
    assert run_files(outs["shared"]) == run_files(outs["subproc"])


def test_bench_vec_env_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from tolman.cli import main as cli_main

    csv = tmp_path / "bench" / "vec.csv"
    assert cli_main(["bench", "vec-env", "--steps", "5", "--rounds", "1", "--n-envs", "2", "--csv", str(csv)]) == 0
    lines = csv.read_text().splitlines()
    header = lines[0].split(",")
    assert header[:4] == ["env_id", "vec_env", "round", "n_envs"] and "ms_per_step" in header
    rows = [dict(zip(header, line.split(","), strict=True)) for line in lines[1:]]
    assert [r["vec_env"] for r in rows] == ["dummy", "subproc", "shared", "shared:no-local"]
    assert all(float(r["ms_per_step"]) > 0 and float(r["vs_dummy"]) > 0 for r in rows)
    assert [r["workers"] for r in rows] == ["1", "2", "2", "2"]
    assert "half the envs cost" in capsys.readouterr().out
