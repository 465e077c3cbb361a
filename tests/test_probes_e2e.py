"""``tolman probe`` end to end on a tiny trained run: every command writes its CSV and PNG, checkpoints stay
byte-identical, results repeat exactly, comparisons and ``--pair`` work, and bad run dirs fail in one line."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.vec_env import DummyVecEnv

from tolman.agents.train import TrainConfig, train
from tolman.cli import main
from tolman.probes import load_run
from tolman.testing import FakeMazeEnv

#: Tiny frames and 32-step episodes (a ``gym.make`` kwarg the manifest records, so probes replay the same env).
ENV_KWARGS = {"obs_width": 24, "obs_height": 16, "max_episode_steps": 32}
RECIPE = """
"*":
  policy: CnnLstmPolicy
  n_steps: 64
  batch_size: 128
  n_epochs: 1
  policy_kwargs:
    features_extractor_class: tolman.agents.learners.networks:CompactCNN
    features_extractor_kwargs: {features_dim: 16, convs: [[8, 3, 2], [8, 3, 2]]}
    lstm_hidden_size: 16
    shared_lstm: false
    enable_critic_lstm: true
    net_arch: []
  eval: {episodes: 3}
"""
STEPS = [1024, 2048, 3072]
#: A small frozen batch, so landscape and sharpness take a second.
BATCH = ["--batch-envs", "1", "--batch-steps", "24", "--warmup", "4"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """CrossMaze, S2D switching at 1024, 3072 steps, checkpoints at 1024, 2048, 3072 (about 10 s)."""
    root = tmp_path_factory.mktemp("probe_run")
    (root / "tiny.yaml").write_text(RECIPE)
    result = train(TrainConfig(env_id="Tolman/CrossMaze-v0", schedule="s2d@1024", seed=0, steps=3072,
                               out=root / "run", recipe=str(root / "tiny.yaml"), n_envs=2, checkpoint_every=1024,
                               eval_every=0, eval_episodes=3, env_kwargs=ENV_KWARGS, vec_env="dummy", progress=False))
    assert result.status == "complete" and load_run(result.run_dir).steps == STEPS
    return result.run_dir


def copy_run(run: Path, dest: Path) -> Path:
    return Path(shutil.copytree(run, dest, ignore=shutil.ignore_patterns("probes")))


def probe(*args: object) -> int:
    return main(["probe", *(str(a) for a in args), "--no-progress"])


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def fingerprints(run: Path) -> dict[str, tuple[str, str]]:
    """Per checkpoint: the file's sha256 and the sha256 of its loaded state_dict."""
    out = {}
    loaded = load_run(run)
    for step, path in loaded.checkpoints:
        digest = hashlib.sha256()
        for key, value in sorted(loaded.load_model(step).policy.state_dict().items()):
            digest.update(key.encode() + value.numpy().tobytes())
        out[path.name] = (hashlib.sha256(path.read_bytes()).hexdigest(), digest.hexdigest())
    return out


