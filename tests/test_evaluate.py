"""``tolman evaluate``: an agent tolman did not train, on the trainer's own protocol, into a RUN_DIR the leaderboard
reads. One implementation (the trainer's evaluator and ``tolman evaluate`` give the same rows on one checkpoint),
scripted policies with known outcomes, bad ``--policy`` values, and the leaderboard on an external run."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import gymnasium as gym
import pytest
from test_leaderboard import fake_run

import tolman  # noqa: F401  (registers the Tolman/* ids)
from tolman.agents.evaluate.cli import main as evaluate_main
from tolman.agents.leaderboard.tables import build_board, collect
from tolman.agents.train import TrainConfig, train
from tolman.agents.train.evaluation import EVAL_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
CROSS = "Tolman/CrossMaze-v0"
#: A cross maze whose episodes end at 60 steps, at a tiny frame: an evaluation costs at most 12 x 60 steps.
SHORT = {"max_episode_steps": 60, "obs_width": 16, "obs_height": 8}
FAKE = "Fake/EvalCorridor-v0"  # tolman.testing's corridor: 40-step episodes, goal at cell 5 (action 2 = right)
if FAKE not in gym.registry:
    gym.register(FAKE, entry_point="tolman.testing:FakeMazeEnv", kwargs={"episode_length": 40}, max_episode_steps=40)

#: Two rollouts of a tiny CNN-LSTM learner (2 envs x 32 steps each), evaluated greedily (sampled actions draw on
#: torch's global RNG, whose state inside a training run no later evaluation can reproduce).
TINY_RECIPE = """
"*":
  policy: CnnLstmPolicy
  n_steps: 32
  batch_size: 64
  n_epochs: 1
  policy_kwargs:
    features_extractor_class: tolman.agents.learners.networks:CompactCNN
    features_extractor_kwargs: {features_dim: 16, convs: [[8, 3, 2], [8, 3, 2]]}
    lstm_hidden_size: 16
    shared_lstm: true
    enable_critic_lstm: false
    net_arch: []
  env_kwargs: {obs_width: 24, obs_height: 16}
  eval: {episodes: 3, deterministic: true}
