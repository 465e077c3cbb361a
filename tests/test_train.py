"""The training pipeline: schedule switches under real learners, resume, checkpoints, run files, CLI errors."""

from __future__ import annotations

import inspect
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from conftest import FAKE_LSTM_RECIPE
from stable_baselines3.common.callbacks import BaseCallback

import tolman  # noqa: F401  (registers the Tolman/* ids)
from tolman.agents.rundir.checkpoints import find_valid_checkpoint, list_checkpoints
from tolman.agents.train import TrainConfig, train
from tolman.agents.train.envs import UnshapedMonitor
from tolman.agents.train.evaluation import EVAL_COLUMNS
from tolman.agents.train.transition_points import schedule_for_env
from tolman.cli import main as cli_main
from tolman.schedules import parse_schedule

ROOT = Path(__file__).resolve().parents[1]
FAKE = "Fake/TrainMaze-v0"
if FAKE not in gym.registry:
    gym.register(FAKE, entry_point="tolman.testing:FakeMazeEnv")

FAKE_RECIPE = FAKE_LSTM_RECIPE

#: A tiny CNN learner for real envs at toy frame sizes.
TINY_RECIPE = """
"*":
  policy: {policy}
  n_steps: 32
  batch_size: 64
  n_epochs: 1
  policy_kwargs:
    features_extractor_class: tolman.agents.learners.networks:CompactCNN
    features_extractor_kwargs: {{features_dim: 16, convs: [[8, 3, 2], [8, 3, 2]]}}
    lstm_hidden_size: 16
    shared_lstm: true
    enable_critic_lstm: false
    net_arch: []
  env_kwargs: {env_kwargs}
  eval: {{episodes: 3}}
"""
ROOM_TINY = {"obs_width": 16, "obs_height": 16}
MAZE_TINY = {"obs_width": 24, "obs_height": 16}


@pytest.fixture()
def fake_recipe(tmp_path: Path) -> str:
    path = tmp_path / "fake.yaml"
    path.write_text(FAKE_RECIPE)
    return str(path)


def tiny_recipe(tmp_path: Path, policy: str, env_kwargs: dict[str, Any]) -> str:
    path = tmp_path / f"tiny_{policy}.yaml"
    path.write_text(TINY_RECIPE.format(policy=policy, env_kwargs=json.dumps(env_kwargs)))
    return str(path)


class Recorder(BaseCallback):
    """Per step: ``num_timesteps``, every env's done flag and its info (reward_mode, sparse_reward, episode)."""

    def __init__(self) -> None:
        super().__init__()
        self.steps: list[tuple[int, list[bool], list[dict[str, Any]]]] = []

    def _on_step(self) -> bool:
        infos = [{k: i.get(k) for k in ("reward_mode", "sparse_reward", "episode")} for i in self.locals["infos"]]
        self.steps.append((self.model.num_timesteps, [bool(d) for d in self.locals["dones"]], infos))
        return True


class KillAt(BaseCallback):
    """Send this process ``sig`` once ``num_timesteps`` reaches ``step`` (a kill mid-run, in-process)."""

    def __init__(self, step: int, sig: int = signal.SIGTERM) -> None:
        super().__init__()
        self.step, self.sig, self.sent = step, sig, False

    def _on_step(self) -> bool:
        if not self.sent and self.model.num_timesteps >= self.step:
            self.sent = True
            os.kill(os.getpid(), self.sig)
        return True


def episodes_by_env(rec: Recorder, n_envs: int, start: int = 0) -> list[list[dict[str, Any]]]:
    """Each env's episodes: ``begin`` (num_timesteps at the boundary that started it), ``modes`` seen in it."""
    out: list[list[dict[str, Any]]] = [[{"begin": start, "modes": set()}] for _ in range(n_envs)]
    for now, dones, infos in rec.steps:
        for i in range(n_envs):
            out[i][-1]["modes"].add(infos[i]["reward_mode"])
            if dones[i]:
                out[i][-1]["end"] = now
                out[i].append({"begin": now, "modes": set()})
    return out


