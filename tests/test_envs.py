"""The env contract on every registered id: checkers, determinism across processes, pickling, observations,
``info``, rendering, the top-down map, depth, episode end, and the TinyRenderer hang regression."""

from __future__ import annotations

import hashlib
import math
import multiprocessing as mp
import os
import pickle
import subprocess
import sys
import warnings
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from conftest import BUILTIN_IDS, ENV_IDS, SMALL, USER_ID, drive, image, teleport
from gymnasium.utils.env_checker import check_env as gym_check_env

from tolman.maze_env import INFO_KEYS
from tolman.registry import BUILTIN_SPECS, env_ids, get_spec

ROLLOUT_STEPS = 200
ACTION_SEED = 20240917


def test_ids_come_from_the_registry() -> None:
    # The built-ins first, in BUILTIN_SPECS order, then the README's user maze, registered from outside tolman.
    assert ENV_IDS == env_ids() == [*BUILTIN_IDS, USER_ID]
    assert BUILTIN_IDS == [spec.id for spec in BUILTIN_SPECS]
    assert all(get_spec(i).id == i for i in ENV_IDS)


# ------------------------------------------------------------------------------------------------- checkers
@pytest.mark.parametrize("obs_mode", ["rgb", "rgbd"])
@pytest.mark.parametrize("env_id", env_ids())
def test_gymnasium_check_env(env_id: str, obs_mode: str, make_env) -> None:
    # Default observation sizes and rgb_array rendering, so the render checks run too.
    env = make_env(env_id, obs_mode=obs_mode, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped, skip_render_check=False)


@pytest.mark.parametrize("obs_mode", ["rgb", "rgbd"])
@pytest.mark.parametrize("env_id", env_ids())
def test_sb3_check_env(env_id: str, obs_mode: str, make_env) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env  # torch: import only here

    # Default sizes: SB3 warns (rightly) about images under 36x36 for its CnnPolicy, so no small obs here.
    env = make_env(env_id, obs_mode=obs_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)


# ------------------------------------------------------------------------------ determinism across processes
def _hash_obs(h: Any, obs: Any) -> None:
    if isinstance(obs, dict):
        for key in sorted(obs):
            _hash_obs(h, obs[key])
    else:
        arr = np.asarray(obs)
        h.update(f"{arr.dtype}{arr.shape}".encode())
        h.update(np.ascontiguousarray(arr).tobytes())


def rollout_digest(env_id: str, seed: int, kwargs: dict[str, Any]) -> tuple[str, list[float], int]:
    """Module-level so spawned workers can unpickle it: sha256 of every observation of a fixed-action
    ``ROLLOUT_STEPS`` rollout (resetting without a seed when an episode ends), the rewards, and the pid."""
    actions = np.random.default_rng(ACTION_SEED).integers(3, size=ROLLOUT_STEPS)
    env = gym.make(env_id, **kwargs)
    h = hashlib.sha256()
    obs, _ = env.reset(seed=seed)
    _hash_obs(h, obs)
    rewards = []
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(int(a))
        _hash_obs(h, obs)
        rewards.append(float(reward))
        if terminated or truncated:
            obs, _ = env.reset()
            _hash_obs(h, obs)
    env.close()
    return h.hexdigest(), rewards, os.getpid()


@pytest.fixture(scope="module")
def spawned_workers() -> Iterator[tuple[ProcessPoolExecutor, ProcessPoolExecutor]]:
    """Two single-process pools started with ``spawn``: two rollouts sent one to each run in two processes."""
    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=ctx) as a, ProcessPoolExecutor(1, mp_context=ctx) as b:
        yield a, b


@pytest.mark.parametrize("kwargs", [{}, {"obs_mode": "rgbd", **SMALL}], ids=["defaults", "small-rgbd"])
@pytest.mark.parametrize("env_id", env_ids())
def test_same_seed_same_observations_in_spawned_processes(env_id: str, kwargs: dict, spawned_workers) -> None:
    a, b = spawned_workers
    first = a.submit(rollout_digest, env_id, 123, kwargs)
    second = b.submit(rollout_digest, env_id, 123, kwargs)
    other = b.submit(rollout_digest, env_id, 124, kwargs)
    (h1, r1, pid1), (h2, r2, pid2), (h3, _, _) = (f.result(timeout=180) for f in (first, second, other))
    assert len({pid1, pid2, os.getpid()}) == 3
    assert h1 == h2
    assert r1 == r2
    assert h3 != h1, "a different seed must give different observations"


