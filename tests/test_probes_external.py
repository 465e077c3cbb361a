"""``tolman probe`` on RUN_DIRs of ``tolman evaluate`` (agents tolman did not train): the behaviour probes roll the
policy out through ``reset(seed)``/``act(obs, info)`` and write their usual files at the run's step; the
hidden-state probes refuse such a run in one line (exit 2) and write nothing; an SB3 model is probed as a trained
checkpoint is."""

from __future__ import annotations

import csv
import hashlib
import json
from pathlib import Path

import pytest

from tolman.agents.evaluate.cli import main as evaluate_main
from tolman.cli import main

CROSS = "Tolman/CrossMaze-v0"
#: 60-step episodes at a tiny frame: a probe episode costs at most 60 steps.
ENV_KWARGS = {"max_episode_steps": 60, "obs_width": 24, "obs_height": 16}

POLICY = '''
import numpy as np


class Wander:
    """Forward, with a seeded random turn one step in four; reads the info it is given."""

    label = "wander"

    def __init__(self, observation_space, action_space):
        self.n = action_space.n

    def reset(self, seed):
        self.rng = np.random.default_rng(seed)

    def act(self, obs, info):
        assert obs.shape == (16, 24, 3) and "agent_pos" in info
        return int(self.rng.integers(1, 3)) if self.rng.random() < 0.25 else 0
'''


