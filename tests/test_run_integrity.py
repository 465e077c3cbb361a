"""RUN_DIR integrity (issue 8): one writer per RUN_DIR, no overwrite without a manifest, exact switch records
across a SIGKILL and resume, a dead env worker fails the run cleanly, and bad input leaves no files.

Real ``tolman train`` processes where the property is about processes (locks, SIGKILL); the tiny fake env and
an MLP-LSTM recipe everywhere, so the pipeline, not learning, is under test.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import psutil
import pytest
from conftest import FAKE_LSTM_RECIPE
from stop_at import StopAt

import tolman  # noqa: F401  (registers the Tolman/* ids)
from tolman.agents.rundir.checkpoints import find_valid_checkpoint, list_checkpoints
from tolman.agents.rundir.lock import LOCK_NAME, RunDirLocked, lock_holder, run_dir_lock
from tolman.agents.train import TrainConfig, train
from tolman.agents.train.envs import cpu_count
from tolman.cli import main as cli_main

ROOT = Path(__file__).resolve().parents[1]
FAKE = "Fake/IntegrityMaze-v0"
if FAKE not in gym.registry:
    gym.register(FAKE, entry_point="tolman.testing:FakeMazeEnv")

RECIPE = FAKE_LSTM_RECIPE

#: ``python trainer.py ARGS`` = ``tolman train ARGS`` with the fake registered (also in spawned env workers,
#: which import this file as their main module). With GO set, it first touches GO.<pid>.ready and waits for GO,
#: so that two trainers reach the RUN_DIR within milliseconds of each other.
TRAINER = f"""
import os, sys, time
from pathlib import Path
import gymnasium as gym
if {FAKE!r} not in gym.registry:
    gym.register({FAKE!r}, entry_point="tolman.testing:FakeMazeEnv")
if __name__ == "__main__":
    from tolman.cli import main
    import tolman.agents.train.trainer  # imported before the start line, so that the racers meet at the lock
    go = os.environ.get("GO")
    if go:
        Path(f"{{go}}.{{os.getpid()}}.ready").touch()
        while not Path(go).exists():
            time.sleep(0.005)
    sys.exit(main(["train", *sys.argv[1:]]))
"""

#: ``python killer.py OUT RECIPE``: trains :data:`SWITCH_RUN` into OUT and SIGKILLs itself at the first rollout
#: start whose checkpoint (just written) has some but not all envs switched to the second stage.
KILLER = f"""
import json, os, signal, sys
from pathlib import Path
import gymnasium as gym
if {FAKE!r} not in gym.registry:
    gym.register({FAKE!r}, entry_point="tolman.testing:FakeMazeEnv")
from stable_baselines3.common.callbacks import BaseCallback
from tolman.agents.train import TrainConfig, train


class KillBetweenSwitches(BaseCallback):
    def _on_rollout_start(self):
        m = json.loads((Path(sys.argv[1]) / "manifest.json").read_text())
        just_saved = m["checkpoints"] and m["checkpoints"][-1] == f"step_{{self.model.num_timesteps}}.zip"
        if just_saved and 0 < len(m["stage_switches"]) < m["n_envs"]:
            os.kill(os.getpid(), signal.SIGKILL)

    def _on_step(self):
        return True


if __name__ == "__main__":
    config = {{**json.loads(sys.argv[3]), "out": sys.argv[1], "recipe": sys.argv[2]}}
    config["env_kwargs"]["episode_length"] = tuple(config["env_kwargs"]["episode_length"])
    train(TrainConfig(**config), callbacks=[KillBetweenSwitches()])