# --------------------------------------------------------------------------------------------------- pickle
def _same_step(a: tuple, b: tuple) -> None:
    obs_a, rew_a, term_a, trunc_a, info_a = a
    obs_b, rew_b, term_b, trunc_b, info_b = b
    assert np.array_equal(image(obs_a), image(obs_b))
    if isinstance(obs_a, dict):
        assert obs_a["goal"] == obs_b["goal"]
    assert (rew_a, term_a, trunc_a) == (rew_b, term_b, trunc_b)
    assert info_a.keys() == info_b.keys()
    for key in info_a:
        assert np.array_equal(info_a[key], info_b[key]), key


@pytest.mark.parametrize("env_id", env_ids())
def test_pickle_round_trip_continues_identically(env_id: str, make_env) -> None:
    env = make_env(env_id, reward="dense", **SMALL)
    u = env.unwrapped
    actions = np.random.default_rng(5).integers(3, size=60)
    u.reset(seed=9)
    for a in actions[:15]:
        u.step(int(a))
    clone = pickle.loads(pickle.dumps(u))
    try:
        assert clone is not u and clone.world.client is not u.world.client
        assert clone.spec == u.spec and clone.np_random_seed == u.np_random_seed
        for a in actions[15:45]:
            _same_step(u.step(int(a)), clone.step(int(a)))
        # The episode RNG travels too: the next unseeded reset samples the same episode.
        obs_u, info_u = u.reset()
        obs_c, info_c = clone.reset()
        assert np.array_equal(image(obs_u), image(obs_c))
        assert np.array_equal(info_u["goal_pos"], info_c["goal_pos"])
        for a in actions[45:]:
            _same_step(u.step(int(a)), clone.step(int(a)))
    finally:
        clone.close()


@pytest.mark.parametrize("env_id", env_ids())
def test_pickle_of_a_never_reset_env(env_id: str, make_env) -> None:
    u = make_env(env_id, **SMALL).unwrapped
    clone = pickle.loads(pickle.dumps(u))
    try:
        assert np.array_equal(image(clone.reset(seed=3)[0]), image(u.reset(seed=3)[0]))
    finally:
        clone.close()


# -------------------------------------------------------------------------------------------- observations
@pytest.mark.parametrize("obs_mode", ["rgb", "rgbd"])
@pytest.mark.parametrize("env_id", env_ids())
def test_observations_uint8_in_space_and_fresh(env_id: str, obs_mode: str, make_env) -> None:
    """uint8, inside the space, a new buffer every step: scribbling over a returned observation changes
    nothing in the next one (compared with a twin env that is left alone)."""
    env, twin = (make_env(env_id, obs_mode=obs_mode, **SMALL) for _ in range(2))
    channels = 3 if obs_mode == "rgb" else 4
    obs, _ = env.reset(seed=4)
    twin_obs, _ = twin.reset(seed=4)
    actions = np.random.default_rng(2).integers(3, size=40)
    for a in actions:
        img = image(obs)
        assert img.dtype == np.uint8
        assert img.shape == (SMALL["obs_height"], SMALL["obs_width"], channels)
        assert env.observation_space.contains(obs)
        assert np.array_equal(img, image(twin_obs))
        img[...] = 0  # the caller owns the array
        prev = img
        obs, _, terminated, truncated, _ = env.step(int(a))
        twin_obs, *_ = twin.step(int(a))
        assert not np.shares_memory(prev, image(obs))
        if terminated or truncated:
            obs, _ = env.reset()
            twin_obs, _ = twin.reset()


