"""Probe arithmetic with known answers, and the fast replay and loss paths against sb3-contrib's own (untrained
models on tiny frames; the trained-run tests are in ``test_probes_e2e.py``)."""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from sb3_contrib import RecurrentPPO
from sb3_contrib.common.recurrent.type_aliases import RNNStates
from stable_baselines3.common.vec_env import DummyVecEnv
from torch import nn

import tolman  # noqa: F401  (registers the ids)
from tolman.agents.learners.networks import CompactCNN
from tolman.layout import load_layout
from tolman.probes.directions import ParameterSpace, filter_normalize, parameters, random_directions
from tolman.probes.heatmap import arm_axes, first_arm, most_frequent_path
from tolman.probes.landscape import surface
from tolman.probes.loader import Agent, ProbeRun
from tolman.probes.metrics import action_frequency, decode, mean_pairwise_distance
from tolman.probes.ppo_loss import BatchLoss, collect_batch, sharpness
from tolman.probes.replay import actor_states, critic_values
from tolman.probes.trajectory import Trajectory, play_episodes

CROSS = ("Tolman/CrossMaze-v0", {"obs_width": 24, "obs_height": 16, "max_episode_steps": 30})
ROOM = ("Tolman/RoomSeen-v0", {"obs_width": 16, "obs_height": 16, "max_episode_steps": 20})
TINY = {"features_extractor_class": CompactCNN,
        "features_extractor_kwargs": {"features_dim": 16, "convs": [[8, 3, 2], [8, 3, 2]]}, "lstm_hidden_size": 12,
        "net_arch": []}


def _agent(env_id: str, kwargs: dict, policy: str, **policy_kwargs: object) -> tuple[Agent, ProbeRun]:
    env = DummyVecEnv([lambda: gym.make(env_id, **kwargs)])
    model = RecurrentPPO(policy, env, n_steps=16, seed=0, device="cpu",
                         policy_kwargs={**TINY, **policy_kwargs})
    env.close()
    run = ProbeRun(Path("unused"), {"env": {"id": env_id, "kwargs": kwargs}}, [])
    return Agent(step=0, path=Path("unused"), model=model), run