def probe(*args: object) -> int:
    return main(["probe", *(str(a) for a in args), "--no-progress"])


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def tree(run: Path) -> dict[str, str]:
    """Every file under ``run`` with its sha256."""
    return {str(p.relative_to(run)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(run.rglob("*")) if p.is_file()}


def evaluate(out: Path, policy: str, capsys: pytest.CaptureFixture[str]) -> Path:
    code = evaluate_main(["--env", CROSS, "--policy", policy, "--out", str(out), "--episodes", "3",
                          "--env-kwargs", json.dumps(ENV_KWARGS)])
    err = capsys.readouterr().err
    assert code == 0, err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["trainer"] == "external" and manifest["status"] == "complete"
    return out


@pytest.fixture(scope="module")
def external_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("external")
    (root / "wander.py").write_text(POLICY)
    code = evaluate_main(["--env", CROSS, "--policy", f"{root / 'wander.py'}:Wander", "--out", str(root / "run"),
                          "--episodes", "3", "--env-kwargs", json.dumps(ENV_KWARGS)])
    assert code == 0
    return root / "run"


def test_load_run_opens_an_external_run(external_run: Path) -> None:
    from tolman.probes import load_run
    from tolman.probes.loader import ExternalAgent

    run = load_run(external_run)
    assert run.is_external and run.steps == [0] and run.select("last") == [0]
    agent = run.load(0)
    assert isinstance(agent, ExternalAgent) and agent.step == 0 and agent.source.label == "wander"


def test_actions_and_heatmap_roll_the_policy_out(external_run: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    import shutil

    run = Path(shutil.copytree(external_run, tmp_path / "run"))
    assert probe("actions", run, "--episodes", "2") == 0, capsys.readouterr().err
    table = rows(run / "probes" / "action_frequency.csv")
    assert list(table[0]) == ["step", "action", "name", "frequency", "n_episodes"]
    assert [(r["step"], r["name"], r["n_episodes"]) for r in table] == [("0", "forward", "2"), ("0", "left", "2"),
                                                                       ("0", "right", "2")]
    assert abs(sum(float(r["frequency"]) for r in table) - 1) < 1e-5 and float(table[0]["frequency"]) > 0.5
    assert (run / "probes" / "action_frequency.png").is_file()
    first = (run / "probes" / "action_frequency.csv").read_bytes()
    assert probe("actions", run, "--episodes", "2") == 0
    assert (run / "probes" / "action_frequency.csv").read_bytes() == first  # seeded: the same episodes again

    assert probe("heatmap", run, "--episodes", "3") == 0, capsys.readouterr().err
    arms = rows(run / "probes" / "arm_choice.csv")
    assert list(arms[0]) == ["step", "goal", "arm", "share", "n_episodes"] and {r["step"] for r in arms} == {"0"}
    assert (run / "probes" / "heatmap" / "step_0.png").is_file()
    assert (run / "probes" / "heatmap" / "occupancy.npz").is_file()
    assert (run / "probes" / "arm_choice.png").is_file()


@pytest.mark.parametrize("name", ["rnn-distance", "map-decoding", "sharpness", "landscape"])
def test_hidden_state_probes_refuse_an_external_policy_and_write_nothing(
        external_run: Path, name: str, capsys: pytest.CaptureFixture[str]) -> None:
    before = tree(external_run)
    capsys.readouterr()
    assert probe(name, external_run) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"tolman: error: probe {name}: {external_run} is an external run (policy ")
    assert "Wander) without a recurrent SB3 checkpoint; this probe needs" in err[0]
    assert tree(external_run) == before and not (external_run / "probes").exists()


def test_probe_all_skips_the_hidden_state_probes(external_run: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    import shutil

    run = Path(shutil.copytree(external_run, tmp_path / "run"))
    capsys.readouterr()
    assert main(["probe", "all", str(run), "--no-progress"]) == 0
    out = capsys.readouterr().out
    for name in ("rnn-distance", "map-decoding", "landscape", "sharpness"):
        assert f"== tolman probe {name}: skipped (probe {name}: " in out
    assert sorted(p.name for p in (run / "probes").iterdir()) == ["action_frequency.csv", "action_frequency.png",
                                                                   "arm_choice.csv", "arm_choice.png", "heatmap"]


def test_a_random_policy_run_and_a_missing_policy_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = evaluate(tmp_path / "random", "random", capsys)
    assert probe("actions", run, "--episodes", "1") == 0, capsys.readouterr().err
    assert {r["step"] for r in rows(run / "probes" / "action_frequency.csv")} == {"0"}

    (tmp_path / "gone.py").write_text(POLICY)
    gone = evaluate(tmp_path / "gone", f"{tmp_path / 'gone.py'}:Wander", capsys)
    (tmp_path / "gone.py").unlink()
    assert probe("actions", gone, "--episodes", "1") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot load the policy it evaluated" in err[0] and "no such file" in err[0], err
    assert not (gone / "probes").exists()


POLICY_KWARGS = {"features_extractor_class": "CompactCNN", "features_extractor_kwargs":
                 {"features_dim": 16, "convs": [[8, 3, 2], [8, 3, 2]]}, "net_arch": []}


def _model_zip(path: Path, recurrent: bool) -> Path:
    """An untrained CNN(-LSTM) model on the tiny cross maze, saved as ``path``."""
    import gymnasium as gym
    from sb3_contrib import RecurrentPPO
    from stable_baselines3 import PPO

    from tolman.agents.learners.networks import CompactCNN

    kwargs = {**POLICY_KWARGS, "features_extractor_class": CompactCNN}
    env = gym.make(CROSS, **ENV_KWARGS)
    try:
        if recurrent:
            model = RecurrentPPO("CnnLstmPolicy", env, n_steps=16, batch_size=16, seed=0, device="cpu",
                                 policy_kwargs={**kwargs, "lstm_hidden_size": 8})
        else:
            model = PPO("CnnPolicy", env, n_steps=16, batch_size=16, seed=0, device="cpu", policy_kwargs=kwargs)
        model.save(path)
    finally:
        env.close()
    return path


def test_sb3_models_are_probed_as_checkpoints(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plain = evaluate(tmp_path / "ppo", str(_model_zip(tmp_path / "ppo.zip", recurrent=False)), capsys)
    assert probe("actions", plain, "--episodes", "1") == 0, capsys.readouterr().err
    assert {r["step"] for r in rows(plain / "probes" / "action_frequency.csv")} == {"0"}
    before = tree(plain)
    assert probe("sharpness", plain) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"(policy {tmp_path / 'ppo.zip'}) without a recurrent SB3 checkpoint" in err[0], err
    assert tree(plain) == before

    lstm = evaluate(tmp_path / "lstm", str(_model_zip(tmp_path / "lstm.zip", recurrent=True)), capsys)
    assert probe("record", lstm, "--max-episodes", "1") == 0, capsys.readouterr().err
    assert probe("rnn-distance", lstm) == 0, capsys.readouterr().err
    assert [r["step"] for r in rows(lstm / "probes" / "rnn_distance.csv")] == ["0"]