@pytest.mark.parametrize("env_id", env_ids())
def test_info_has_every_key_at_reset_and_every_step(env_id: str, make_env) -> None:
    env = make_env(env_id, reward="dense", **SMALL)
    u = env.unwrapped
    obs, info = env.reset(seed=1)
    infos, observations = [info], [obs]
    for a in np.random.default_rng(3).integers(3, size=60):
        obs, reward, terminated, truncated, info = env.step(int(a))
        assert reward == info["sparse_reward"] + info["shaping"]
        infos.append(info)
        observations.append(obs)
        if terminated or truncated:
            obs, info = env.reset()
            infos.append(info)
            observations.append(obs)
    if isinstance(observations[0], dict):  # the rooms tell the agent its target: the goal index of info
        assert all(o["goal"] == i["goal_index"] for o, i in zip(observations, infos, strict=True))
    for info in infos:
        missing = set(INFO_KEYS) - set(info)
        assert not missing, missing
        assert info["agent_pos"].shape == (2,) and np.all(np.isfinite(info["agent_pos"]))
        assert 0.0 <= info["agent_yaw"] < 2 * math.pi
        assert info["goal_pos"].shape == (2,)
        assert isinstance(info["is_success"], bool)
        assert info["layout_hash"] == u.layout.hash and info["reward_mode"] == "dense"
    assert np.allclose(infos[-1]["agent_pos"], (u._x, u._y)) and infos[-1]["agent_yaw"] == u._yaw
    assert not np.shares_memory(infos[-1]["agent_pos"], infos[-2]["agent_pos"])


@pytest.mark.parametrize("env_id", env_ids())
def test_render_gives_a_larger_uint8_frame(env_id: str, make_env) -> None:
    env = make_env(env_id, render_mode="rgb_array", **SMALL)
    obs, _ = env.reset(seed=0)
    frame = env.render()
    h, w = image(obs).shape[:2]
    scale = env.unwrapped.render_scale
    assert scale > 1
    assert frame.dtype == np.uint8 and frame.shape == (h * scale, w * scale, 3)
    assert frame.std() > 0
    assert not np.shares_memory(frame, env.render())
    # The frame shows the observation's view: downscaled, it is much closer to it than to another view.
    small = frame.reshape(h, scale, w, scale, 3).mean(axis=(1, 3))
    near = np.abs(small - image(obs)[..., :3]).mean()
    env.step(1)
    env.step(1)
    turned = np.abs(small - image(env.step(1)[0])[..., :3]).mean()
    assert near < 0.6 * turned  # measured: near/turned <= 0.41 on every id
    quiet = make_env(env_id, **SMALL)
    quiet.reset(seed=0)
    assert quiet.render() is None


def _dark(px: np.ndarray) -> bool:
    return int(px.max()) < 50  # darker than anything else on the map (walls are (60, 60, 70))


@pytest.mark.parametrize("env_id", env_ids())
def test_top_down_map_and_world_to_pixel_transform(env_id: str, make_env) -> None:
    env = make_env(env_id, **SMALL)
    u = env.unwrapped
    lay = u.layout
    env.reset(seed=2)
    ppc = 16
    tdm = u.top_down_map
    base = tdm.base(ppc)
    assert base.dtype == np.uint8 and base.shape == (lay.height * ppc, lay.width * ppc, 3)
    # The documented transform against the layout: corners of the world onto corners of the image ...
    assert np.allclose(tdm.to_pixel(0.0, lay.extent[1], ppc), (0, 0))
    assert np.allclose(tdm.to_pixel(*lay.extent, ppc), (lay.width * ppc, 0))
    assert np.allclose(tdm.to_pixel(0.0, 0.0, ppc), (0, lay.height * ppc))
    # ... and every cell centre onto the pixel drawn in that cell's colour (row 0 of the layout is north).
    wall_rgb = base[0, 0]
    for r, row in enumerate(lay.rows):
        for c, ch in enumerate(row):
            col, prow = tdm.to_pixel(*lay.cell_center(r, c), ppc)
            assert (col, prow) == ((c + 0.5) * ppc, (r + 0.5) * ppc)
            assert np.array_equal(base[int(prow), int(col)], wall_rgb) == (ch == "#"), (r, c, ch)
    # The agent's marker covers the agent's pixel, wherever it stands.
    seen = []
    for a in (0, 0, 0, 1, 0, 0, 2, 0):
        _, _, terminated, truncated, info = env.step(a)
        assert not (terminated or truncated)
        img = u.top_down(ppc)
        assert img.dtype == np.uint8 and img.shape == base.shape
        col, prow = tdm.to_pixel(*info["agent_pos"], ppc)
        px = int(round(float(prow))), int(round(float(col)))
        assert _dark(img[px]) and not _dark(base[px])
        seen.append((px, img))
    (first, img0), (last, img1) = seen[0], seen[-1]
    assert first != last and _dark(img0[first]) and not _dark(img1[first])
    # Trajectories go through the same transform: a path along the cells' centres is drawn on them.
    path = np.array([lay.cell_center(r, c) for r, c in lay.cells("S")[:2]])
    drawn = u.top_down(ppc, trajectory=path)
    col, prow = tdm.to_pixel(*path.mean(axis=0), ppc)
    px = int(round(float(prow))), int(round(float(col)))
    assert not np.array_equal(drawn[px], u.top_down(ppc)[px])


