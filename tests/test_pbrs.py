"""Potential-based reward shaping (Ng, Harada & Russell 1999) on every registered id.

* ``shaping = γ·Φ(s') − Φ(s)`` every step, with Φ(s') := 0 when the episode terminates and kept on truncation,
  so the discounted shaping of an episode telescopes to −Φ(s₀) (terminated) or γ^T·Φ(s_T) − Φ(s₀) (truncated);
* reward = sparse reward + shaping, shaping exactly 0 in sparse mode, ``set_reward`` from the next reset on;
* on a tabular abstraction of each layout, value iteration finds the same optimal policy with and without the
  shaping, and a bonus that is *not* potential-based changes it (negative control).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from conftest import SMALL, Step, drive

from tolman.potentials import shaping
from tolman.registry import env_ids


def _phi(u: Any, info: dict[str, Any]) -> float:
    """Φ recomputed from the pose in ``info`` with the env's potential function (not the env's stored Φ)."""
    dx, dy = info["agent_pos"] - info["goal_pos"]
    return u.potential_fn(float(dx), float(dy))


def _check_steps(u: Any, info0: dict[str, Any], steps: list[Step], gamma: float) -> tuple[np.ndarray, list[float]]:
    """Per-step PBRS identities; returns the shaping terms and Φ(s_0..s_T) (0 at a terminal state)."""
    phis = [_phi(u, info0)] + [0.0 if s.terminated else _phi(u, s.info) for s in steps]
    assert info0["potential"] == phis[0] and info0["shaping"] == 0.0
    for t, s in enumerate(steps):
        assert s.info["shaping"] == pytest.approx(gamma * phis[t + 1] - phis[t], abs=1e-12), t
        assert s.info["potential"] == pytest.approx(phis[t + 1], abs=1e-12), t
        assert s.reward == s.info["sparse_reward"] + s.info["shaping"]
    return np.array([s.info["shaping"] for s in steps]), phis


def _discounted(x: np.ndarray, gamma: float) -> float:
    return float(x @ gamma ** np.arange(len(x)))


@pytest.mark.parametrize("env_id", env_ids())
def test_terminated_episode_shaping_telescopes_to_minus_phi0(env_id: str, make_env) -> None:
    gamma = 0.9  # not the default, so the env must use the kwarg
    env = make_env(env_id, reward="dense", shaping_gamma=gamma, **SMALL)
    u = env.unwrapped
    info0, steps = drive(env, seed=3)
    assert steps[-1].terminated and steps[-1].info["is_success"]
    assert _phi(u, steps[-1].info) > 0, "Φ is positive at the goal, so zeroing it on termination matters"
    terms, phis = _check_steps(u, info0, steps, gamma)
    assert abs(_discounted(terms, gamma) + phis[0]) < 1e-9
    # Every suffix is an episode started at s_k: its discounted shaping is −Φ(s_k), non-zero near the goal.
    for k in range(len(steps)):
        assert abs(_discounted(terms[k:], gamma) + phis[k]) < 1e-9, k
    assert sum(p > 0 for p in phis) >= 2


@pytest.mark.parametrize("env_id", env_ids())
def test_truncated_episode_keeps_the_last_potential(env_id: str, make_env) -> None:
    gamma = 0.999  # γ^T stays large enough (≥ 0.37 at T = 1000) for Φ(s_T) to show in the sum
    # The mazes' registered 20,000 steps would make γ^T·Φ(s_T) vanish: truncate at 1,000 at most (the rule does not
    # depend on the limit; tests/test_protocol.py checks a full 20,000-step truncation).
    limit = min(gym.spec(env_id).max_episode_steps, 1000)
    env = make_env(env_id, reward="dense", shaping_gamma=gamma, max_episode_steps=limit, **SMALL)
    u = env.unwrapped
    # Walk well into the potential's radius (not into the goal), then turn in place until the TimeLimit truncates.
    high = 0.4 * u.potential_fn(0.0, 0.0)
    info0, steps = drive(env, seed=3, stop=lambda info: info["potential"] >= high)
    assert not (steps[-1].terminated or steps[-1].truncated)
    while not steps[-1].truncated:
        _, reward, terminated, truncated, info = env.step(1)
        steps.append(Step(1, float(reward), terminated, truncated, info))
    assert len(steps) == env.spec.max_episode_steps and not any(s.terminated for s in steps)
    terms, phis = _check_steps(u, info0, steps, gamma)
    assert phis[-1] > 0 and steps[-1].info["potential"] == phis[-1], "Φ(s_T) is kept on truncation"
    expected = gamma ** len(steps) * phis[-1] - phis[0]
    assert abs(_discounted(terms, gamma) - expected) < 1e-9
    assert abs(expected + phis[0]) > 1e-3, "the γ^T·Φ(s_T) term is large enough to tell the rules apart"


@pytest.mark.parametrize("env_id", env_ids())
def test_reward_is_sparse_plus_shaping_and_sparse_mode_is_unshaped(env_id: str, make_env) -> None:
    runs = {}
    for mode in ("sparse", "dense"):
        env = make_env(env_id, reward=mode, **SMALL)
        info0, steps = drive(env, seed=5)
        assert info0["reward_mode"] == mode and info0["shaping"] == 0.0
        for s in steps:
            assert s.info["reward_mode"] == mode
            assert s.reward == s.info["sparse_reward"] + s.info["shaping"]
        runs[mode] = steps
    assert all(s.info["shaping"] == 0.0 and s.reward == s.info["sparse_reward"] for s in runs["sparse"])
    # Same seed, same states: the task reward does not depend on the mode, the shaping does.
    assert [s.info["sparse_reward"] for s in runs["sparse"]] == [s.info["sparse_reward"] for s in runs["dense"]]
    assert sum(s.info["shaping"] != 0.0 for s in runs["dense"]) >= 2


@pytest.mark.parametrize("env_id", env_ids())
def test_set_reward_takes_effect_from_the_next_reset(env_id: str, make_env) -> None:
    env = make_env(env_id, reward="sparse", **SMALL)
    u = env.unwrapped
    _, info = env.reset(seed=5)
    u.set_reward("dense")
    assert info["reward_mode"] == u.reward_mode == "sparse"
    _, steps = drive(env, reset=False)  # the rest of this episode stays sparse, all the way to the goal
    assert steps[-1].terminated
    assert all(s.info["reward_mode"] == "sparse" and s.info["shaping"] == 0.0 for s in steps)
    info0, steps = drive(env, seed=5, stop=lambda info: info["shaping"] != 0.0)
    assert info0["reward_mode"] == "dense" and steps[-1].info["shaping"] != 0.0
    u.set_reward("sparse")  # mid-episode: this episode stays dense
    _, rest = drive(env, reset=False)
    assert rest[-1].terminated and all(s.info["reward_mode"] == "dense" for s in rest)
    assert any(s.info["shaping"] != 0.0 for s in rest)
    _, info = env.reset()
    assert info["reward_mode"] == "sparse"
    assert env.step(0)[4]["shaping"] == 0.0


# ------------------------------------------------------------------------------------------- value iteration
MOVES = ((1, 0), (-1, 0), (0, 1), (0, -1))
VI_GAMMA = 0.99


class LatticeMDP:
    """The env as a deterministic tabular MDP: states are the free points of a half-cell lattice (so the
    rooms' 0.45 m touch radius always contains one), actions the 4 moves of half a cell (blocked moves stay),
    rewards the env's sparse task reward on arrival, and arriving where the env terminates is absorbing."""

    def __init__(self, u: Any) -> None:
        lay = u.layout
        h = lay.cell_size / 2
        nx, ny = (round(e / h) for e in lay.extent)
        keys = [(i, j) for j in range(ny) for i in range(nx) if u.motion.free((i + 0.5) * h, (j + 0.5) * h)]
        index = {k: n for n, k in enumerate(keys)}
        self.points = np.array([((i + 0.5) * h, (j + 0.5) * h) for i, j in keys])
        self.phi = np.array([u.potential(x, y) for x, y in self.points])
        task = [u._task(x, y) for x, y in self.points]
        self.terminal = np.array([t[1] for t in task])
        self.success = np.array([t[2] for t in task])
        self.next = np.array([[index.get((i + di, j + dj), index[(i, j)]) for di, dj in MOVES] for i, j in keys])
        self.reward = np.array([[task[s][0] for s in row] for row in self.next])
        self.done = self.terminal[self.next]

    def shaping(self, gamma: float) -> np.ndarray:
        """The env's PBRS term for every (s, a): ``tolman.potentials.shaping`` with Φ(s') = 0 on termination."""
        return np.array([[shaping(gamma, self.phi[s], self.phi[s2], bool(d)) for s2, d in zip(row, done, strict=True)]
                         for s, (row, done) in enumerate(zip(self.next, self.done, strict=True))])

    def q_values(self, reward: np.ndarray, gamma: float) -> np.ndarray:
        v = np.zeros(len(self.points))
        for _ in range(20_000):
            q = reward + gamma * np.where(self.done, 0.0, v[self.next])
            v_new = np.where(self.terminal, 0.0, q.max(axis=1))
            if np.abs(v_new - v).max() < 1e-13:
                return q
            v = v_new
        raise AssertionError("value iteration did not converge")

    def optimal_actions(self, q: np.ndarray) -> list[frozenset[int]]:
        """The greedy action set of every non-terminal state (ties within 1e-9 kept together)."""
        return [frozenset(np.flatnonzero(row >= row.max() - 1e-9)) for row, t in zip(q, self.terminal, strict=True)
                if not t]

    def greedy_rollout_succeeds(self, q: np.ndarray, start: int) -> bool:
        s = start
        for _ in range(len(self.points)):
            a = int(np.argmax(q[s]))
            if self.done[s, a]:
                return bool(self.success[self.next[s, a]])
            s = self.next[s, a]
        return False


def _episodes(env_id: str, make_env) -> Iterator[Any]:
    """Unwrapped envs reset to a few different goals (all three cross-maze goals, two draws elsewhere)."""
    if env_id == "Tolman/CrossMaze-v0":
        u = make_env(env_id, split="eval", **SMALL).unwrapped
        u.reset(seed=0)
        yield u
        for _ in range(2):
            u.reset()
            yield u
    else:
        u = make_env(env_id, **SMALL).unwrapped
        for seed in (0, 1):
            u.reset(seed=seed)
            yield u


@pytest.mark.parametrize("env_id", env_ids())
def test_value_iteration_policy_is_invariant_to_the_shaping(env_id: str, make_env) -> None:
    for u in _episodes(env_id, make_env):
        mdp = LatticeMDP(u)
        assert mdp.success.any() and (mdp.phi > 0).sum() > 1 and not mdp.terminal.all()
        q = mdp.q_values(mdp.reward, VI_GAMMA)
        q_shaped = mdp.q_values(mdp.reward + mdp.shaping(VI_GAMMA), VI_GAMMA)
        live = ~mdp.terminal
        # The theorem: Q'(s, a) = Q(s, a) − Φ(s), so the greedy policies agree.
        assert np.allclose(q_shaped[live], q[live] - mdp.phi[live, None], atol=1e-9)
        assert mdp.optimal_actions(q_shaped) == mdp.optimal_actions(q)
        start = int(np.argmin(np.hypot(*(mdp.points - (u._x, u._y)).T)))
        assert mdp.greedy_rollout_succeeds(q, start) and mdp.greedy_rollout_succeeds(q_shaped, start)
        assert sum(len(a) == 1 for a in mdp.optimal_actions(q)) > 0.2 * live.sum(), "a non-trivial policy"


def test_non_potential_bonus_changes_the_optimal_policy(make_env) -> None:
    """Negative control: +0.1 for every step spent near the goal (where Φ > 0) without arriving does not
    telescope, so hovering beats finishing and the comparison above would catch such a reward."""
    u = make_env("Tolman/CrossMaze-v0", split="eval", **SMALL).unwrapped
    u.reset(seed=0)
    mdp = LatticeMDP(u)
    bonus = np.where((mdp.phi[mdp.next] > 0) & ~mdp.done, 0.1, 0.0)
    q = mdp.q_values(mdp.reward, VI_GAMMA)
    q_bonus = mdp.q_values(mdp.reward + bonus, VI_GAMMA)
    start = int(np.argmin(np.hypot(*(mdp.points - (u._x, u._y)).T)))
    assert mdp.optimal_actions(q_bonus) != mdp.optimal_actions(q)
    assert mdp.greedy_rollout_succeeds(q, start) and not mdp.greedy_rollout_succeeds(q_bonus, start)