"""

#: Episodes of 30 to 150 steps: with seed 2 the envs cross T = 1000 at boundaries 160 steps apart, with
#: checkpoints (every rollout, 64 steps) in between.
SWITCH_RUN: dict[str, Any] = dict(env_id=FAKE, schedule="s2d@1000", steps=2048, seed=2, n_envs=2, vec_env="dummy",
                                  checkpoint_every=64, eval_every=0, env_kwargs={"episode_length": [30, 150]},
                                  progress=False)


@pytest.fixture()
def recipe(tmp_path: Path) -> str:
    path = tmp_path / "fake.yaml"
    path.write_text(RECIPE)
    return str(path)


@pytest.fixture()
def trainer(tmp_path: Path) -> Path:
    path = tmp_path / "trainer.py"
    path.write_text(TRAINER)
    return path


def cli_args(out: Path, recipe: str, steps: int, *extra: str, vec_env: str = "dummy") -> list[str]:
    return ["--env", FAKE, "--schedule", "s2d@600", "--steps", str(steps), "--out", str(out), "--recipe", recipe,
            "--n-envs", "2", "--checkpoint-every", "256", "--eval-every", "512", "--vec-env", vec_env,
            "--env-kwargs", '{"episode_length": 25}', "--no-progress", *extra]


def fake_config(out: Path, recipe: str, steps: int, **overrides: Any) -> TrainConfig:
    base: dict[str, Any] = dict(env_id=FAKE, schedule="s2d@600", steps=steps, out=out, recipe=recipe, n_envs=2,
                                vec_env="dummy", checkpoint_every=256, eval_every=512,
                                env_kwargs={"episode_length": 25}, progress=False)
    return TrainConfig(**{**base, **overrides})


def manifest(run_dir: Path) -> dict[str, Any]:
    return json.loads((run_dir / "manifest.json").read_text())


def snapshot(run_dir: Path) -> dict[str, bytes]:
    """Every file of a RUN_DIR but its lock file, by relative path."""
    return {str(p.relative_to(run_dir)): p.read_bytes() for p in sorted(run_dir.rglob("*"))
            if p.is_file() and p.name != LOCK_NAME}


def assert_intact(run_dir: Path, steps: int, sessions: int) -> None:
    """A complete run: final checkpoint valid at the manifest's step, one session per trainer that trained."""
    m = manifest(run_dir)
    assert m["status"] == "complete" and m["num_timesteps"] >= steps
    assert len(m["sessions"]) == sessions
    assert find_valid_checkpoint(run_dir, warn=False).step == m["num_timesteps"]
    assert m["checkpoints"][-1] == f"step_{m['num_timesteps']}.zip"
    assert all((run_dir / "checkpoints" / c).is_file() for c in m["checkpoints"])
    eval_steps = [int(line.split(",")[0]) for line in (run_dir / "eval.csv").read_text().splitlines()[1:]]
    assert eval_steps == sorted(eval_steps) and eval_steps[-1] == m["num_timesteps"]


def stderr_lines(err: str) -> list[str]:
    """stderr without the banner pybullet prints when it is imported."""
    return [line for line in err.strip().splitlines() if not line.startswith("pybullet build time")]