def test_every_probe_writes_its_csv_and_png_and_leaves_checkpoints_untouched(tiny_run: Path, tmp_path: Path) -> None:
    run = copy_run(tiny_run, tmp_path / "run")
    before = fingerprints(run)
    out = run / "probes"
    assert probe("record", run, "--max-episodes", "2") == 0
    traj = np.load(out / "trajectory.npz")
    assert json.loads(str(traj["meta"]))["fallback"]  # a 3k-step agent does not solve the cross maze: said so
    assert probe("rnn-distance", run) == 0
    distance = rows(out / "rnn_distance.csv")
    assert [int(r["step"]) for r in distance] == STEPS and all(float(r["mean_distance"]) > 0 for r in distance)
    assert json.loads((out / "rnn_distance.meta.json").read_text())["trajectory"]["fallback"]
    states = np.load(out / "rnn_states.npz")
    assert states["h_1024"].shape == (int(traj["lengths"].sum()), 1, 16) and "c_3072" in states.files

    assert probe("actions", run, "--episodes", "2") == 0
    freq = rows(out / "action_frequency.csv")
    assert len(freq) == 3 * len(STEPS)
    for step in STEPS:
        assert sum(float(r["frequency"]) for r in freq if int(r["step"]) == step) == pytest.approx(1.0, abs=1e-5)

    assert probe("heatmap", run, "--episodes", "3") == 0
    arms = rows(out / "arm_choice.csv")
    for step in STEPS:
        for goal in (0, 1, 2):  # the eval split cycles all three goals, the held-out one included
            shares = [float(r["share"]) for r in arms if int(r["step"]) == step and r["goal"] == str(goal)]
            assert sum(shares) == pytest.approx(1.0, abs=1e-5)
    occupancy = np.load(out / "heatmap" / "occupancy.npz")
    assert occupancy["step_3072"].shape[0] == 3 and occupancy["step_3072"].sum() == pytest.approx(3.0)

    assert probe("map-decoding", run, "--episodes", "4", "--folds", "2") == 0
    decoding = rows(out / "map_decoding.csv")
    assert [int(r["step"]) for r in decoding] == [0, *STEPS] and decoding[0]["network"] == "random init"
    assert all(int(r["n_episodes"]) == 4 for r in decoding)

    assert probe("landscape", run, "--resolution", "3", *BATCH) == 0
    assert probe("sharpness", run, *BATCH) == 0
    sharp = rows(out / "sharpness.csv")
    assert [int(r["step"]) for r in sharp] == STEPS and all(float(r["sharpness"]) >= 0 for r in sharp)
    land = np.load(out / "landscape.npz")
    assert land["loss"].shape == (3, 3, 3) and list(land["alphas"]) == [-10.0, 0.0, 10.0]
    # the grid's centre is θ, on the very batch sharpness used: the two probes agree on L(θ)
    np.testing.assert_allclose(land["loss"][:, 1, 1], [float(r["loss"]) for r in sharp], rtol=1e-5, atol=1e-7)

    for name in ("trajectory.png", "rnn_distance.png", "action_frequency.png", "arm_choice.png",
                 "heatmap/step_1024.png", "heatmap/step_3072.png", "map_decoding.png", "landscape_surface.png",
                 "landscape_contour.png", "sharpness.png"):
        assert (out / name).stat().st_size > 2000, name
    assert fingerprints(run) == before  # probes never change a checkpoint


def test_probes_are_deterministic(tiny_run: Path, tmp_path: Path) -> None:
    outputs = []
    for k in range(2):
        run = copy_run(tiny_run, tmp_path / f"run{k}")
        assert probe("record", run, "--max-episodes", "2") == 0
        assert probe("rnn-distance", run, "--checkpoints", "first,last") == 0
        assert probe("actions", run, "--episodes", "1", "--checkpoints", "last", "--seed", "5") == 0
        assert probe("map-decoding", run, "--episodes", "3", "--folds", "3", "--checkpoints", "last") == 0
        assert probe("sharpness", run, *BATCH, "--checkpoints", "last") == 0
        assert probe("landscape", run, "--resolution", "3", *BATCH, "--checkpoints", "last") == 0
        out = run / "probes"
        outputs.append({name: (out / name).read_text() for name in
                        ("rnn_distance.csv", "action_frequency.csv", "map_decoding.csv", "sharpness.csv")}
                       | {"landscape": np.load(out / "landscape.npz")["loss"].tobytes(),
                          "trajectory": np.load(out / "trajectory.npz")["actions"].tobytes()})
    assert outputs[0] == outputs[1]


def _branch(run: Path, dest: Path) -> Path:
    """A second run that shares run's checkpoints up to 2048 and differs after (as S2D and Only Sparse would)."""
    other = copy_run(run, dest)
    manifest = json.loads((other / "manifest.json").read_text())
    manifest.update(run_name=dest.name, stage_switches=[], schedule={**manifest["schedule"], "spec": "sparse",
                                                                     "stages": ["sparse"], "switch_steps": []})
    (other / "manifest.json").write_text(json.dumps(manifest))
    last = other / "checkpoints" / "step_3072.zip"
    model = RecurrentPPO.load(last, device="cpu")
    with torch.no_grad():
        for p in model.policy.parameters():
            p.add_(0.05 * torch.randn(p.shape, generator=torch.Generator().manual_seed(1)))
    buffer = io.BytesIO()
    model.save(buffer)
    last.write_bytes(buffer.getvalue())
    return other