@pytest.fixture(scope="module", autouse=True)
def one_thread() -> Iterator[None]:
    """One torch thread, as the probe CLI runs: more spin against each other on a small shared CPU."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def cross() -> tuple[Agent, ProbeRun]:
    return _agent(*CROSS, "CnnLstmPolicy", shared_lstm=False, enable_critic_lstm=True)


@pytest.fixture(scope="module")
def room() -> tuple[Agent, ProbeRun]:
    # Dict observations, a stacked LSTM and a shared actor-critic LSTM: the other branches of sb3-contrib's policy.
    return _agent(*ROOM, "MultiInputLstmPolicy", n_lstm_layers=2, shared_lstm=True, enable_critic_lstm=False)


def _hash(module: nn.Module) -> str:
    digest = hashlib.sha256()
    for key, value in sorted(module.state_dict().items()):
        digest.update(key.encode() + value.detach().numpy().tobytes())
    return digest.hexdigest()


# ------------------------------------------------------------------------------------ known answers
def test_mean_pairwise_distance_of_hand_made_vectors() -> None:
    # A 3-4-5 triangle: distances 5, 4 and 3.
    assert mean_pairwise_distance(np.array([[0.0, 0.0], [3.0, 4.0], [0.0, 4.0]])) == pytest.approx(4.0)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(37, 5))
    brute = np.mean([np.linalg.norm(x[i] - x[j]) for i in range(37) for j in range(37) if i != j])
    assert mean_pairwise_distance(x, chunk=8) == pytest.approx(brute, rel=1e-12)
    assert mean_pairwise_distance(np.ones((4, 3))) == 0.0
    with pytest.raises(ValueError, match="at least 2"):
        mean_pairwise_distance(np.ones((1, 3)))


def test_action_frequency_averages_per_episode_shares() -> None:
    # Episode 1: shares (1/2, 1/4, 1/4); episode 2: (0, 1, 0). f_a is their mean, not the pooled count.
    f = action_frequency([[0, 0, 1, 2], [1, 1]], 3)
    np.testing.assert_allclose(f, [0.25, 0.625, 0.125])
    assert f.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(action_frequency([[2, 2, 2]], 3), [0, 0, 1])


def test_filter_normalised_directions() -> None:
    torch.manual_seed(0)
    net = nn.ModuleDict({"conv": nn.Conv2d(3, 4, 3), "fc": nn.Linear(7, 5), "lstm": nn.LSTM(5, 6)})
    weights = parameters(net)
    x, y = random_directions(weights, seed=3)
    for name, w in weights.items():
        if w.dim() <= 1:  # biases: zero in both directions
            assert torch.count_nonzero(x[name]) == 0 and torch.count_nonzero(y[name]) == 0, name
            continue
        for d in (x, y):  # each row's norm is the weight row's
            rows = d[name].reshape(w.shape[0], -1)
            torch.testing.assert_close(rows.norm(dim=1), w.reshape(w.shape[0], -1).norm(dim=1))
    dot = sum(float((x[n].double() * y[n].double()).sum()) for n in weights)
    norm = np.sqrt(sum(float((x[n].double() ** 2).sum()) for n in weights))
    assert abs(dot) < 1e-6 * norm**2  # orthogonal
    again = random_directions(weights, seed=3)
    assert all(torch.equal(x[n], again[0][n]) and torch.equal(y[n], again[1][n]) for n in weights)  # seeded
    assert not torch.equal(x["fc.weight"], random_directions(weights, seed=4)[0]["fc.weight"])
    # filter_normalize on its own: rows rescaled, 1-D zeroed
    d = filter_normalize({"fc.weight": torch.ones(5, 7), "fc.bias": torch.ones(5)}, weights)
    torch.testing.assert_close(d["fc.weight"].norm(dim=1), weights["fc.weight"].norm(dim=1))
    assert torch.count_nonzero(d["fc.bias"]) == 0


def test_decoding_recovers_a_planted_linear_signal_and_is_at_chance_when_shuffled() -> None:
    rng = np.random.default_rng(0)
    episodes = np.repeat(np.arange(30), 25)
    features = rng.normal(size=(len(episodes), 12))
    positions = features @ rng.normal(size=(12, 2)) + 0.05 * rng.normal(size=(len(episodes), 2))
    goals = np.argmax(features @ rng.normal(size=(12, 3)), axis=1)
    planted = decode(features, positions, goals, episodes, folds=5)
    assert planted.r2_position > 0.95 and planted.goal_accuracy > 0.85
    assert planted.n_samples == 750 and planted.n_episodes == 30
    perm = rng.permutation(len(episodes))
    shuffled = decode(features, positions[perm], goals[perm], episodes, folds=5)
    assert shuffled.r2_position < 0.05
    assert abs(shuffled.goal_accuracy - 1 / 3) < 0.08
    assert shuffled.goal_accuracy <= shuffled.goal_chance + 0.05


def test_arm_choice_on_the_cross_layout() -> None:
    layout = load_layout("cross")
    axes = arm_axes(layout)
    assert axes is not None and [a.goal for a in axes] == [0, 1, 2]
    stem = [(8.0, y) for y in np.arange(1.5, 7.0, 0.25)]  # up the stem to the junction
    assert first_arm(np.array(stem), axes) is None
    north = stem + [(8.0, y) for y in np.arange(7.0, 12.0, 0.25)]
    assert first_arm(np.array(north), axes) == 1
    east_then_west = stem + [(x, 8.0) for x in np.arange(8.0, 11.0, 0.25)] + [(x, 8.0) for x in np.arange(11, 3, -0.25)]
    assert first_arm(np.array(east_then_west), axes) == 2
    assert arm_axes(load_layout("room")) is None  # no curtained junction
    a, b = ((0, 0), (0, 1)), ((0, 0), (1, 0), (1, 1))
    assert most_frequent_path([b, a, b, a]) == (a, 2)  # tie: the shorter
    assert most_frequent_path([b, a, b]) == (b, 2)


# ------------------------------------------------------------------------------------ fast paths
def _two_episodes(agent: Agent, run: ProbeRun) -> Trajectory:
    env = run.make_env()
    try:
        return Trajectory.from_episodes(play_episodes(agent, env, 2, seed=1))
    finally:
        env.close()


@pytest.mark.parametrize("which", ["cross", "room"])
def test_batched_replay_equals_step_by_step_predict(which: str, request: pytest.FixtureRequest) -> None:
    agent, run = request.getfixturevalue(which)
    traj = _two_episodes(agent, run)
    assert traj.episode_starts.sum() == 2 and traj.n_steps > 20
    h, c = actor_states(agent, traj.obs, traj.episode_starts)
    state, ref_h, ref_c = None, [], []
    for t in range(traj.n_steps):
        obs = {k: v[t] for k, v in traj.obs.items()} if isinstance(traj.obs, dict) else traj.obs[t]
        _, state = agent.model.predict(obs, state=state, episode_start=np.array([traj.episode_starts[t]]))
        ref_h.append(state[0][:, 0])
        ref_c.append(state[1][:, 0])
    np.testing.assert_allclose(h.numpy(), np.array(ref_h), atol=1e-5)
    np.testing.assert_allclose(c.numpy(), np.array(ref_c), atol=1e-5)


@pytest.fixture(scope="module")
def room_ff_critic() -> tuple[Agent, ProbeRun]:
    # The third critic path (no LSTM: a linear layer on the features), on a critic CNN of its own.
    return _agent(*ROOM, "MultiInputLstmPolicy", shared_lstm=False, enable_critic_lstm=False,
                  share_features_extractor=False)


@pytest.mark.parametrize("which", ["cross", "room", "room_ff_critic"])
def test_replayed_critic_values_equal_the_step_by_step_forward(which: str, request: pytest.FixtureRequest) -> None:
    from sb3_contrib.common.recurrent.type_aliases import RNNStates

    agent, run = request.getfixturevalue(which)
    traj = _two_episodes(agent, run)
    values = critic_values(agent, traj.obs, traj.episode_starts)
    policy = agent.model.policy
    shape = (policy.lstm_hidden_state_shape[0], 1, policy.lstm_hidden_state_shape[2])
    states = RNNStates(*(tuple(torch.zeros(shape) for _ in range(2)) for _ in range(2)))
    reference = []
    with torch.no_grad():
        for t in range(traj.n_steps):
            obs = {k: v[t] for k, v in traj.obs.items()} if isinstance(traj.obs, dict) else traj.obs[t]
            obs_t = agent.obs_tensor(obs)
            _, value, _, states = policy.forward(obs_t, states, torch.tensor([float(traj.episode_starts[t])]))
            reference.append(float(value))
    assert values.shape == (traj.n_steps,)
    np.testing.assert_allclose(values, reference, atol=1e-5)
    assert np.ptp(values) > 0, "the values vary over the episode: the replay is not a constant"


@pytest.mark.parametrize("which", ["cross", "room"])
def test_batch_loss_equals_per_sequence_evaluate_actions(which: str, request: pytest.FixtureRequest) -> None:
    agent, run = request.getfixturevalue(which)
    batch = collect_batch(agent, run, n_envs=2, n_steps=40, warmup=5, seed=0)
    assert batch.episode_starts[:, 1:].any() and not batch.episode_starts[:, 0].all()  # resets inside, carried states
    policy, meta = agent.model.policy, batch.meta
    values, log_probs, entropies = [], [], []
    with torch.no_grad():
        for e in range(2):  # sb3-contrib's own path: one sequence, stored states, its per-step reset loop
            obs = {k: v[e] for k, v in batch.obs.items()} if isinstance(batch.obs, dict) else batch.obs[e]
            states = RNNStates(*[tuple(torch.as_tensor(s[:, e: e + 1]) for s in pair)
                                 for pair in (batch.initial_pi, batch.initial_vf)])
            v, lp, ent = policy.evaluate_actions(policy.obs_to_tensor(obs)[0], torch.as_tensor(batch.actions[e]),
                                                 states, torch.as_tensor(batch.episode_starts[e], dtype=torch.float32))
            values.append(v.flatten())
            log_probs.append(lp)
            entropies.append(ent)
        v, lp, ent = torch.cat(values), torch.cat(log_probs), torch.cat(entropies)
        # the stored rollout is what the collector computed step by step
        np.testing.assert_allclose(lp.numpy(), batch.log_probs.reshape(-1), atol=1e-5)
        np.testing.assert_allclose(v.numpy(), batch.values.reshape(-1), atol=1e-5)
        adv = torch.as_tensor(batch.advantages.reshape(-1), dtype=torch.float32)
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        ratio = torch.exp(lp - torch.as_tensor(batch.log_probs.reshape(-1), dtype=torch.float32))
        clip = meta["clip_range"]
        policy_loss = -torch.min(adv * ratio, adv * torch.clamp(ratio, 1 - clip, 1 + clip)).mean()
        value_loss = ((torch.as_tensor(batch.returns.reshape(-1), dtype=torch.float32) - v) ** 2).mean()
        expected = policy_loss - meta["ent_coef"] * ent.mean() + meta["vf_coef"] * value_loss
        got = BatchLoss(batch, agent)(policy)
    assert float(got["loss"]) == pytest.approx(float(expected), abs=1e-5)
    assert float(got["value_loss"]) == pytest.approx(float(value_loss), abs=1e-5)
    assert float(got["entropy"]) == pytest.approx(float(ent.mean()), abs=1e-6)


def test_sharpness_is_zero_at_rho_zero_and_non_negative_otherwise(cross: tuple[Agent, ProbeRun]) -> None:
    agent, run = cross
    loss_fn = BatchLoss(collect_batch(agent, run, n_envs=1, n_steps=48, warmup=3, seed=2), agent)
    before = _hash(agent.model.policy)
    zero = sharpness(agent.model.policy, loss_fn, rho=0.0)
    assert zero["sharpness"] == 0.0 and zero["loss_perturbed"] == zero["loss"]
    for rho in (0.002, 0.02, 0.2):
        s = sharpness(agent.model.policy, loss_fn, rho=rho)
        assert s["sharpness"] >= 0.0 and s["grad_norm"] > 0
        assert s["sharpness"] == pytest.approx(max(s["loss_perturbed"] - s["loss"], 0.0))
    assert _hash(agent.model.policy) == before  # the probe works on a copy
    # the landscape's centre is θ itself, and its grid leaves the policy untouched too
    x, y = random_directions(parameters(agent.model.policy), seed=0)
    grid = surface(agent, loss_fn, x, y, np.array([-1.0, 0.0, 1.0]), np.array([-1.0, 0.0, 1.0]))
    assert grid["loss"][1, 1] == pytest.approx(zero["loss"], rel=1e-6)
    assert _hash(agent.model.policy) == before
    space = ParameterSpace(agent.model.policy)
    with space.at(parameters(agent.model.policy), (1.0, x)) as moved:
        assert not torch.equal(moved.action_net.weight, agent.model.policy.action_net.weight)


def test_panel_titles_break_run_names_at_their_parts() -> None:
    from tolman.probes.plots import panel_title

    label = "Tolman-CrossMaze-v0__held_out_goal=2__sparse__s0 (sparse)"
    lines = panel_title(label).split("\n")
    assert len(lines) > 1 and all(len(line) <= 34 for line in lines)
    assert " ".join(lines).replace(" · ", "__") == label  # nothing dropped, only re-broken
    assert panel_title("short") == "short"


# ------------------------------------------------------------------------------------ shared run-file helpers
def test_probes_and_resume_read_checkpoints_by_the_one_definition(tmp_path: Path,
                                                                  cross: tuple[Agent, ProbeRun]) -> None:
    """``agents/rundir/checkpoints.py`` validates for both: a probe needs the model's members, a resume also the
    state (whose step must match the file name); a CRC failure or missing members fail either."""
    import io
    import zipfile

    from tolman.agents.rundir.checkpoints import (
        MODEL_MEMBERS,
        REQUIRED_MEMBERS,
        check_archive,
        read_checkpoint,
        save_checkpoint,
    )
    from tolman.probes.loader import CheckpointError

    agent, _ = cross
    assert set(MODEL_MEMBERS) < set(REQUIRED_MEMBERS) and "tolman_state.json" in REQUIRED_MEMBERS
    bare = io.BytesIO()
    agent.model.save(bare)  # a plain SB3 save: a model, not a checkpoint training resumes from
    with zipfile.ZipFile(bare) as archive:
        assert set(MODEL_MEMBERS) <= check_archive(archive, MODEL_MEMBERS)
        with pytest.raises(zipfile.BadZipFile, match=r"^missing tolman_state\.json$"):
            check_archive(archive)
    empty = io.BytesIO()
    with zipfile.ZipFile(empty, "w") as archive:
        archive.writestr("other", b"x")
    with zipfile.ZipFile(empty) as archive, pytest.raises(zipfile.BadZipFile, match=r"^missing data, policy\.pth$"):
        check_archive(archive, MODEL_MEMBERS)

    steps, agent.model.num_timesteps = agent.model.num_timesteps, 64
    try:
        path = save_checkpoint(agent.model, tmp_path, {"stage_switches": [], "steps": 64})
    finally:
        agent.model.num_timesteps = steps
    assert path.name == "step_64.zip" and read_checkpoint(path).step == 64
    renamed = path.rename(path.with_name("step_128.zip"))
    with pytest.raises(ValueError, match="file name says step 128 but the state says 64"):
        read_checkpoint(renamed)
    run = ProbeRun(tmp_path, {"env": {"id": CROSS[0], "kwargs": CROSS[1]}}, [(128, renamed)])
    assert run.load(128).step == 128  # a probe takes the step from the name and needs no state
    renamed.write_bytes(renamed.read_bytes()[:3000])
    with pytest.raises(CheckpointError, match=r"step_128\.zip is unreadable \("):
        run.load(128)


def test_json_default_converts_numpy_and_paths_and_refuses_the_rest() -> None:
    import json

    from tolman.agents.rundir.files import json_default

    data = {"a": np.int64(3), "b": np.float32(0.5), "c": np.arange(3), "d": Path("x/y"), "e": np.bool_(True)}
    assert json.dumps(data, default=json_default) == '{"a": 3, "b": 0.5, "c": [0, 1, 2], "d": "x/y", "e": true}'
    with pytest.raises(TypeError, match="not JSON serialisable: object"):
        json.dumps({"f": object()}, default=json_default)


def test_save_figure_writes_what_savefig_writes_and_closes_the_figure(tmp_path: Path) -> None:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tolman.agents.rundir.files import save_figure

    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot([0, 1], [1, 0])
    expected = io.BytesIO()
    fig.savefig(expected, format="png", dpi=50)
    assert save_figure(fig, tmp_path / "sub" / "f.png", dpi=50) == tmp_path / "sub" / "f.png"
    assert (tmp_path / "sub" / "f.png").read_bytes() == expected.getvalue()
    assert not plt.fignum_exists(fig.number)
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["f.png"]  # no temp file left behind


def test_sweep_probes_are_the_probe_modules_functions_and_csvs(tmp_path: Path) -> None:
    import importlib

    from tolman.agents.sweep.probes import _PROBES, SWEEP_PROBES, run_probes
    from tolman.references import import_reference

    assert set(SWEEP_PROBES) == {"sharpness", "rnn-distance", "actions", "map-decoding", "choice", "final-eval",
                                 "goal-use"}
    for name, csv in SWEEP_PROBES.items():
        module = importlib.import_module(f"tolman.probes.{name.replace('-', '_')}")
        function = import_reference(_PROBES[name][0], "probe")
        assert module.CSV == csv and callable(function) and function.__module__ == module.__name__
    with pytest.raises(RuntimeError, match=r"^probe actions failed on .*: ValueError: RUN_DIR .* has no manifest"):
        run_probes(tmp_path, ["actions"])


def test_batch_settings_are_checked_naming_their_flags(cross: tuple[Agent, ProbeRun]) -> None:
    agent, run = cross
    for kwargs, message in (({"n_envs": 0}, "--batch-envs must be a positive int, got 0"),
                            ({"n_steps": 1}, "--batch-steps must be >= 2, got 1"),
                            ({"warmup": -1}, "--warmup must be a non-negative int, got -1")):
        with pytest.raises(ValueError, match=message):
            collect_batch(agent, run, **kwargs)