def race(trainer: Path, args: list[str], tmp_path: Path, n: int = 2) -> list[tuple[int, int, str]]:
    """Start ``n`` trainers, release them together once all are ready; ``(pid, exit code, stderr)`` each."""
    go = tmp_path / "go"
    env = {**os.environ, "GO": str(go)}
    procs = [subprocess.Popen([sys.executable, str(trainer), *args], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(n)]
    try:
        deadline = time.monotonic() + 120
        while len(list(tmp_path.glob("go.*.ready"))) < n:
            assert time.monotonic() < deadline and all(p.poll() is None for p in procs)
            time.sleep(0.02)
        go.touch()
        return [(p.pid, p.wait(timeout=120), p.communicate()[1]) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()


# ------------------------------------------------------------------------------------------ one writer


def test_lock_is_exclusive_names_the_holder_and_dies_with_it(tmp_path: Path) -> None:
    run_dir = tmp_path / "new" / "run"
    with run_dir_lock(run_dir) as held:
        assert held == run_dir and lock_holder(run_dir) == os.getpid()
        assert [p.name for p in run_dir.iterdir()] == [LOCK_NAME]  # created only as far as the lock needs
        with pytest.raises(RunDirLocked, match=f"is being trained by PID {os.getpid()}"):
            with run_dir_lock(run_dir):
                pass
    with run_dir_lock(run_dir):  # released on exit
        pass
    # A holder that dies without unlocking (SIGKILL) frees the RUN_DIR: the kernel drops the lock.
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from tolman.agents.rundir.lock import "
                               f"run_dir_lock\nwith run_dir_lock({str(run_dir)!r}):\n print('held', flush=True)\n"
                               " time.sleep(60)"], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(RunDirLocked, match=f"PID {holder.pid}"):
            with run_dir_lock(run_dir):
                pass
    finally:
        holder.kill()
        holder.wait()
    with run_dir_lock(run_dir):
        pass


def test_two_trainers_on_one_fresh_out(tmp_path: Path, trainer: Path, recipe: str) -> None:
    out = tmp_path / "run"
    results = race(trainer, cli_args(out, recipe, 768), tmp_path)
    codes = sorted(code for _, code, _ in results)
    assert codes == [0, 2], results
    (winner, _, _), = [r for r in results if r[1] == 0]
    (_, _, loser_err), = [r for r in results if r[1] == 2]
    assert stderr_lines(loser_err) == [f"tolman: error: {out} is being trained by PID {winner}; "
                                              "wait for it to finish or choose another --out"]
    assert_intact(out, 768, sessions=1)


def test_two_trainers_resuming_one_run(tmp_path: Path, trainer: Path, recipe: str) -> None:
    out = tmp_path / "run"
    args = cli_args(out, recipe, 1024)
    first = train(fake_config(out, recipe, 1024), callbacks=[StopAt(500)])
    assert first.status == "interrupted"
    results = race(trainer, [*args, "--resume"], tmp_path)
    assert sorted(code for _, code, _ in results) == [0, 2], results
    (winner, _, _), = [r for r in results if r[1] == 0]
    assert any(f"is being trained by PID {winner}" in err for _, code, err in results if code == 2)
    assert_intact(out, 1024, sessions=2)
    assert manifest(out)["sessions"][1]["start_step"] == first.num_timesteps


# ------------------------------------------------------------------------------------------ no overwrite


def test_checkpoints_without_manifest_are_never_trained_over(tmp_path: Path, recipe: str,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert train(fake_config(out, recipe, 1024), callbacks=[StopAt(600)]).status == "interrupted"
    (out / "manifest.json").unlink()
    before = snapshot(out)
    assert any(name.startswith("checkpoints/step_") for name in before) and "eval.csv" in before
    assert "progress.csv" in before
    for extra in (["--resume"], []):
        capsys.readouterr()
        assert cli_main(["train", *cli_args(out, recipe, 1024), *extra]) == 2
        err = stderr_lines(capsys.readouterr().err)
        assert len(err) == 1 and err[0].startswith("tolman: error:") and "no manifest.json" in err[0], err
        assert "Restore manifest.json and pass --resume" in err[0]
        assert snapshot(out) == before  # byte-identical: nothing renamed, rewritten or added


# ------------------------------------------------------------------------------------------ switch records


def test_switches_recorded_exactly_across_a_sigkill_and_resume(tmp_path: Path, recipe: str) -> None:
    config = {**SWITCH_RUN, "env_kwargs": {"episode_length": (30, 150)}, "recipe": recipe}
    reference = train(TrainConfig(**config, out=tmp_path / "whole")).manifest["stage_switches"]
    assert {(s["stage"], s["env"]) for s in reference} == {(1, 0), (1, 1)}
    first, last = sorted(s["step"] for s in reference)
    assert last // 64 > first // 64  # a checkpoint between the two switches: where the kill goes

    out = tmp_path / "killed"
    killer = tmp_path / "killer.py"
    killer.write_text(KILLER)
    done = subprocess.run([sys.executable, str(killer), str(out), recipe, json.dumps(SWITCH_RUN)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == -signal.SIGKILL, done.stderr
    killed = manifest(out)
    assert killed["status"] == "running" and 0 < len(killed["stage_switches"]) < 2  # died between the switches
    resumed_at = find_valid_checkpoint(out, warn=False).step
    assert resumed_at == killed["num_timesteps"] >= 1000

    result = train(TrainConfig(**config, out=out, resume=True))
    assert result.status == "complete" and result.manifest["sessions"][-1]["start_step"] == resumed_at
    switches = result.manifest["stage_switches"]
    assert sorted((s["stage"], s["env"]) for s in switches) == sorted((s["stage"], s["env"]) for s in reference)
    # The env that had not switched when the checkpoint was written began its first dense episode at the resume.
    late = [s for s in switches if s not in killed["stage_switches"]]
    assert [s["step"] for s in late] == [resumed_at] and late[0]["mode"] == "dense"
    one_episode = 150 * SWITCH_RUN["n_envs"]  # global steps of the longest episode
    for ref in reference:
        (mine,) = [s for s in switches if (s["stage"], s["env"]) == (ref["stage"], ref["env"])]
        assert abs(mine["step"] - ref["step"]) <= one_episode, (mine, ref)


# ------------------------------------------------------------------------------------------ worker failure


@pytest.mark.parametrize("vec_env", ["subproc", "shared"])
def test_a_dead_env_worker_fails_the_run_cleanly_and_resume_completes(tmp_path: Path, trainer: Path,
                                                                      recipe: str, vec_env: str) -> None:
    """SB3's one process per env (2 workers), and the shared-memory vector env (env 0 stepped by the trainer,
    env 1 by one worker)."""
    if vec_env == "shared" and cpu_count() < 2:
        pytest.skip("the shared vector env starts a worker process only with 2 or more CPUs")
    n_workers = {"subproc": 2, "shared": 1}[vec_env]
    out = tmp_path / "run"
    args = cli_args(out, recipe, 1024, vec_env=vec_env)
    proc = subprocess.Popen([sys.executable, str(trainer), *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not list_checkpoints(out):
            assert time.monotonic() < deadline and proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        family = psutil.Process(proc.pid).children(recursive=True)  # resource tracker, forkserver, workers
        workers = [p for p in family if p.ppid() != proc.pid]
        assert len(workers) == n_workers, [p.cmdline() for p in family]
        workers[-1].send_signal(signal.SIGKILL)
        code = proc.wait(timeout=30)  # today's failure: it never returns
        err = stderr_lines(proc.communicate()[1])
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == 1
    assert len([line for line in err if line.startswith("tolman:") and "warning" not in line]) == 1, "\n".join(err)
    assert err[-1].startswith("tolman: error: env worker") and f"PID {workers[-1].pid}" in err[-1], err
    assert "killed by SIGKILL" in err[-1] and "--resume" in err[-1]
    m = manifest(out)
    assert m["status"] == "failed" and m["resumable"]
    assert "env worker" in m["error"] and "killed by SIGKILL" in m["error"]
    # Nothing left running: no worker, forkserver or resource tracker outlives the trainer.
    deadline = time.monotonic() + 15
    while (alive := [p for p in family if _running(p)]) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not alive, [(p.pid, p.cmdline()) for p in alive]

    newest = find_valid_checkpoint(out, warn=False).step
    assert cli_main(["train", *args, "--resume"]) == 0
    assert_intact(out, 1024, sessions=2)
    assert manifest(out)["sessions"][1]["start_step"] == newest


def _running(process: psutil.Process) -> bool:
    try:
        return process.is_running() and process.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


# ------------------------------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    ("env", "kwargs", "needle"),
    [
        (FAKE, '{"bogus": 1}', "TypeError: FakeMazeEnv.__init__() got an unexpected keyword argument 'bogus'"),
        ("Tolman/CrossMaze-v0", '{"bogus": 1}', "unexpected keyword argument 'bogus'"),
        ("Tolman/RoomSeen-v0", '{"obs_width": 0}', "ValueError: obs_width must be a positive int, got 0"),
    ],
)
def test_bad_env_kwargs_are_one_line_exit_2_and_leave_no_files(env: str, kwargs: str, needle: str, tmp_path: Path,
                                                                 recipe: str,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "runs" / "run"
    code = cli_main(["train", "--env", env, "--steps", "1000", "--out", str(out), "--recipe", recipe,
                     "--n-envs", "2", "--env-kwargs", kwargs, "--no-progress"])
    err = stderr_lines(capsys.readouterr().err)
    assert code == 2
    assert len(err) == 1 and err[0].startswith("tolman: error:") and needle in err[0], err
    assert not (tmp_path / "runs").exists()  # no RUN_DIR, not even its parent


def test_out_that_is_a_file_is_one_line_exit_2(tmp_path: Path, recipe: str,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    a_file = tmp_path / "results.txt"
    a_file.write_text("keep me\n")
    for out, needle in ((a_file, "is an existing file, not a directory"), (a_file / "run", "cannot create RUN_DIR")):
        code = cli_main(["train", *cli_args(out, recipe, 1000)])
        err = stderr_lines(capsys.readouterr().err)
        assert code == 2
        assert len(err) == 1 and err[0].startswith("tolman: error:") and needle in err[0] and "--out" in err[0], err
        assert a_file.read_text() == "keep me\n" and sorted(tmp_path.iterdir()) == [tmp_path / "fake.yaml", a_file]


@pytest.mark.parametrize("flag", ["--steps", "--checkpoint-every", "--eval-every"])
def test_negative_step_counts_name_their_flag(flag: str, tmp_path: Path, recipe: str,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    steps = "-1" if flag == "--steps" else "1000"
    args = ["--env", FAKE, "--steps", steps, "--out", str(tmp_path / "x"), "--recipe", recipe]
    assert cli_main(["train", *args, *([flag, "-1"] if flag != "--steps" else [])]) == 2
    err = stderr_lines(capsys.readouterr().err)
    assert len(err) == 1 and err[0].startswith(f"tolman: error: {flag}: step count '-1' is negative"), err
    assert not (tmp_path / "x").exists()


def test_resume_with_other_env_kwargs_is_refused_and_changes_nothing(tmp_path: Path, recipe: str) -> None:
    # Another episode limit or obs size would splice two protocols into one timeline: same refusal as another seed.
    out = tmp_path / "run"
    first = train(fake_config(out, recipe, 1024), callbacks=[StopAt(512)])
    assert first.status == "interrupted"
    before = snapshot(out)
    with pytest.raises(ValueError, match=r"env kwargs episode_length=25, not episode_length=40"):
        train(fake_config(out, recipe, 1024, resume=True, env_kwargs={"episode_length": 40}))
    assert snapshot(out) == before
    assert train(fake_config(out, recipe, 1024, resume=True)).status == "complete"


def test_cli_resume_with_other_env_kwargs_is_one_line_exit_2(tmp_path: Path, recipe: str,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert train(fake_config(out, recipe, 1024), callbacks=[StopAt(512)]).status == "interrupted"
    args = cli_args(out, recipe, 1024, "--resume")
    args[args.index("--env-kwargs") + 1] = '{"episode_length": 40}'
    capsys.readouterr()
    assert cli_main(["train", *args]) == 2
    err = stderr_lines(capsys.readouterr().err)
    assert len(err) == 1 and err[0].startswith("tolman: error:")
    assert "episode_length=25, not episode_length=40" in err[0]


def test_env_kwargs_compare_as_the_manifest_stores_them() -> None:
    import numpy as np

    from tolman.agents.train.resume import identity_differences

    identity = {"env_id": FAKE, "schedule": "dense", "seed": 0, "steps": 100, "recipe": "default"}
    old = {"config": identity,
           "env": {"kwargs": {"shaping_gamma": 0.5, "max_episode_steps": 50, "episode_length": [5, 30]}}}
    same = {"shaping_gamma": np.float32(0.5), "max_episode_steps": np.int64(50), "episode_length": (5, 30)}
    # numpy numbers and tuples are written as plain JSON
    assert identity_differences(old, identity, env_kwargs=same) == []
    assert identity_differences(old, identity, env_kwargs={**same, "max_episode_steps": 40}) == [
        "env kwargs max_episode_steps=50, not max_episode_steps=40"]


def test_reward_wrapper_is_part_of_the_run_identity() -> None:
    """A run trained under --potential resumed with another (or none) would splice two reward functions; a manifest
    from before the keys existed reads as no wrapper."""
    from tolman.agents.train.resume import identity_differences

    base = {"env_id": "CartPole-v1", "schedule": "dense", "seed": 0, "steps": 100, "recipe": "default"}
    old = {"config": {**base, "potential": "pkg.mod:phi", "success": None}}
    assert identity_differences(old, {**base, "potential": "pkg.mod:phi", "success": None}) == []
    assert identity_differences(old, {**base, "potential": "pkg.mod:other", "success": None}) == [
        "potential='pkg.mod:phi', not 'pkg.mod:other'"]
    assert identity_differences({"config": base}, {**base, "potential": None, "success": None}) == []


def test_git_info_counts_only_code_changes_as_dirty(tmp_path: Path) -> None:
    """A README or results edit while a sweep starts trials changes nothing a trial computes, so it must not mark
    the run dirty (the leaderboard refuses to pool dirty runs with clean ones); a change under a code path must,
    and names the file."""
    from tolman.agents.rundir.git_state import git_info

    def git(*args: str) -> None:
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    (tmp_path / "agents").mkdir()
    (tmp_path / "agents" / "x.py").write_text("a = 1\n")
    (tmp_path / "README.md").write_text("hi\n")
    git("init", "-q")
    git("add", ".")
    git("-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "init")
    sub = tmp_path / "agents"  # git_info is called from inside the package, not the repository root
    clean = git_info(sub)
    assert clean["sha"] and len(clean["sha"]) == 40 and clean == {**clean, "dirty": False, "dirty_paths": []}
    (tmp_path / "README.md").write_text("edited\n")
    (tmp_path / "notes.txt").write_text("untracked\n")
    assert git_info(sub)["dirty"] is False
    (tmp_path / "agents" / "x.py").write_text("a = 2\n")
    assert git_info(sub) == {"sha": clean["sha"], "dirty": True, "dirty_paths": ["agents/x.py"]}
    assert git_info(tmp_path.parent / "no-such-dir") == {"sha": None, "dirty": None, "dirty_paths": None}


# ------------------------------------------------------------------------------------------ run identity (issue 21)

FAKE2 = "Fake/IntegrityMazeTwo-v0"
if FAKE2 not in gym.registry:
    gym.register(FAKE2, entry_point="tolman.testing:FakeMazeEnv")


def file_stats(run_dir: Path) -> dict[str, tuple[int, int]]:
    """Every file's ``(mtime_ns, size)`` but the lock file's, by relative path: names and mtimes, for "nothing
    changed" (with :func:`snapshot` for the bytes)."""
    return {str(p.relative_to(run_dir)): (p.stat().st_mtime_ns, p.stat().st_size) for p in sorted(run_dir.rglob("*"))
            if p.is_file() and p.name != LOCK_NAME}


#: Another run than ``fake_config(out, recipe, 768)``: every identity field differs, and what each message names.
OTHER_RUN: dict[str, Any] = dict(env_id=FAKE2, schedule="dense", seed=3, steps=1000,
                                 env_kwargs={"episode_length": 40})
OTHER_NAMED = (f"env_id={FAKE!r}, not {FAKE2!r}", "schedule='s2d@600', not 'dense'", "seed=0, not 3",
               "steps=768, not 1000", "env kwargs episode_length=25, not episode_length=40")


@pytest.fixture()
def three_run_dirs(tmp_path: Path, recipe: str) -> dict[str, Path]:
    """A complete run, an interrupted one and a manifest-only directory, all of ``fake_config(..., 768)``."""
    complete, incomplete, bare = tmp_path / "complete", tmp_path / "incomplete", tmp_path / "manifest-only"
    assert train(fake_config(complete, recipe, 768)).status == "complete"
    assert train(fake_config(incomplete, recipe, 768), callbacks=[StopAt(200)]).status == "interrupted"
    bare.mkdir()
    (bare / "manifest.json").write_bytes((complete / "manifest.json").read_bytes())
    return {"complete": complete, "incomplete": incomplete, "manifest-only": bare}


@pytest.mark.parametrize("kind", ["complete", "incomplete", "manifest-only"])
def test_another_config_is_refused_whatever_the_run_dir_holds(kind: str, three_run_dirs: dict[str, Path],
                                                               recipe: str) -> None:
    """The issue's case: a complete RoomSeen s2d-c1 RUN_DIR swallowed a CrossMaze dense --steps 1k request."""
    out = three_run_dirs[kind]
    names, data = file_stats(out), snapshot(out)
    for resume in (False, True):
        for change, needles in [(OTHER_RUN, OTHER_NAMED), (dict(seed=1), ("seed=0, not 1",)),
                                (dict(steps=769), ("steps=768, not 769",)),
                                (dict(schedule="dense"), ("schedule='s2d@600', not 'dense'",)),
                                (dict(env_kwargs={"episode_length": 26}),
                                 ("env kwargs episode_length=25, not episode_length=26",)),
                                (dict(n_envs=4), ("n_envs=2, not 4",))]:
            with pytest.raises(ValueError) as raised:
                train(fake_config(out, recipe, **{"steps": 768, "resume": resume, **change}))
            message = str(raised.value)
            assert message.startswith(f"{out} holds another run") and "nothing was changed" in message, message
            assert all(needle in message for needle in needles), (needles, message)
            assert "\n" not in message
    other_recipe = Path(recipe).with_name("other.yaml")
    other_recipe.write_text(RECIPE)
    with pytest.raises(ValueError, match=f"recipe={recipe!r}, not {str(other_recipe)!r}"):
        train(fake_config(out, str(other_recipe), 768, resume=True))
    assert file_stats(out) == names and snapshot(out) == data  # no file added, renamed, rewritten or touched


def test_cli_another_config_on_a_complete_run_is_one_line_exit_2(three_run_dirs: dict[str, Path], recipe: str,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = three_run_dirs["complete"]
    names, data = file_stats(out), snapshot(out)
    other = cli_args(out, recipe, 1000)
    other[other.index("--env") + 1] = FAKE2
    other[other.index("--schedule") + 1] = "dense"
    other[other.index("--env-kwargs") + 1] = '{"episode_length": 40}'
    for extra in ([], ["--resume"]):
        capsys.readouterr()
        assert cli_main(["train", *other, "--seed", "3", *extra]) == 2
        err = stderr_lines(capsys.readouterr().err)
        assert len(err) == 1 and err[0].startswith(f"tolman: error: {out} holds another run (status 'complete'): "), err
        assert all(needle in err[0] for needle in OTHER_NAMED), err
        assert "already complete" not in err[0]
    # The same run is still not re-run: exit 0, one line, nothing touched.
    for extra in ([], ["--resume"]):
        capsys.readouterr()
        assert cli_main(["train", *cli_args(out, recipe, 768), *extra]) == 0
        captured = capsys.readouterr()
        err = [line for line in stderr_lines(captured.err) if "no held-out eval split" not in line]
        assert err == [f"tolman: {out} is already complete at step 768; not re-running"], err
        assert captured.out.startswith(f"complete: {out} at step 768")
    assert file_stats(out) == names and snapshot(out) == data


def test_a_manifest_without_checkpoints_or_eval_is_refused_not_called_complete(three_run_dirs: dict[str, Path],
                                                                                 recipe: str) -> None:
    out = three_run_dirs["manifest-only"]
    names, data = file_stats(out), snapshot(out)
    for resume in (False, True):
        with pytest.raises(ValueError) as raised:
            train(fake_config(out, recipe, 768, resume=resume))  # the very run the manifest names
        message = str(raised.value)
        assert "holds a manifest.json (status 'complete', step 768) but no checkpoints and no eval.csv" in message
        assert "nothing was changed" in message and "already complete" not in message
    # The same for an interrupted run whose checkpoints and eval.csv are gone.
    incomplete = three_run_dirs["incomplete"]
    (out / "manifest.json").write_bytes((incomplete / "manifest.json").read_bytes())
    names, data = file_stats(out), snapshot(out)
    with pytest.raises(ValueError, match=r"status 'interrupted', step 256\) but no checkpoints and no eval.csv"):
        train(fake_config(out, recipe, 768, resume=True))
    assert file_stats(out) == names and snapshot(out) == data
    # A session that died before writing any checkpoint or evaluation lost nothing: --resume restarts it from 0.
    died = {**manifest(incomplete), "status": "failed", "checkpoints": [], "num_timesteps": 64}
    (out / "manifest.json").write_text(json.dumps(died))
    with pytest.raises(ValueError, match="pass --resume"):
        train(fake_config(out, recipe, 768))
    result = train(fake_config(out, recipe, 768, resume=True))
    assert result.status == "complete" and result.num_timesteps == 768
    assert [s["start_step"] for s in manifest(out)["sessions"]][-1] == 0


# ------------------------------------------------------------------------------------------ exact budgets (issue 21)


def test_stops_and_resumes_anywhere_end_where_an_uninterrupted_run_does(tmp_path: Path, recipe: str) -> None:
    """Budget 1000 in rollouts of 2 x 32 = 64 steps: 1024, uninterrupted or stopped and resumed five times.

    The stops fall on a rollout's first step (2), mid-rollout (130), its last step (320), just before an evaluation
    is due (510: the stop lands at 512 before that rollout start's evaluation, which the resume then runs) and in the
    last rollout (1000: the budget is reached, nothing is left for the resume). A stop mid-rollout used to
    checkpoint off the grid (at 130, say), and the resumed run ended 130 % 64 = 2 steps late.
    """
    base = dict(checkpoint_every=256, eval_every=512)
    whole = train(fake_config(tmp_path / "whole", recipe, 1000, **base))
    assert whole.status == "complete" and whole.num_timesteps == 1024
    reference = manifest(tmp_path / "whole")
    assert (reference["steps"], reference["config"]["steps"], reference["num_timesteps"]) == (1000, 1000, 1024)
    assert (reference["rollout"], reference["budget_timesteps"]) == (64, 1024)

    out = tmp_path / "stopped"
    stops = []
    for i, at in enumerate((2, 130, 320, 510, 1000)):
        result = train(fake_config(out, recipe, 1000, resume=i > 0, **base), callbacks=[StopAt(at)])
        assert result.status == "interrupted" and manifest(out)["status"] == "interrupted"
        stops.append(result.num_timesteps)
        assert list_checkpoints(out)[0][0] == result.num_timesteps  # the stop's checkpoint, on the grid
    assert stops == [64, 192, 320, 512, 1024]  # the first rollout boundary after each stop request
    final = train(fake_config(out, recipe, 1000, resume=True, **base))
    m = manifest(out)
    assert final.status == "complete" and final.num_timesteps == whole.num_timesteps == 1024
    assert (m["steps"], m["num_timesteps"], m["budget_timesteps"]) == (1000, 1024, 1024)
    assert [s["start_step"] for s in m["sessions"]] == [0, *stops]
    assert all(s["start_step"] % 64 == 0 and s["end_step"] % 64 == 0 for s in m["sessions"])
    assert all(int(c.removeprefix("step_").removesuffix(".zip")) % 64 == 0 for c in m["checkpoints"])
    assert_intact(out, 1000, sessions=6)

    def eval_steps(run_dir: Path) -> list[int]:
        return sorted({int(line.split(",")[0]) for line in (run_dir / "eval.csv").read_text().splitlines()[1:]})

    assert eval_steps(out) == eval_steps(tmp_path / "whole") == [0, 512, 1024]  # the same evaluation grid


def test_an_off_grid_checkpoint_from_before_the_fix_warns_at_the_end(tmp_path: Path, recipe: str,
                                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """A checkpoint written mid-rollout by an older tolman: the resumed run cannot land on the grid, and says so."""
    from sb3_contrib import RecurrentPPO

    from tolman.agents.rundir.checkpoints import save_checkpoint

    out = tmp_path / "run"
    config = dict(schedule="dense", eval_every=0)
    assert train(fake_config(out, recipe, 512, **config), callbacks=[StopAt(200)]).status == "interrupted"
    ckpt = find_valid_checkpoint(out, warn=False)
    model = RecurrentPPO.load(ckpt.path, device="cpu")
    model.num_timesteps = ckpt.step + 8  # as a stop at the next env step left it
    save_checkpoint(model, out, {**ckpt.state})
    capsys.readouterr()
    result = train(fake_config(out, recipe, 512, resume=True, **config))
    assert result.status == "complete" and result.num_timesteps == 512 + 8
    err = capsys.readouterr().err
    assert "ends at step 520, not at 512" in err and "off the rollout grid" in err


def test_a_sigterm_while_the_envs_and_model_are_built_ends_the_run_interrupted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, recipe: Path
) -> None:
    """The signal handlers cover the whole session: a SIGTERM before the first rollout checkpoints the untrained
    model and marks the run ``interrupted`` (before: the default handler killed the process and the manifest
    stayed ``running`` with no checkpoint), and ``--resume`` trains it to the uninterrupted run's end step."""
    from tolman.agents.train import trainer

    build = trainer._build_model

    def build_then_sigterm(*args: Any, **kwargs: Any) -> Any:
        model = build(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGTERM)
        return model

    monkeypatch.setattr(trainer, "_build_model", build_then_sigterm)
    out = tmp_path / "run"
    result = train(fake_config(out, str(recipe), 1000))
    assert result.status == "interrupted" and result.num_timesteps == 0
    stored = manifest(out)
    assert stored["status"] == "interrupted" and stored["interrupted_by"] == "SIGTERM"
    assert [step for step, _ in list_checkpoints(out)] == [0]
    monkeypatch.setattr(trainer, "_build_model", build)
    resumed = train(fake_config(out, str(recipe), 1000, resume=True))
    assert resumed.status == "complete" and resumed.num_timesteps == 1024


# ------------------------------------------------------------------------------------------ the evaluation protocol


def test_eval_episode_limit_caps_every_evaluation_and_is_recorded(tmp_path: Path, recipe: str) -> None:
    out = tmp_path / "run"
    assert train(fake_config(out, recipe, 1024, eval_episode_limit=10, eval_episodes=4)).status == "complete"
    rows = [r for r in read_eval(out)]
    assert rows and {r["episode_limit"] for r in rows} == {"10"} and {r["tight_limit"] for r in rows} == {"10"}
    # the fake's episodes last 25 steps and it has no time limit of its own: every evaluation episode ends at 10
    assert {r["episode_length"] for r in rows} == {"10.0"}
    assert manifest(out)["evaluation"]["episode_limit"] == 10


@pytest.mark.parametrize("change, flag", [({"eval_episode_limit": 20}, "--eval-episode-limit"),
                                          ({"eval_episodes": 6}, "--eval-episodes")])
def test_a_resumed_run_keeps_its_evaluation_protocol(tmp_path: Path, recipe: str, change: dict[str, int],
                                                     flag: str) -> None:
    out = tmp_path / "run"
    first = train(fake_config(out, recipe, 1024, eval_episode_limit=10, eval_episodes=4), callbacks=[StopAt(600)])
    assert first.status == "interrupted"
    before = snapshot(out)
    with pytest.raises(ValueError, match=rf"^{flag}: .* a resumed run keeps its evaluation protocol"):
        train(fake_config(out, recipe, 1024, resume=True, **{"eval_episode_limit": 10, "eval_episodes": 4, **change}))
    assert snapshot(out) == before  # refused before anything was written
    # Named by no flag, the resumed session evaluates as the run did.
    assert train(fake_config(out, recipe, 1024, resume=True)).status == "complete"
    rows = read_eval(out)
    assert {r["episode_limit"] for r in rows} == {"10"} and {r["n_episodes"] for r in rows} == {"4"}
    assert {int(r["step"]) for r in rows} == {0, 512, 1024}


def read_eval(run_dir: Path) -> list[dict[str, str]]:
    import csv

    with (run_dir / "eval.csv").open(newline="") as f:
        return list(csv.DictReader(f))