def assert_switches_exact(rec: Recorder, schedule_spec: str, total: int, n_envs: int,
                          switches: list[dict[str, Any]], start: int = 0) -> None:
    """Every episode runs wholly in the mode of the stage in force at the boundary that began it, and the
    recorded switch of each env is its first boundary at or after each T_k."""
    schedule = parse_schedule(schedule_spec, total_steps=total)
    per_env = episodes_by_env(rec, n_envs, start)
    for env, episodes in enumerate(per_env):
        for ep in episodes:
            if ep["modes"]:
                assert ep["modes"] == {schedule.mode_at(ep["begin"])}, (env, ep)
        for k, t_k in enumerate(schedule.switch_steps, start=1):
            boundaries = [ep["begin"] for ep in episodes if ep["begin"] >= t_k and ep["modes"]]
            recorded = [s for s in switches if s["env"] == env and s["stage"] == k]
            if t_k <= start:  # crossed before a resume: the record comes from the earlier session, kept as is
                assert all(s["step"] <= start for s in recorded)
                continue
            if boundaries and schedule.stage_at(boundaries[0]) == k:
                assert [s["step"] for s in recorded] == [boundaries[0]], (env, k, recorded, boundaries[:3])
                assert recorded[0]["mode"] == schedule.stages[k]


def manifest(run_dir: Path) -> dict[str, Any]:
    return json.loads((run_dir / "manifest.json").read_text())


# ------------------------------------------------------------------------------------------ schedules


@pytest.mark.parametrize("spec", ["s2d@600", "d2s@600", "sparse>dense@300>sparse@900"])
def test_switch_exact_fake_env_n_envs_3(tmp_path: Path, fake_recipe: str, spec: str) -> None:
    rec = Recorder()
    out = tmp_path / "run"
    cfg = TrainConfig(env_id=FAKE, schedule=spec, steps=1536, out=out, recipe=fake_recipe, n_envs=3,
                      vec_env="dummy", eval_every=0, env_kwargs={"episode_length": (5, 40)}, progress=False)
    result = train(cfg, callbacks=[rec])
    assert result.status == "complete"
    m = manifest(out)
    assert_switches_exact(rec, spec, 1536, 3, m["stage_switches"])
    # Stage order: each env enters the stages in schedule order, with the modes the schedule names.
    schedule = parse_schedule(spec, total_steps=1536)
    for env in range(3):
        entered = [s["stage"] for s in m["stage_switches"] if s["env"] == env]
        assert entered == sorted(entered) and entered == list(range(1, schedule.num_stages))
        modes = [ep["modes"] for ep in episodes_by_env(rec, 3)[env] if ep["modes"]]
        first_modes = [next(iter(m_)) for m_ in modes]
        collapsed = [mode for i, mode in enumerate(first_modes) if i == 0 or first_modes[i - 1] != mode]
        assert collapsed == list(schedule.stages)


def test_switch_exact_real_subproc_vec_env(tmp_path: Path) -> None:
    """RoomSeen's 50-step (often shorter) episodes in spawned workers: envs end episodes at different steps."""
    rec = Recorder()
    out = tmp_path / "room"
    recipe = tiny_recipe(tmp_path, "MultiInputLstmPolicy", ROOM_TINY)
    cfg = TrainConfig(env_id="Tolman/RoomSeen-v0", schedule="s2d@250", steps=640, out=out, recipe=recipe,
                      n_envs=2, vec_env="subproc", eval_every=0, eval_episodes=2, progress=False)
    train(cfg, callbacks=[rec])
    m = manifest(out)
    assert m["vec_env"] == "subproc" and m["status"] == "complete"
    assert {s["env"] for s in m["stage_switches"]} == {0, 1}
    assert all(s["step"] >= 250 for s in m["stage_switches"])
    assert_switches_exact(rec, "s2d@250", 640, 2, m["stage_switches"])
    assert m["env"]["kwargs"]["shaping_gamma"] == pytest.approx(0.99)  # the learner's gamma reaches the env


def test_manifest_resolves_c_points(tmp_path: Path, fake_recipe: str) -> None:
    out = tmp_path / "c"
    train(TrainConfig(env_id="Tolman/RoomSeen-v0", schedule="d2s-c2", steps=640, out=out,
                      recipe=tiny_recipe(tmp_path, "MultiInputLstmPolicy", ROOM_TINY), n_envs=2, vec_env="dummy",
                      eval_every=0, eval_episodes=2, progress=False))
    m = manifest(out)
    expected = schedule_for_env("d2s-c2", "Tolman/RoomSeen-v0", 640)
    assert m["schedule"]["switch_steps"] == list(expected.switch_steps) == [64]
    assert m["schedule"]["stages"] == ["dense", "sparse"]
    for key in ("versions", "git", "hardware", "seed", "steps", "recipe", "env", "steps_per_s"):
        assert m[key] is not None, key
    assert m["versions"]["sb3-contrib"] and m["hardware"]["cpu_count"] >= 1