"""

POLICIES = '''
import numpy as np


class Always:
    """Always one action."""

    action = 0

    def reset(self, seed):
        self.seeds = getattr(self, "seeds", []) + [seed]

    def act(self, obs, info):
        return self.action


class Turn(Always):
    """Turns on the spot: never moves."""

    label = "turn"
    action = 1


class Right(Always):
    action = 2


class NoAct:
    def reset(self, seed):
        pass


class Words(Always):
    action = "left"


class Boom(Always):
    def act(self, obs, info):
        raise RuntimeError("boom\\nsecond line")


def build(observation_space, action_space):
    assert action_space.n == 3 and observation_space.shape
    return Right()
'''


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture()
def policies(tmp_path: Path) -> Path:
    path = tmp_path / "my_policies.py"
    path.write_text(POLICIES)
    return path


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = evaluate_main(list(args))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


# ------------------------------------------------------------------------------------------- one protocol
def test_the_trainer_and_tolman_evaluate_give_the_same_rows_for_one_checkpoint(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    recipe = tmp_path / "tiny.yaml"
    recipe.write_text(TINY_RECIPE)
    trained = tmp_path / "trained"
    result = train(TrainConfig(env_id=CROSS, schedule="sparse", seed=3, steps=128, out=trained, recipe=str(recipe),
                               n_envs=2, checkpoint_every=64, eval_every=64, vec_env="dummy", progress=False,
                               env_kwargs={"max_episode_steps": 60}))
    assert result.status == "complete"
    theirs = read_rows(trained / "eval.csv")
    out = tmp_path / "external"
    code, printed, err = run(capsys, "--env", CROSS, "--checkpoints", str(trained / "checkpoints" / "step_*.zip"),
                             "--out", str(out), "--seed", "3", "--episodes", "3", "--deterministic",
                             "--env-kwargs", json.dumps({"max_episode_steps": 60}), "--label", "tiny-ppo")
    assert code == 0, err
    mine = read_rows(out / "eval.csv")
    steps = sorted({int(r["step"]) for r in mine})
    assert steps == [64, 128] and {int(r["step"]) for r in theirs} >= set(steps)
    assert mine == [r for r in theirs if int(r["step"]) in steps]  # every column of every row
    assert list(mine[0]) == list(EVAL_COLUMNS)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["trainer"] == "external" and manifest["status"] == "complete"
    assert manifest["evaluation"] == json.loads((trained / "manifest.json").read_text())["evaluation"]
    # A new run's protocol: all 3 episodes side by side, one per goal (version 1 ran 3 lanes of 3 goals each).
    assert {k: manifest["evaluation"][k] for k in ("version", "lanes", "episodes")} == {
        "version": 2, "lanes": 3, "episodes": 3}
    assert manifest["env"]["kwargs"] == {"obs_width": 24, "obs_height": 16, "max_episode_steps": 60}  # frame read
    assert manifest["recipe"]["env_kwargs"] == {"obs_width": 24, "obs_height": 16}  # off the model's obs space
    assert (manifest["steps"], manifest["num_timesteps"], manifest["config"]["recipe"]) == (128, 128,
                                                                                           "external:tiny-ppo")
    assert "step 64" in printed and "step 128" in printed


def test_a_resumed_old_protocol_run_keeps_its_lanes_and_tolman_evaluate_follows_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A run whose manifest predates protocol version 2 (4 lanes, no ``version``: every run before it) evaluates
    its resumed session on 4 lanes, so its eval.csv stays one protocol; ``tolman evaluate`` of its checkpoints
    reads the version off the run's manifest and gives the trainer's rows."""
    from stop_at import StopAt

    recipe = tmp_path / "tiny.yaml"
    recipe.write_text(TINY_RECIPE)
    run_dir = tmp_path / "old"
    config = dict(env_id=CROSS, schedule="sparse", seed=3, steps=128, out=run_dir, recipe=str(recipe), n_envs=2,
                  checkpoint_every=64, eval_every=64, eval_episodes=12, vec_env="dummy", progress=False,
                  env_kwargs={"max_episode_steps": 60})
    first = train(TrainConfig(**config), callbacks=[StopAt(1)])
    assert (first.status, first.num_timesteps) == ("interrupted", 64)
    manifest = json.loads((run_dir / "manifest.json").read_text())
    new = manifest["evaluation"]
    assert (new["version"], new["lanes"], new["episodes"]) == (2, 12, 12)  # a new run's: 12 lanes of 1
    manifest["evaluation"] = {**{k: v for k, v in new.items() if k != "version"}, "lanes": 4}  # as written before
    (run_dir / "manifest.json").write_text(json.dumps(manifest))

    resumed = train(TrainConfig(**config, resume=True))
    assert resumed.status == "complete"
    kept = resumed.manifest["evaluation"]
    assert (kept["version"], kept["lanes"], kept["episodes"]) == (1, 4, 12)
    theirs = [r for r in read_rows(run_dir / "eval.csv") if r["step"] == "128"]
    assert [r["n_episodes"] for r in theirs if r["goal"] in ("0", "1", "2")] == ["4", "4", "4"]

    out = tmp_path / "external"
    code, _, err = run(capsys, "--env", CROSS, "--checkpoints", str(run_dir / "checkpoints" / "step_128.zip"),
                       "--out", str(out), "--seed", "3", "--episodes", "12", "--deterministic",
                       "--env-kwargs", json.dumps({"max_episode_steps": 60}))
    assert code == 0, err
    assert read_rows(out / "eval.csv") == theirs
    assert json.loads((out / "manifest.json").read_text())["evaluation"] == kept