def _long_view(u: Any) -> tuple[float, float, float, float]:
    """The longest clear straight view of a wall (at most half of ``max_depth``) from a cell centre over bare
    floor or spawn cells, away from objects: (x, y, yaw, distance to the wall face)."""
    lay = u.layout
    things = [tuple(p) for p in u.motion.obstacles[:, :2]] + list(u._episode.extra.get("objects", []))
    best = None
    for r, c in lay.cells(".S"):
        for dr, dc in ((0, -1), (1, 0), (0, 1), (-1, 0)):
            rr, cc = r, c
            while lay.rows[rr + dr][cc + dc] != "#" and lay.rows[rr + dr][cc + dc] in ".S":
                rr, cc = rr + dr, cc + dc
            if lay.rows[rr + dr][cc + dc] != "#":
                continue  # the view ends on a goal, curtain or zone cell, not on a wall
            dist = (abs(rr - r) + abs(cc - c) + 0.5) * lay.cell_size
            x, y = lay.cell_center(r, c)
            yaw = math.atan2(-dr, dc)
            ray = [(x + t * math.cos(yaw), y + t * math.sin(yaw)) for t in np.linspace(0, dist, 60)]
            if dist <= u.max_depth / 2 and (best is None or dist > best[3]) and all(
                    math.dist(p, o) > 0.6 for p in ray for o in things):
                best = (x, y, yaw, dist)
    assert best is not None and best[3] >= 3.0
    return best