def test_entropy_schedule_and_progress_bar(tmp_path: Path, fake_recipe: str,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    class Ent(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.seen: list[tuple[int, float]] = []

        def _on_rollout_end(self) -> None:
            self.seen.append((self.model.num_timesteps, float(self.model.ent_coef)))

        def _on_step(self) -> bool:
            return True

    ent = Ent()
    train(TrainConfig(env_id=FAKE, schedule="s2d@500", steps=1024, out=tmp_path / "e", recipe=fake_recipe, n_envs=2,
                      vec_env="dummy", eval_every=0, ent_before=0.1, ent_after=0.01, progress=True),
          callbacks=[ent])
    assert all(c == (0.1 if step < 500 else 0.01) for step, c in ent.seen)
    assert {c for _, c in ent.seen} == {0.1, 0.01}
    bar = capsys.readouterr().err
    assert "1.02k/1.02k" in bar and "stage 1:dense" in bar and "success" in bar


# ------------------------------------------------------------------------------------------ PBRS / Monitor


def test_monitor_logs_unshaped_return_in_dense_mode() -> None:
    from tolman.testing import FakeMazeEnv

    env = UnshapedMonitor(FakeMazeEnv(reward="dense", episode_length=12))
    env.reset(seed=0)
    rewards, sparse = [], []
    for t in range(12):
        _, r, term, trunc, info = env.step(2 if t % 3 else 1)
        rewards.append(r)
        sparse.append(info["sparse_reward"])
    assert term or trunc
    assert info["episode"]["r"] == pytest.approx(sum(sparse))
    assert info["episode"]["shaped_r"] == pytest.approx(sum(rewards))
    assert sum(rewards) != pytest.approx(sum(sparse))  # shaping was really paid, so the check means something


def test_monitor_unshaped_on_real_dense_room() -> None:
    env = UnshapedMonitor(gym.make("Tolman/RoomSeen-v0", reward="dense", **ROOM_TINY))
    rng = np.random.default_rng(0)
    for seed in range(4):
        env.reset(seed=seed)
        total_sparse = total = 0.0
        done = False
        while not done:
            _, r, term, trunc, info = env.step(int(rng.choice([0, 0, 1, 2])))
            total_sparse += info["sparse_reward"]
            total += r
            done = term or trunc
        assert info["reward_mode"] == "dense"
        assert info["episode"]["r"] == pytest.approx(total_sparse)
        assert info["episode"]["shaped_r"] == pytest.approx(total)
    env.close()


def test_dense_run_logs_unshaped_returns(tmp_path: Path, fake_recipe: str) -> None:
    rec = Recorder()
    train(TrainConfig(env_id=FAKE, schedule="dense", steps=512, out=tmp_path / "d", recipe=fake_recipe, n_envs=2,
                      vec_env="dummy", eval_every=0, progress=False), callbacks=[rec])
    sums = [0.0, 0.0]
    checked = 0
    for _, dones, infos in rec.steps:
        for i in range(2):
            sums[i] += infos[i]["sparse_reward"]
            if dones[i]:
                assert infos[i]["episode"]["r"] == pytest.approx(sums[i])
                assert infos[i]["episode"]["shaped_r"] != pytest.approx(sums[i])
                sums[i] = 0.0
                checked += 1
    assert checked > 10


# ------------------------------------------------------------------------------------------ resume


def test_sigterm_resume_keeps_schedule_position(tmp_path: Path, fake_recipe: str) -> None:
    out = tmp_path / "r"
    spec = "s2d@900"
    base = dict(env_id=FAKE, schedule=spec, steps=2048, out=out, recipe=fake_recipe, n_envs=2, vec_env="dummy",
                checkpoint_every=256, eval_every=1024, env_kwargs={"episode_length": (5, 30)}, progress=False)
    first = train(TrainConfig(**base), callbacks=[KillAt(1100)])
    assert first.status == "interrupted"
    m = manifest(out)
    assert m["status"] == "interrupted" and m["resumable"] and m["interrupted_by"] == "SIGTERM"
    stopped = m["num_timesteps"]
    assert 1100 <= stopped < 2048
    assert list_checkpoints(out)[0][0] == stopped  # the stop wrote a checkpoint at the stop step

    with pytest.raises(ValueError, match="--resume"):
        train(TrainConfig(**base))
    rec = Recorder()
    second = train(TrainConfig(**base, resume=True), callbacks=[rec])
    # A stop mid-rollout drops that partial rollout, so the resumed run ends at the first update boundary >= 2048.
    assert second.status == "complete" and 2048 <= second.num_timesteps < 2048 + 2 * 32
    m = manifest(out)
    assert [s["start_step"] for s in m["sessions"]] == [0, stopped]
    # Each session keeps its own provenance (a resume may run other code); the top level is the latest session's.
    assert all(s["git"].keys() >= {"sha", "dirty"} and s["versions"]["tolman"] for s in m["sessions"])
    assert m["git"] == m["sessions"][-1]["git"] and m["versions"] == m["sessions"][-1]["versions"]
    assert all(s["started_at"] <= s["updated_at"] for s in m["sessions"])
    assert m["sessions"][0]["updated_at"] <= m["sessions"][1]["started_at"]
    assert m["sessions"][-1]["updated_at"] == m["updated_at"]
    assert rec.steps[0][0] == stopped + 2  # the step count continues, it does not restart
    # The resumed episodes run in the stage in force at the checkpoint (dense: stopped > T).
    assert_switches_exact(rec, spec, 2048, 2, m["stage_switches"], start=stopped)
    assert {ep["modes"].pop() for env in episodes_by_env(rec, 2, stopped) for ep in env if ep["modes"]} == {"dense"}
    # Each env switched exactly once over the whole run, before the stop, and the record survived the resume.
    assert sorted(s["env"] for s in m["stage_switches"]) == [0, 1]
    assert all(900 <= s["step"] <= stopped for s in m["stage_switches"])
    rows = (out / "eval.csv").read_text().splitlines()
    assert rows[0] == ",".join(EVAL_COLUMNS)
    assert [int(r.split(",")[0]) for r in rows[1:]] == sorted(int(r.split(",")[0]) for r in rows[1:])
    # The resume continued on the eval grid: no evaluation at the stop step, just 0, 1024 and the final one.
    assert sorted({int(r.split(",")[0]) for r in rows[1:]}) == [0, 1024, second.num_timesteps]

    # A complete run is not re-run.
    again = train(TrainConfig(**base, resume=True))
    assert again.status == "complete" and len(manifest(out)["sessions"]) == 2


def test_a_stop_at_the_final_step_resumes_to_complete(tmp_path: Path, fake_recipe: str) -> None:
    # A SIGTERM on the budget's last step leaves nothing to train on resume: learn() then starts no callbacks,
    # and the resumed session must still close the run as complete (it raised AttributeError once, in a sweep).
    out = tmp_path / "r"
    base = dict(env_id=FAKE, schedule="dense", steps=512, out=out, recipe=fake_recipe, n_envs=2, vec_env="dummy",
                checkpoint_every=256, eval_every=1024, env_kwargs={"episode_length": (5, 30)}, progress=False)
    first = train(TrainConfig(**base), callbacks=[KillAt(512)])
    assert first.status == "interrupted" and manifest(out)["num_timesteps"] == 512
    second = train(TrainConfig(**base, resume=True))
    m = manifest(out)
    assert second.status == "complete" and m["status"] == "complete" and m["num_timesteps"] == 512
    assert [s["start_step"] for s in m["sessions"]] == [0, 512]


def test_resume_before_switch_continues_in_first_stage(tmp_path: Path, fake_recipe: str) -> None:
    out = tmp_path / "early"
    base = dict(env_id=FAKE, schedule="d2s@1500", steps=2048, out=out, recipe=fake_recipe, n_envs=2, vec_env="dummy",
                checkpoint_every=256, eval_every=0, progress=False)
    train(TrainConfig(**base), callbacks=[KillAt(500, signal.SIGINT)])
    stopped = manifest(out)["num_timesteps"]
    assert stopped < 1500 and manifest(out)["stage_switches"] == []
    rec = Recorder()
    train(TrainConfig(**base, resume=True), callbacks=[rec])
    m = manifest(out)
    assert_switches_exact(rec, "d2s@1500", 2048, 2, m["stage_switches"], start=stopped)
    assert episodes_by_env(rec, 2, stopped)[0][0]["modes"] == {"dense"}
    assert sorted(s["env"] for s in m["stage_switches"]) == [0, 1]


def test_corrupt_newest_checkpoint_is_skipped(tmp_path: Path, fake_recipe: str,
                                              capfd: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c"
    base = dict(env_id=FAKE, schedule="s2d@700", steps=1536, out=out, recipe=fake_recipe, n_envs=2, vec_env="dummy",
                checkpoint_every=256, eval_every=0, progress=False)
    train(TrainConfig(**base), callbacks=[KillAt(1000)])
    (newest_step, newest), (older_step, _) = list_checkpoints(out)[:2]
    data = newest.read_bytes()
    newest.write_bytes(data[: len(data) // 2])  # truncated, as by a full disk
    capfd.readouterr()
    ckpt = find_valid_checkpoint(out)
    err = capfd.readouterr().err.strip().splitlines()
    assert ckpt is not None and ckpt.step == older_step
    assert len(err) == 1 and "skipping corrupt checkpoint" in err[0] and newest.name in err[0]

    train(TrainConfig(**base, resume=True))
    m = manifest(out)
    assert m["status"] == "complete" and m["sessions"][-1]["start_step"] == older_step < newest_step
    assert newest.with_name(newest.name + ".corrupt").is_file()  # set aside, never picked up again
    assert 1536 <= m["num_timesteps"] < 1536 + 2 * 32


def test_rnd_schedule_trains_and_resumes(tmp_path: Path, fake_recipe: str) -> None:
    import zipfile

    out = tmp_path / "rnd"
    base = dict(env_id=FAKE, schedule="rnd", steps=1024, out=out, recipe=fake_recipe, n_envs=2, vec_env="dummy",
                checkpoint_every=256, eval_every=0, progress=False)
    rec = Recorder()
    train(TrainConfig(**base), callbacks=[KillAt(600)])
    newest = list_checkpoints(out)[0][1]
    assert "tolman_rnd.pt" in zipfile.ZipFile(newest).namelist()
    assert find_valid_checkpoint(out).rnd_state is not None
    train(TrainConfig(**base, resume=True), callbacks=[rec])
    m = manifest(out)
    assert m["status"] == "complete" and m["schedule"]["intrinsic"] == "rnd"
    progress = (out / "progress.csv").read_text()
    assert "rnd/predictor_loss" in progress.splitlines()[0]
    modes = {i["reward_mode"] for _, _, infos in rec.steps for i in infos}
    assert modes == {"sparse"}  # the env only ever sees the task reward; the bonus is learner-side


def test_rnd_with_a_zero_coefficient_is_the_sparse_run(tmp_path: Path) -> None:
    """The RND module has no side effect but its bonus: it draws its target from its own seed, restores torch's
    RNG and trains its predictor apart, so at coef 0 a run is the Only Sparse run bit for bit. (Its collapse on
    RoomSeen at coef >= 0.5 is then the bonus's doing, not the wiring's.)"""
    recipe = tmp_path / "rnd0.yaml"
    recipe.write_text(FAKE_LSTM_RECIPE + "  rnd: {coef: 0.0}\n")
    runs = {}
    for schedule in ("sparse", "rnd"):
        out = tmp_path / schedule
        train(TrainConfig(env_id=FAKE, schedule=schedule, steps=512, out=out, recipe=str(recipe), n_envs=2,
                          vec_env="dummy", checkpoint_every=512, eval_every=256, progress=False))
        runs[schedule] = out
    assert (runs["sparse"] / "eval.csv").read_bytes() == (runs["rnd"] / "eval.csv").read_bytes()

    def learned(out: Path) -> dict[str, list[str]]:
        import csv

        with (out / "progress.csv").open() as handle:
            rows = list(csv.DictReader(handle))
        return {k: [r[k] for r in rows] for k in rows[0] if k.startswith(("train/", "rollout/"))}

    assert learned(runs["sparse"]) == learned(runs["rnd"])  # same losses, episodes and returns at every update


# ------------------------------------------------------------------------------------------ CLI


def test_tiny_cli_train_writes_run_files(tmp_path: Path) -> None:
    out = tmp_path / "maze"
    recipe = tiny_recipe(tmp_path, "CnnLstmPolicy", MAZE_TINY)
    code = cli_main(["train", "--env", "Tolman/CrossMaze-v0", "--schedule", "s2d-c2", "--seed", "1", "--steps", "2048",
                     "--out", str(out), "--recipe", recipe, "--n-envs", "2", "--checkpoint-every", "640",
                     "--eval-every", "1024", "--no-progress",
                     # An untrained agent's evaluation under the paper's 20,000-step limit is most of the cost.
                     "--env-kwargs", json.dumps({"max_episode_steps": 500})])
    assert code == 0
    m = manifest(out)
    assert m["status"] == "complete" and m["num_timesteps"] == 2048 and m["seed"] == 1
    assert m["env"]["max_episode_steps"] == 500
    assert m["env"]["id"] == "Tolman/CrossMaze-v0" and m["env"]["kwargs"]["obs_width"] == 24
    assert m["eval_env"]["kwargs"]["split"] == "eval"
    assert m["schedule"]["switch_steps"] == [410]  # 2M of 10M, scaled to 2048 steps
    ckpts = sorted(p.name for p in (out / "checkpoints").glob("step_*.zip"))
    assert len(ckpts) >= 2 and "step_2048.zip" in ckpts
    lines = (out / "eval.csv").read_text().splitlines()
    assert lines[0] == ",".join(EVAL_COLUMNS)
    final = [line.split(",") for line in lines[1:] if line.startswith("2048,")]
    assert {row[2] for row in final} == {"0", "1", "2", "train", "held_out", "all"}
    assert {row[1] for row in final} == {"eval"}
    assert (out / "progress.csv").is_file()


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "tolman.cli", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--env", "Tolman/Nope-v0", "--steps", "1000"], "unknown env"),
        (["--env", "Tolman/CrossMaze-v0", "--schedule", "foo", "--steps", "1000"], "unknown schedule"),
        (["--env", "Tolman/CrossMaze-v0", "--steps=-5"], "negative"),
        (["--env", "Tolman/CrossMaze-v0", "--steps", "1000", "--recipe", "/no/such.yaml"], "recipe"),
        (["--env", "Tolman/CrossMaze-v0", "--steps", "1000", "--schedule", "s2d@-5"], "negative"),
        (["--env", "Tolman/CrossMaze-v0", "--steps", "0"], "--steps"),
    ],
)
def test_bad_train_input_is_one_line_exit_2(argv: list[str], needle: str, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    code = cli_main(["train", *argv, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("tolman: error:") and needle in err[0]
    assert not (tmp_path / "x").exists()  # rejected before anything was started or written


def test_bad_recipe_keys_rejected(tmp_path: Path) -> None:
    from tolman.agents.train.recipes import load_recipe

    bad = tmp_path / "bad.yaml"
    bad.write_text('"*": {policy: MlpLstmPolicy, n_stepz: 5}\n')
    with pytest.raises(ValueError, match="n_stepz"):
        load_recipe(str(bad), FAKE)
    bad.write_text('"*": {policy: MlpLstmPolicy, policy_kwargs: {features_extractor_class: "nope:Nope"}}\n')
    with pytest.raises(ValueError, match="cannot import"):
        load_recipe(str(bad), FAKE)


@pytest.mark.parametrize("n_envs", [1, 3])
def test_rollout_batch_is_the_whole_rollout_at_any_n_envs(tmp_path: Path, n_envs: int) -> None:
    from sb3_contrib import RecurrentPPO

    path = tmp_path / "rollout.yaml"
    path.write_text(FAKE_RECIPE.replace("batch_size: 64", "batch_size: rollout"))
    out = tmp_path / f"r{n_envs}"
    result = train(TrainConfig(env_id=FAKE, schedule="sparse", steps=64 * n_envs, out=out, recipe=str(path),
                               n_envs=n_envs, vec_env="dummy", eval_every=0, eval_episodes=1, progress=False))
    model = RecurrentPPO.load(out / "checkpoints" / f"step_{result.num_timesteps}.zip", device="cpu")
    assert model.batch_size == 32 * n_envs == model.n_steps * model.n_envs
    assert manifest(out)["recipe"]["hyperparams"]["batch_size"] == "rollout"  # as written, beside n_envs


def test_rollout_batch_without_n_steps_uses_the_learners_default(tmp_path: Path) -> None:
    from sb3_contrib import RecurrentPPO

    from tolman.agents.train.recipes import load_recipe

    path = tmp_path / "r.yaml"
    path.write_text('"*": {policy: MlpLstmPolicy, batch_size: rollout}\n')
    recipe = load_recipe(str(path), FAKE)
    default = inspect.signature(RecurrentPPO.__init__).parameters["n_steps"].default
    assert recipe.n_steps == default and recipe.learner_kwargs(4)["batch_size"] == 4 * default


@pytest.mark.parametrize("batch", ["all", 1, 0, -4, 2.5, True])
def test_bad_batch_size_rejected(tmp_path: Path, batch: object) -> None:
    from tolman.agents.train.recipes import load_recipe

    bad = tmp_path / "bad.yaml"
    bad.write_text(f'"*": {{policy: MlpLstmPolicy, batch_size: {json.dumps(batch)}}}\n')
    with pytest.raises(ValueError, match="batch_size"):
        load_recipe(str(bad), FAKE)


def test_cli_sigterm_mid_run_then_resume(tmp_path: Path) -> None:
    """A real ``tolman train`` process killed with SIGTERM checkpoints, exits 143, and ``--resume`` finishes it."""
    out = tmp_path / "kill"
    recipe = tiny_recipe(tmp_path, "MultiInputLstmPolicy", ROOM_TINY)
    args = ["train", "--env", "Tolman/RoomSeen-v0", "--schedule", "s2d@700", "--steps", "1600", "--out", str(out),
            "--recipe", recipe, "--n-envs", "2", "--checkpoint-every", "256", "--eval-every", "0",
            "--eval-episodes", "2", "--no-progress"]
    proc = subprocess.Popen([sys.executable, "-m", "tolman.cli", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not list_checkpoints(out):
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    m = manifest(out)
    assert m["status"] == "interrupted" and m["resumable"]
    stopped = m["num_timesteps"]
    assert 0 < stopped < 1600 and list_checkpoints(out)[0][0] == stopped
    done = _cli(*args, "--resume")
    assert done.returncode == 0, done.stderr
    m = manifest(out)
    assert m["status"] == "complete" and m["num_timesteps"] >= 1600
    assert m["sessions"][-1]["start_step"] == stopped
    assert m["schedule"]["switch_steps"] == [700]
    assert sorted(s["env"] for s in m["stage_switches"]) == [0, 1]
    assert all(s["step"] >= 700 for s in m["stage_switches"])


def test_bench_train_cli(tmp_path: Path) -> None:
    csv_path = tmp_path / "bench.csv"
    done = _cli("bench", "train", "--env", "Tolman/RoomSeen-v0", "--steps", "64", "--recipes", "default",
                "--n-envs", "2", "--csv", str(csv_path))
    assert done.returncode == 0, done.stderr
    lines = csv_path.read_text().splitlines()
    assert lines[0].startswith("env_id,recipe,kind") and len(lines) == 3
    assert {line.split(",")[2] for line in lines[1:]} == {"end_to_end", "ceiling"}
    assert "of ceiling" in done.stdout


def test_vecnormalize_stats_checkpointed_and_restored(tmp_path: Path) -> None:
    import zipfile

    recipe = tmp_path / "norm.yaml"
    recipe.write_text(FAKE_RECIPE + "  normalize: {norm_reward: true}\n")
    out = tmp_path / "n"
    base = dict(env_id=FAKE, schedule="dense", steps=1024, out=out, recipe=str(recipe), n_envs=2, vec_env="dummy",
                checkpoint_every=256, eval_every=0, progress=False)
    train(TrainConfig(**base), callbacks=[KillAt(600)])
    newest = list_checkpoints(out)[0][1]
    assert "tolman_vecnormalize.pkl" in zipfile.ZipFile(newest).namelist()
    saved = find_valid_checkpoint(out).vecnormalize
    assert saved.ret_rms.count > 500

    class Count(BaseCallback):
        def _on_training_start(self) -> None:
            self.start_count = self.model.get_vec_normalize_env().ret_rms.count

        def _on_step(self) -> bool:
            return True

    count = Count()
    train(TrainConfig(**base, resume=True), callbacks=[count])
    assert count.start_count == pytest.approx(saved.ret_rms.count)  # statistics continue, not restart


def test_sequence_minibatch_recipe_trains_resumes_and_records_threads(tmp_path: Path) -> None:
    """A recipe with ``minibatch`` trains SequencePPO (and resumes as one); the manifest records the threads."""
    recipe = tmp_path / "seq.yaml"
    chunks = "  minibatch: {sequences: chunks, length: 8, count: 2}\n  threads: {rollout: 1, update: 1}\n"
    recipe.write_text(FAKE_RECIPE.replace("  batch_size: 64\n", chunks))
    out = tmp_path / "r"
    base = dict(env_id=FAKE, schedule="sparse", steps=256, out=out, recipe=str(recipe), n_envs=2, vec_env="dummy",
                checkpoint_every=64, eval_every=0, progress=False)
    first = train(TrainConfig(**base), callbacks=[KillAt(130)])
    assert first.status == "interrupted"
    second = train(TrainConfig(**base, resume=True))
    assert second.status == "complete"
    m = manifest(out)
    assert m["recipe"]["minibatch"] == {"sequences": "chunks", "length": 8, "count": 2}
    assert m["threads"]["rollout_threads"] == 1 and m["threads"]["update_threads"] == 1
    from tolman.agents.learners.sequence_ppo import SequencePPO

    newest = list_checkpoints(out)[-1][1]
    assert SequencePPO.load(newest).minibatch["count"] == 2
    with pytest.raises(ValueError, match="minibatch.count"):
        recipe.write_text(FAKE_RECIPE.replace("  batch_size: 64\n", "  minibatch: {sequences: envs, count: 5}\n"))
        train(TrainConfig(**{**base, "out": tmp_path / "bad"}))
    assert not (tmp_path / "bad").exists()


def test_training_diagnostics_count_goal_arrivals_and_shaped_steps() -> None:
    """Known arrivals on a scripted rollout: successes only at episode ends, per env; shaping non-zero in 3 of 8
    env steps; the counts continue from a checkpoint's state on resume."""
    from types import SimpleNamespace

    from stable_baselines3.common.logger import Logger

    from tolman.agents.train.callbacks import TrainingDiagnostics

    def step(cb: TrainingDiagnostics, infos: list[dict[str, Any]], dones: list[bool]) -> None:
        cb.locals = {"infos": infos, "dones": np.array(dones)}
        cb._on_step()

    logger = Logger(folder=None, output_formats=[])
    cb = TrainingDiagnostics(2)
    cb.model = SimpleNamespace(logger=logger)
    won, lost, mid = {"is_success": True, "shaping": 0.0}, {"is_success": False, "shaping": 0.0}, {"shaping": 0.02}
    step(cb, [mid, mid], [False, False])
    step(cb, [won, lost], [True, True])               # env 0 arrives, env 1 times out
    step(cb, [{"is_success": True, "shaping": 0.0}, mid], [False, False])  # success flag without an episode end
    step(cb, [won, {"shaping": 0.0}], [True, False])  # env 0 arrives again
    cb._on_rollout_end()
    assert logger.name_to_value["diagnostics/goal_arrivals"] == 2
    assert (logger.name_to_value["diagnostics/goal_arrivals_env0"],
            logger.name_to_value["diagnostics/goal_arrivals_env1"]) == (2, 0)
    assert logger.name_to_value["diagnostics/shaping_nonzero"] == pytest.approx(3 / 8)
    resumed = TrainingDiagnostics(2, cb.state()["goal_arrivals"])
    resumed.model = SimpleNamespace(logger=logger)
    step(resumed, [lost, won], [True, True])
    resumed._on_rollout_end()
    assert logger.name_to_value["diagnostics/goal_arrivals"] == 3 and resumed.state() == {"goal_arrivals": [2, 1]}


def test_training_diagnostics_log_the_envs_episode_metrics() -> None:
    """The mean of an episode_metrics key over the episodes that ended (its value at their last step only)."""
    from types import SimpleNamespace

    from stable_baselines3.common.logger import Logger

    from tolman.agents.train.callbacks import TrainingDiagnostics
    from tolman.mazes.latent_maze import LatentMazeEnv

    assert LatentMazeEnv.episode_metrics == ("blind_alley_entries",)
    logger = Logger(folder=None, output_formats=[])
    cb = TrainingDiagnostics(2, episode_metrics=("blind_alley_entries",))
    cb.model = SimpleNamespace(logger=logger)
    for infos, dones in (([{"blind_alley_entries": 9}, {"blind_alley_entries": 1}], [False, True]),
                         ([{"blind_alley_entries": 4}, {"blind_alley_entries": 0}], [True, False])):
        cb.locals = {"infos": infos, "dones": np.array(dones)}
        cb._on_step()
    # the 9 and the 0 are mid-episode values; the episodes that ended had 1 and 4
    assert logger.name_to_value["diagnostics/blind_alley_entries"] == pytest.approx(2.5)
    logger.dump()
    cb.locals = {"infos": [{}, {"is_success": True}], "dones": np.array([True, True])}  # no metric in info
    cb._on_step()
    assert "diagnostics/blind_alley_entries" not in logger.name_to_value