def test_a_series_takes_its_steps_from_a_sidecar(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from tolman.agents.evaluate.runner import checkpoint_series

    (tmp_path / "a.zip").write_bytes(b"")
    (tmp_path / "step_20.zip").write_bytes(b"")
    (tmp_path / "steps.json").write_text(json.dumps({"a.zip": 10}))
    assert checkpoint_series(str(tmp_path / "*.zip")) == [(10, tmp_path / "a.zip"), (20, tmp_path / "step_20.zip")]
    (tmp_path / "b.zip").write_bytes(b"")
    with pytest.raises(ValueError, match="--checkpoints: .*b.zip has no step"):
        checkpoint_series(str(tmp_path / "*.zip"))
    with pytest.raises(ValueError, match="no files match"):
        checkpoint_series(str(tmp_path / "none_*.zip"))


def test_a_plain_ppo_model_zip_needs_no_code(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from stable_baselines3 import PPO

    PPO("MlpPolicy", gym.make(FAKE), n_steps=64, batch_size=64, seed=0, verbose=0).save(tmp_path / "ppo.zip")
    out = tmp_path / "ppo__s0"
    code, _, err = run(capsys, "--env", FAKE, "--policy", str(tmp_path / "ppo.zip"), "--out", str(out),
                       "--deterministic", "--steps", "5k", "--episodes", "4")
    assert code == 0, err
    (row,) = read_rows(out / "eval.csv")
    assert (row["step"], row["n_episodes"]) == ("5000", "4")
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"]["recipe"] == "external:PPO" and manifest["evaluation"]["deterministic"] is True
    assert manifest["policy"] == f"sb3: PPO model {tmp_path / 'ppo.zip'}" and manifest["steps"] == 5000


# --------------------------------------------------------------------------------------- scripted policies
def test_a_policy_that_never_moves_succeeds_nowhere_and_its_episodes_run_to_the_limit(
        tmp_path: Path, policies: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "turn__s0"
    code, printed, err = run(capsys, "--env", CROSS, "--policy", f"{policies}:Turn", "--out", str(out),
                             "--env-kwargs", json.dumps({"held_out_goal": 2, **SHORT}))
    assert code == 0, err
    rows = {r["goal"]: r for r in read_rows(out / "eval.csv")}
    assert set(rows) == {"0", "1", "2", "train", "held_out", "all"}
    for goal, row in rows.items():
        assert float(row["success_rate"]) == float(row["success_tight"]) == 0.0, goal
        assert float(row["episode_length"]) == 60.0 and row["step"] == "0"
        # The env's own limit (60) is below the protocol's 5,000: time-outs there are finished failures.
        assert row["n_unfinished"] == "0" and row["n_finished"] == row["n_episodes"]
    assert (rows["all"]["n_episodes"], rows["held_out"]["n_episodes"]) == ("12", "4")
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"]["recipe"] == "external:turn" and manifest["schedule"]["stages"] == []
    assert (manifest["steps"], manifest["num_timesteps"], manifest["seed"]) == (0, 0, 0)
    assert manifest["policy"] == f"{policies}:Turn: Turns on the spot: never moves."
    assert "held_out success 0.000" in printed
    # Re-running the same arguments replaces the run; other arguments are refused.
    assert run(capsys, "--env", CROSS, "--policy", f"{policies}:Turn", "--out", str(out),
               "--env-kwargs", json.dumps({"held_out_goal": 2, **SHORT}))[0] == 0
    code, _, err = run(capsys, "--env", CROSS, "--policy", "random", "--out", str(out),
                       "--env-kwargs", json.dumps({"held_out_goal": 2, **SHORT}))
    assert code == 2 and "another config (differs in policy, recipe)" in err


def test_a_policy_that_walks_to_the_goal_succeeds_everywhere_and_gets_its_episodes_seeded(
        tmp_path: Path, policies: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for spec, expected in ((f"{policies}:Right", 1.0), (f"{policies}:build", 1.0), (f"{policies}:Turn", 0.0)):
        out = tmp_path / spec.rsplit(":", 1)[1]
        code, _, err = run(capsys, "--env", FAKE, "--policy", spec, "--out", str(out), "--episodes", "8")
        assert code == 0, err
        assert "no held-out eval split" in err  # a fake id: evaluated on its training env, as the trainer warns
        (row,) = read_rows(out / "eval.csv")
        assert (row["goal"], row["split"], row["n_episodes"], row["n_unfinished"]) == ("all", "train", "8", "0")
        assert float(row["success_rate"]) == float(row["success_tight"]) == expected
    from tolman.agents.evaluate.policies import LaneActor
    from tolman.agents.train.evaluation import HeldOutEvaluator

    evaluator = HeldOutEvaluator.for_run(FAKE, {}, episodes=8, deterministic=False, run_seed=5,
                                         csv_path=tmp_path / "unused.csv")
    lanes = [type("Probe", (), {"reset": lambda self, seed: seeds.append(seed), "act": lambda self, o, i: 2})()
             for _ in range(evaluator.protocol.lanes)]
    seeds: list[int] = []
    try:
        evaluator.measure(0, LaneActor(lanes, evaluator.venv.action_space, evaluator.seed, "probe"))
    finally:
        evaluator.close()
    # 8 lanes of 1 episode each; a lane that has run its episodes starts no other.
    base = 5 + 1_000_003
    assert evaluator.protocol.lanes == 8 and sorted(seeds) == [base + k for k in range(8)]


def test_random_is_the_reference_row_and_a_module_callable_works(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    a, b = tmp_path / "random__s0", tmp_path / "module"
    assert run(capsys, "--env", CROSS, "--policy", "random", "--out", str(a),
               "--env-kwargs", json.dumps(SHORT))[0] == 0
    assert run(capsys, "--env", CROSS, "--policy", "tolman.agents.evaluate.policies:RandomPolicy", "--out", str(b),
               "--env-kwargs", json.dumps(SHORT))[0] == 0
    assert (a / "eval.csv").read_bytes() == (b / "eval.csv").read_bytes()  # the same seeded random walk
    manifest = json.loads((a / "manifest.json").read_text())
    assert manifest["config"]["recipe"] == "external:random" and manifest["trainer"] == "external"
    assert json.loads((b / "manifest.json").read_text())["config"]["recipe"] == "external:random"  # its label


# ----------------------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(("spec", "message"), [
    ("no_such_module_xyz:Policy", "cannot import module 'no_such_module_xyz'"),
    ("tolman.agents.evaluate.policies:NoSuchThing", "has no attribute 'NoSuchThing'"),
    ("tolman.agents.evaluate.policies:__doc__", "not a class or function"),
    ("{file}:NoAct", "NoAct has no act() method"),
    ("{file}:Words", "act() returned 'left' (str), not an action of Discrete(3)"),
    ("{file}:Boom", "act() raised RuntimeError: boom second line"),
    ("{file}:Missing", "has no attribute 'Missing'"),
    ("/no/such/model.zip", "no such model file"),
    ("{file}", "expected random, a model .zip, or module:callable"),
    ("{zip}", "is not a stable-baselines3 model zip"),
])
def test_a_bad_policy_is_one_line_exit_2_and_no_run_dir(tmp_path: Path, policies: Path, spec: str, message: str,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    spec = spec.format(file=policies, zip=tmp_path / "junk.zip")
    out = tmp_path / "runs" / "bad"
    code, printed, err = run(capsys, "--env", CROSS, "--policy", spec, "--out", str(out),
                             "--env-kwargs", json.dumps(SHORT))
    assert code == 2 and printed == ""
    assert err.count("\n") == 1 and err.startswith(f"tolman: error: --policy {spec}: "), err
    assert message in err
    assert not out.exists()


@pytest.mark.parametrize(("args", "message"), [
    (["--policy", "random", "--deterministic"], "--deterministic applies to model files"),
    (["--policy", "random", "--schedule", "s2d-c1"], "--schedule s2d-c1: a tolman schedule needs"),
    (["--policy", "random", "--schedule", "nonsense", "--steps", "1000"], "--schedule nonsense"),
    (["--policy", "random", "--label", "a b"], "--label"),
    (["--policy", "random", "--env-kwargs", "[1]"], "--env-kwargs must be a JSON object"),
    (["--checkpoints", "/no/such/step_*.zip"], "no files match"),
])
def test_bad_arguments_are_one_line_exit_2(tmp_path: Path, args: list[str], message: str,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bad"
    code, _, err = run(capsys, "--env", CROSS, "--out", str(out), *args)
    assert code == 2 and err.count("\n") == 1 and message in err, err
    assert not out.exists()


def test_a_non_empty_folder_that_is_not_an_evaluate_run_is_refused(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    code, _, err = run(capsys, "--env", CROSS, "--policy", "random", "--out", str(tmp_path),
                       "--env-kwargs", json.dumps(SHORT))
    assert code == 2 and "is not a tolman evaluate RUN_DIR" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


# ---------------------------------------------------------------------------------------------- leaderboard
def test_the_leaderboard_reads_an_external_run_beside_a_trained_one(tmp_path: Path, policies: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    fake_run(tmp_path / "trained", "dense", 0, [0.0, 0.5])
    for seed in (0, 1):
        code, _, err = run(capsys, "--env", CROSS, "--policy", f"{policies}:Turn", "--seed", str(seed),
                           "--out", str(tmp_path / "external" / f"turn__s{seed}"),
                           "--env-kwargs", json.dumps({"held_out_goal": 2, **SHORT}))
        assert code == 0, err
    runs, curves = collect([tmp_path / "trained", tmp_path / "external"])
    external = [r for r in runs if r["recipe"] == "external:turn"]
    assert len(external) == 2 and len(runs) == 3
    for row in external:
        assert (row["status"], row["schedule"], row["stages"], row["split"]) == ("complete", "external", "",
                                                                                 "eval/held_out")
        assert (row["steps"], row["num_timesteps"], row["final_step"], row["success_rate"]) == (0, 0, 0, 0.0)
        assert row["wall_s"] is None and row["env"] == CROSS
    # The frame and the episode limit are env kwargs of this run, so they show (the recipe's frame would not).
    assert json.loads(external[0]["kwargs"]) == {"held_out_goal": 2, **SHORT}
    board = build_board(runs, pool_versions=True, reps=200)
    cells = {(r["recipe"], r["schedule"]) for r in board.rows}
    assert cells == {("default", "dense"), ("external:turn", "external")}
    mine = next(r for r in board.rows if r["recipe"] == "external:turn" and r["metric"] == "success_rate")
    assert (mine["n_runs"], mine["iqm"]) == (2, 0.0)
    assert not any(r["method"] == "external" or r["baseline"] == "external" for r in board.poi)  # no S2D there
    assert {c["recipe"] for c in curves} == {"default", "external:turn"}


def test_the_readme_example_is_the_example_file() -> None:
    section = (ROOT / "README.md").read_text().split("## Evaluate your own agent", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```python\n(.*?)```", section, re.S)
    assert block, "README's Evaluate your own agent section lost its example"
    example = (ROOT / "examples" / "heuristic_policy.py").read_text()
    assert block.group(1).strip() in example
    assert "examples/heuristic_policy.py:BumpTurn" in section and len(section.strip().splitlines()) <= 25