@pytest.mark.parametrize("env_id", env_ids())
def test_rgbd_has_metric_depth_that_shrinks_towards_a_wall(env_id: str, make_env) -> None:
    env = make_env(env_id, obs_mode="rgbd", **SMALL)
    rgb_env = make_env(env_id, obs_mode="rgb", **SMALL)
    u = env.unwrapped
    # The documented scaling: v = round(255·min(d, max_depth)/max_depth), d the depth along the view axis.
    m = u.max_depth
    assert u.depth_to_uint8(np.array([0.0, m / 2, m - 1e-9, m, 3 * m])).tolist() == [0, 128, 255, 255, 255]
    with np.errstate(all="raise"):  # no undefined float -> uint8 casts
        assert u.depth_to_uint8(np.array([np.nan, np.inf, -np.inf, -0.5])).tolist() == [255, 255, 0, 0]
    env.reset(seed=0)
    rgb_env.reset(seed=0)
    x, y, yaw, dist = _long_view(u)
    teleport(env, x, y, yaw)
    teleport(rgb_env, x, y, yaw)
    h, w = SMALL["obs_height"], SMALL["obs_width"]
    depths = []
    for _ in range(60):
        obs, _, terminated, _, info = env.step(0)
        rgb_obs, *_ = rgb_env.step(0)
        img = image(obs)
        assert img.shape == (h, w, 4) and not terminated
        assert np.array_equal(img[..., :3], image(rgb_obs))
        moved = math.hypot(info["agent_pos"][0] - x, info["agent_pos"][1] - y)
        # Just above the horizon (TinyRenderer's falls on row h/2 - 1; the rooms' eye is 0.41 m high, so lower rows
        # meet the floor first), and the farthest of the central pixels: a side wall the view runs along can reach
        # one of them, always nearer than the wall ahead.
        centre = float(img[h // 2 - 2: h // 2, w // 2 - 1: w // 2 + 1, 3].max())
        assert centre == pytest.approx(255 * (dist - moved) / m, abs=1.0), moved
        if depths and moved - depths[-1][0] < 1e-6:
            break  # blocked by the wall
        depths.append((moved, centre))
    assert len(depths) >= 8
    assert all(b[1] < a[1] for a, b in zip(depths, depths[1:], strict=False))


# ------------------------------------------------------------------------------------------------ episode end
def _approach(u: Any) -> tuple[float, float, float, float]:
    """A free start on an axis through the goal point, 2.5 steps outside the reward area, from which walking
    straight to the goal meets no wall, object or other target: (x, y, yaw, reach radius)."""
    radius, _ = u._goal_radius()
    reach = radius * u.layout.cell_size
    gx, gy = u._episode.goal_xy
    others = [p for p in u._episode.extra.get("objects", []) if p != (gx, gy)]
    d = reach + 2.5 * u.motion.step_length
    for ux, uy in ((0, -1), (1, 0), (-1, 0), (0, 1)):
        segment = [(gx + s * ux, gy + s * uy) for s in np.linspace(reach - 0.05, d, 40)]
        if all(u.motion.free(*p) for p in segment) and all(
                math.dist(p, o) > reach + 0.1 for p in segment for o in others):
            return gx + d * ux, gy + d * uy, math.atan2(-uy, -ux), reach
    raise AssertionError("no straight approach to the goal")


def _distance(u: Any, p: np.ndarray, q: tuple[float, float]) -> float:
    _, norm = u._goal_radius()
    return float(np.abs(p - q).sum()) if norm == 1 else math.dist(p, q)


@pytest.mark.parametrize("env_id", env_ids())
def test_terminates_with_success_reward_at_the_goal(env_id: str, make_env) -> None:
    env = make_env(env_id, **SMALL)
    u = env.unwrapped
    for seed in range(3):
        env.reset(seed=seed)
        x, y, yaw, reach = _approach(u)
        teleport(env, x, y, yaw)
        goal = u._episode.goal_xy
        outside = 0
        while True:
            _, reward, terminated, truncated, info = env.step(0)
            assert not truncated
            if terminated:
                break
            assert _distance(u, info["agent_pos"], goal) >= reach
            assert reward == pytest.approx(-u.living_penalty) and not info["is_success"]
            outside += 1
            assert outside <= 2, "two steps stay outside the area, the third enters it"
        assert outside == 2
        assert _distance(u, info["agent_pos"], goal) < reach
        assert reward == pytest.approx(u.success_reward - u.living_penalty)
        assert info["is_success"] and info["sparse_reward"] == reward


def test_goal_areas_match_the_issue(make_env) -> None:
    cross = make_env("Tolman/CrossMaze-v0", split="eval", **SMALL).unwrapped
    radii = []
    for _ in range(3):
        cross.reset()
        radii.append(cross._goal_radius())
    assert radii[0] == radii[1] == (2.0, 1) and radii[2][0] < 2.0, "goal 2 has the smaller area"
    assert make_env("Tolman/Playroom-v0", **SMALL).unwrapped._goal_radius() == (2.0, 1)


@pytest.mark.parametrize("env_id", ["Tolman/RoomSeen-v0", "Tolman/RoomUnseen-v0"])
def test_room_wrong_object_terminates_without_success(env_id: str, make_env) -> None:
    env = make_env(env_id, **SMALL)
    u = env.unwrapped
    env.reset(seed=0)
    ep = u._episode
    wrong = ep.extra["objects"][1 - ep.extra["target"]]
    # Retarget the approach helper at the wrong object by swapping it in as the goal point.
    ep.goal_xy, real_goal = wrong, ep.goal_xy
    x, y, yaw, _ = _approach(u)
    ep.goal_xy = real_goal
    teleport(env, x, y, yaw)
    for _ in range(10):
        _, reward, terminated, truncated, info = env.step(0)
        if terminated:
            break
    assert terminated and not truncated and not info["is_success"]
    assert reward == pytest.approx(u.wrong_reward - u.living_penalty)


@pytest.mark.parametrize("env_id", env_ids())
def test_truncates_exactly_at_max_episode_steps(env_id: str, make_env) -> None:
    limit = get_spec(env_id).max_episode_steps
    assert make_env(env_id, **SMALL).spec.max_episode_steps == limit
    # The mazes' 20,000 steps are walked once, in tests/test_protocol.py; here a limit above 1,000 is cut to
    # 1,000 through gym.make (the same TimeLimit wrapper, whatever its horizon).
    limit = min(limit, 1000)
    env = make_env(env_id, max_episode_steps=limit, **SMALL)
    env.reset(seed=0)
    for t in range(1, limit + 1):
        _, reward, terminated, truncated, info = env.step(1)  # turning in place never reaches the goal
        assert not terminated
        assert truncated == (t == limit), t
    assert not info["is_success"]
    u = env.unwrapped
    timeout_penalty = getattr(u, "timeout_penalty", 0.0)
    assert u.timeout_steps == (limit if timeout_penalty else None)
    assert reward == pytest.approx(-u.living_penalty + timeout_penalty)


def test_agent_follows_bfs_path_to_every_goal(make_env) -> None:
    """The driver the PBRS tests rely on really reaches each cross-maze goal, held-out one included."""
    env = make_env("Tolman/CrossMaze-v0", split="eval", **SMALL)
    goals = []
    for k in range(3):
        info0, steps = drive(env, seed=0 if k == 0 else None)
        assert steps[-1].terminated and steps[-1].info["is_success"]
        assert len(steps) < env.spec.max_episode_steps // 4
        goals.append(info0["goal_index"])
    assert goals == [0, 1, 2]


# ---------------------------------------------------------------------------------- TinyRenderer regression
_HANG_SCRIPT = """
import math, sys
import gymnasium as gym
import tolman, tolman.world
if sys.argv[1] == "no-nudge":
    tolman.world._EYE_NUDGE = (0.0, 0.0)
env = gym.make("Tolman/CrossMaze-v0", render_mode="rgb_array")
u = env.unwrapped
u.reset(seed=0)
u._x, u._y, u._yaw = 8.0, 2.0, math.pi / 2
print("ready", flush=True)
obs = u._observe()
frame = u.render()
print("rendered", obs.shape, frame.shape, flush=True)
"""


def _render_pose(mode: str, timeout: float) -> str | None:
    """Render the hang pose in a fresh interpreter; its output, or None when it is still busy after
    ``timeout`` seconds from the moment it is ready to render (then it is killed)."""
    proc = subprocess.Popen([sys.executable, "-c", _HANG_SCRIPT, mode], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    try:
        for line in proc.stdout:
            if line.strip() == "ready":
                break
        else:
            raise AssertionError("the render script died before the render")
        out, _ = proc.communicate(timeout=timeout)
        assert proc.returncode == 0
        return out
    except subprocess.TimeoutExpired:
        return None
    finally:
        proc.kill()
        proc.wait()


def test_view_depth_zero_vertex_does_not_hang_tinyrenderer() -> None:
    """CrossMaze at x=8.0, y=2.0, yaw=π/2 puts a vertex at view depth 0, where TinyRenderer loops forever;
    ``_EYE_NUDGE`` in tolman/world.py avoids it. Run in a subprocess so a regression fails instead of hanging."""
    out = _render_pose("nudge", timeout=60)
    assert out is not None, "rendering the view-depth-0 pose hung (is _EYE_NUDGE still applied?)"
    assert "rendered (64, 114, 3) (256, 456, 3)" in out


def test_hang_pose_really_hangs_without_the_nudge() -> None:
    """Negative control: without the nudge this pose still hangs, so the test above tests something. If a
    PyBullet upgrade fixes the renderer, this fails: then drop the nudge or find a new trigger."""
    assert _render_pose("no-nudge", timeout=5) is None