def test_comparisons_and_pair(tiny_run: Path, tmp_path: Path) -> None:
    a = copy_run(tiny_run, tmp_path / "s2d")
    b = _branch(tiny_run, tmp_path / "sparse")
    compare = tmp_path / "compare"
    assert probe("record", a, "--max-episodes", "2") == 0  # the default tries 100 episodes for a success
    assert probe("all", a, b, "--out", compare, "--checkpoints", "last") == 0
    for name in ("trajectory.png", "rnn_distance.png", "action_frequency.png", "heatmap.png", "arm_choice.png",
                 "map_decoding.png", "landscape_surface.png", "sharpness.png"):
        assert (compare / name).stat().st_size > 2000, name
    # one trajectory and one decoding set, replayed by both runs
    assert not (b / "probes" / "trajectory.npz").exists() and not (b / "probes" / "decoding_episodes.npz").exists()
    assert rows(a / "probes" / "rnn_distance.csv") != rows(b / "probes" / "rnn_distance.csv")

    assert probe("landscape", "--pair", a, b, "--out", compare, "--resolution", "3", *BATCH) == 0
    pa, pb = np.load(a / "probes" / "landscape_pair.npz"), np.load(b / "probes" / "landscape_pair.npz")
    assert json.loads(str(pa["meta"]))["shared_step"] == 2048
    assert list(pa["steps"]) == list(pb["steps"]) == [2048, 3072]
    assert np.array_equal(pa["loss"][0], pb["loss"][0])  # the shared checkpoint: same θ, directions and batch
    assert not np.array_equal(pa["loss"][1], pb["loss"][1])
    assert (compare / "landscape_pair_surface.png").is_file() and (compare / "landscape_pair_contour.png").is_file()


def _one_line_error(capsys: pytest.CaptureFixture[str], code: int, needle: str) -> None:
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tolman: error: ") and needle in lines[0], err


def test_bad_run_dirs_fail_in_one_line_and_bad_checkpoints_are_skipped(
        tiny_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _one_line_error(capsys, probe("rnn-distance", tmp_path), "has no manifest.json")

    empty = copy_run(tiny_run, tmp_path / "empty")
    shutil.rmtree(empty / "checkpoints")
    _one_line_error(capsys, probe("actions", empty), "has no checkpoints")

    corrupt = copy_run(tiny_run, tmp_path / "corrupt")
    for step in (2048, 3072):
        (corrupt / "checkpoints" / f"step_{step}.zip").unlink()
    path = corrupt / "checkpoints" / "step_1024.zip"
    path.write_bytes(path.read_bytes()[:5000])
    _one_line_error(capsys, probe("sharpness", corrupt), "is unreadable")

    foreign = copy_run(tiny_run, tmp_path / "foreign")
    for step in (2048, 3072):
        (foreign / "checkpoints" / f"step_{step}.zip").unlink()
    venv = DummyVecEnv([FakeMazeEnv])
    RecurrentPPO("MlpLstmPolicy", venv, n_steps=8, policy_kwargs={"lstm_hidden_size": 4}).save(
        foreign / "checkpoints" / "step_1024.zip")
    venv.close()
    _one_line_error(capsys, probe("rnn-distance", foreign), "trained on other spaces")

    # in a loop over checkpoints, a bad one is reported and skipped
    partly = copy_run(tiny_run, tmp_path / "partly")
    path = partly / "checkpoints" / "step_2048.zip"
    path.write_bytes(path.read_bytes()[:5000])
    assert probe("record", partly, "--max-episodes", "1") == 0
    capsys.readouterr()
    assert probe("rnn-distance", partly) == 0
    err = capsys.readouterr().err
    assert "tolman: warning: skipping checkpoint" in err and "step_2048.zip is unreadable" in err
    assert "Traceback" not in err
    assert [int(r["step"]) for r in rows(partly / "probes" / "rnn_distance.csv")] == [1024, 3072]
