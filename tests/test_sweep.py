"""``tolman sweep``: grid expansion and names, presets, skip-complete / resume-failed, a SIGKILL mid-sweep and a
restart, busy trials, CPU claims, a Ray sweep on a real local Ray instance, and CLI errors.

Trials train a fake corridor env (``tolman.testing.FakeMazeEnv``, registered by a user module the trial
processes import through the ``module:Id`` form) with a tiny MLP-LSTM recipe: the sweep machinery, not learning,
is under test.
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

import pytest
from conftest import FAKE_LSTM_RECIPE

from tolman.agents.rundir.lock import run_dir_lock
from tolman.agents.sweep.claims import affinity, claim_cpus, claim_trial, holder
from tolman.agents.sweep.executors import LocalExecutor, make_executor
from tolman.agents.sweep.grid import (
    Group,
    Trial,
    expand,
    load_preset,
    override,
    parse_env_list,
    parse_schedules,
    parse_seeds,
    trial_name,
    validate,
)
from tolman.agents.sweep.runner import plan, run_sweep
from tolman.agents.sweep.worker import result_path
from tolman.cli import main as cli_main
from tolman.schedules import BUILTIN_SCHEDULES

ROOT = Path(__file__).resolve().parents[1]
FAKE_ID = "sweepfake:Fake/SweepMaze-v0"
FAKE_MODULE = '''
import tolman
from tolman import EvalSplit
from tolman.registry import get_spec

if get_spec("Fake/SweepMaze-v0") is None:
    tolman.register("Fake/SweepMaze-v0", "tolman.testing:FakeMazeEnv", max_episode_steps=1000,
                    eval_split=EvalSplit(split="eval"), family="fake")
'''
FAKE_RECIPE = FAKE_LSTM_RECIPE.replace("  gamma: 0.9\n", "  gamma: 0.9\n  n_envs: 2\n")


@pytest.fixture(scope="module")
def fake_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with the fake env's module and recipe, on sys.path here and on PYTHONPATH for trial processes."""
    folder = tmp_path_factory.mktemp("sweepfake")
    (folder / "sweepfake.py").write_text(FAKE_MODULE)
    (folder / "fake.yaml").write_text(FAKE_RECIPE)
    sys.path.insert(0, str(folder))
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(folder), old]))
    yield folder
    sys.path.remove(str(folder))
    if old is None:
        os.environ.pop("PYTHONPATH", None)
    else:
        os.environ["PYTHONPATH"] = old


@pytest.fixture(autouse=True)
def private_cpu_locks(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Other sweeps on a shared machine claim the same cores; the tests' trials must not queue behind them.
    monkeypatch.setenv("TOLMAN_CPU_LOCKS", str(tmp_path / "cpu-locks"))


def fake_trials(fake_dir: Path, schedules: str, seeds: str, steps: int) -> list[Trial]:
    group = Group(((FAKE_ID, {}),), parse_schedules(schedules), parse_seeds(seeds), steps, str(fake_dir / "fake.yaml"))
    trials = expand([group])
    validate(trials)
    return trials


def manifest(run_dir: Path) -> dict[str, Any]:
    return json.loads((run_dir / "manifest.json").read_text())


def progress_steps(run_dir: Path) -> list[int]:
    import csv

    with (run_dir / "progress.csv").open() as f:
        return [int(float(r["time/total_timesteps"])) for r in csv.DictReader(f)]


def assert_clean_timeline(run_dir: Path) -> None:
    """One run's files tell one story: progress rows strictly increasing, each (step, goal) evaluated once."""
    steps = progress_steps(run_dir)
    assert steps == sorted(set(steps)), f"{run_dir.name}: progress.csv steps repeat or go back: {steps}"
    import csv

    with (run_dir / "eval.csv").open() as f:
        keys = [(r["step"], r["goal"]) for r in csv.DictReader(f)]
    assert len(keys) == len(set(keys)), f"{run_dir.name}: eval.csv has repeated evaluations"


# ------------------------------------------------------------------------------------------------ the grid


def test_seeds_schedules_and_env_lists_parse() -> None:
    assert parse_seeds("0-2,5") == (0, 1, 2, 5)
    assert parse_seeds([3, 1, 3]) == (3, 1)
    assert parse_seeds(4) == (4,)
    assert parse_schedules("all") == BUILTIN_SCHEDULES
    assert parse_schedules("sparse, dense,sparse") == ("sparse", "dense")
    assert parse_env_list("Tolman/RoomSeen-v0,Tolman/CrossMaze-v0[held_out_goal=1;obs_width=32]") == [
        ("Tolman/RoomSeen-v0", {}), ("Tolman/CrossMaze-v0", {"held_out_goal": 1, "obs_width": 32})]
    for bad in ("2-1", "a", "-1", ""):
        with pytest.raises(ValueError, match="--seeds"):
            parse_seeds(bad)
    with pytest.raises(ValueError, match="--envs"):
        parse_env_list("Tolman/CrossMaze-v0[held_out_goal]")


def test_trial_names_and_seed_major_order() -> None:
    assert trial_name("Tolman/CrossMaze-v0", {"held_out_goal": 2}, "s2d-c1", 3) == \
        "Tolman-CrossMaze-v0__held_out_goal=2__s2d-c1__s3"
    assert trial_name("mymaze:User/My-v0", {}, "sparse>dense@100>sparse@200", 0) == \
        "User-My-v0__default__sparse_dense@100_sparse@200__s0"
    groups = [Group((("Tolman/RoomSeen-v0", {}),), ("sparse", "dense"), (0, 1), 100),
              Group((("Tolman/CrossMaze-v0", {"held_out_goal": 2}),), ("dense",), (0, 1, 2), 200)]
    names = [t.name for t in expand(groups)]
    assert names == [
        "Tolman-RoomSeen-v0__default__sparse__s0", "Tolman-RoomSeen-v0__default__dense__s0",
        "Tolman-CrossMaze-v0__held_out_goal=2__dense__s0",
        "Tolman-RoomSeen-v0__default__sparse__s1", "Tolman-RoomSeen-v0__default__dense__s1",
        "Tolman-CrossMaze-v0__held_out_goal=2__dense__s1",
        "Tolman-CrossMaze-v0__held_out_goal=2__dense__s2",
    ]
    # The same trial twice is one trial; two different trials under one name are an error.
    assert len(expand([groups[0], groups[0]])) == 4
    with pytest.raises(ValueError, match="both named"):
        expand([groups[0], Group((("Tolman/RoomSeen-v0", {}),), ("sparse",), (0,), 999)])


def test_builtin_presets_expand_to_the_documented_grids() -> None:
    smoke = expand(load_preset("smoke").groups)
    validate(smoke)
    assert len(smoke) == 12 and {t.steps for t in smoke} == {2048}
    assert {t.env_id for t in smoke} == {"Tolman/RoomSeen-v0", "Tolman/CrossMaze-v0"}
    laptop = expand(load_preset("laptop").groups)
    validate(laptop)
    rooms = [t for t in laptop if t.env_id == "Tolman/RoomSeen-v0"]
    cross = [t for t in laptop if t.env_id == "Tolman/CrossMaze-v0"]
    assert {t.schedule for t in rooms} == set(BUILTIN_SCHEDULES) and {t.seed for t in rooms} == set(range(5))
    assert {t.schedule for t in cross} == {"sparse", "dense", "s2d-c1", "s2d-c2", "s2d-c3", "d2s-c2"}
    assert {t.seed for t in cross} == set(range(5)) and all(t.env_kwargs == {"held_out_goal": 2} for t in cross)
    four = [t for t in laptop if t.env_id == "Tolman/FourObjects-Level1-v0"]
    assert {t.schedule for t in four} == {"dense", "s2d-c1", "s2d-c2", "s2d-c3"} and {t.seed for t in four} == {0, 1, 2}
    assert len(laptop) == len(rooms) + len(cross) + len(four) == 45 + 30 + 12
    assert {t.steps for t in rooms} == {150_000} and {t.steps for t in cross} == {250_000}  # measured budgets
    assert {t.steps for t in four} == {300_000}
    paper = load_preset("paper")
    trials = expand(paper.groups)
    validate(trials)
    assert {(t.env_id, t.env_kwargs.get("held_out_goal"), t.steps) for t in trials} == {
        ("Tolman/CrossMaze-v0", 0, 10_000_000), ("Tolman/CrossMaze-v0", 1, 10_000_000),
        ("Tolman/CrossMaze-v0", 2, 10_000_000), ("Tolman/Playroom-v0", None, 10_000_000),
        ("Tolman/RoomSeen-v0", None, 1_000_000), *((f"Tolman/FourObjects-Level{k}-v0", None, 5_000_000)
                                                   for k in (1, 2, 3))}
    assert {t.recipe for t in trials} == {"paper"} and paper.cpus_per_trial == 8
    four = [t for t in trials if t.env_id.startswith("Tolman/FourObjects")]
    assert {t.schedule for t in four} == {"dense", "s2d-c1", "s2d-c2", "s2d-c3"}  # the appendix's rows
    assert len(trials) == 5 * len(BUILTIN_SCHEDULES) * 6 + 3 * 4 * 6


def test_the_decisive_preset_is_the_registered_design() -> None:
    from tolman.agents.sweep.analysis import Analysis

    decisive = load_preset("decisive")
    trials = expand(decisive.groups)
    validate(trials)
    cells = {(t.env_id, t.env_kwargs.get("held_out_goal")) for t in trials}
    assert cells == {("Tolman/CrossMaze-v0", 0), ("Tolman/CrossMaze-v0", 1), ("Tolman/CrossMaze-v0", 2),
                     ("Tolman/Playroom-v0", None)}  # the paper's four maze rows
    for cell in cells:  # every schedule at seeds 0-2 in every cell
        mine = [t for t in trials if (t.env_id, t.env_kwargs.get("held_out_goal")) == cell]
        assert {(t.schedule, t.seed) for t in mine} >= {(s, k) for s in BUILTIN_SCHEDULES for k in range(3)}
    primary = [t for t in trials if t.env_kwargs.get("held_out_goal") == 0 and t.seed >= 3]
    assert {(t.schedule, t.seed) for t in primary} == {(s, k) for s in ("sparse", "dense", "s2d-c2")
                                                      for k in range(3, 8)}
    assert len(trials) == 4 * 3 * len(BUILTIN_SCHEDULES) + 15 and {t.steps for t in trials} == {250_000}
    assert all(t.probes == ("final-eval",) for t in trials)
    assert all(t.train_options == {"eval_every": 10_000, "eval_episode_limit": 500} for t in trials)
    assert decisive.analysis == Analysis("success_tight>=0.75", "train", (("s2d-c2", "dense"), ("s2d-c2", "sparse")),
                                         (), 0.05)


def test_overrides_filter_envs_and_replace_axes() -> None:
    groups = override(load_preset("laptop").groups, envs=[("Tolman/CrossMaze-v0", {})], seeds=(7,), steps=1000,
                      schedules=("dense",), env_kwargs={"obs_width": 20})
    (trial,) = expand(groups)
    assert trial.name == "Tolman-CrossMaze-v0__held_out_goal=2__dense__s7" and trial.steps == 1000
    assert trial.all_env_kwargs == {"obs_width": 20, "held_out_goal": 2}
    with pytest.raises(ValueError, match="is not in the preset"):
        override(load_preset("laptop").groups, envs=[("Tolman/Playroom-v0", {})])


@pytest.mark.parametrize(("text", "needle"), [
    ("grid: []", "non-empty 'grid'"),
    ("grid: [{envs: [Tolman/RoomSeen-v0], schedules: [sparse], seeds: 0}]\nbogus: 1", "unknown keys"),
    ("grid: [{envs: [Tolman/RoomSeen-v0], schedules: [sparse]}]", "missing 'seeds'"),
    ("grid: [{envs: [Tolman/RoomSeen-v0], schedules: [sparse], seeds: 0, steps: 10, train: {lr: 1}}]",
     "train.lr is not a sweep option"),
    ("grid: [{envs: [Tolman/RoomSeen-v0], schedules: [sparse], seeds: 0, steps: -5}]",
     "steps must be a positive int, got -5"),
    ("grid: [{envs: [Tolman/RoomSeen-v0], schedules: [sparse], seeds: 0, steps: 10, probes: [heatmap]}]",
     "probes: 'heatmap' is not a probe a sweep can run"),
])
def test_bad_presets_name_the_problem(tmp_path: Path, text: str, needle: str) -> None:
    path = tmp_path / "p.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=needle):
        load_preset(str(path))


def test_validate_rejects_unknown_schedule_and_env() -> None:
    with pytest.raises(ValueError, match="s2d-c9"):
        validate(expand([Group((("Tolman/RoomSeen-v0", {}),), ("s2d-c9",), (0,), 100)]))
    with pytest.raises(ValueError, match="unknown env"):
        validate(expand([Group((("Tolman/Nope-v0", {}),), ("sparse",), (0,), 100)]))


# ------------------------------------------------------------------------------------------------ claims


def test_claims_are_exclusive_and_cpu_claims_pin(tmp_path: Path) -> None:
    with claim_trial(tmp_path, "t"):
        assert holder(tmp_path / ".sweep" / "claims" / "t") == os.getpid()
    assert holder(tmp_path / ".sweep" / "claims" / "t") is None
    before = affinity()
    try:
        with claim_cpus(1) as cores:
            assert len(cores) == 1 and os.sched_getaffinity(0) == set(cores)
            if len(before) == 1:  # nothing else is free: a second claim must wait, not share
                with pytest.raises(TimeoutError), claim_cpus(1, among=cores, timeout_s=0.3, poll_s=0.1):
                    pass
            else:
                with claim_cpus(1, among=before, timeout_s=10, poll_s=0.1) as other:
                    assert set(other).isdisjoint(cores)
    finally:
        os.sched_setaffinity(0, before)
    with pytest.raises(ValueError, match="--cpus-per-trial"):
        with claim_cpus(len(before) + 1):
            pass


def test_local_executor_refuses_to_oversubscribe(tmp_path: Path) -> None:
    cores = len(affinity())
    assert LocalExecutor(tmp_path).slots == cores
    with pytest.raises(ValueError, match="needs"):
        LocalExecutor(tmp_path, cpus_per_trial=1, workers=cores + 1)
    with pytest.raises(ValueError, match="more than"):
        LocalExecutor(tmp_path, cpus_per_trial=cores + 1)
    with pytest.raises(ValueError, match="--address"):
        make_executor("local", tmp_path, address="auto")


# ------------------------------------------------------------------------------------------------ running


class Boom(Exception):
    pass


def make_failed_run(trial: Trial, out: Path, at_step: int) -> None:
    """Train ``trial`` in this process until ``at_step``, then crash it (status ``failed``, checkpoints kept)."""
    from stable_baselines3.common.callbacks import BaseCallback

    from tolman.agents.train import TrainConfig, train

    class CrashAt(BaseCallback):
        def _on_step(self) -> bool:
            if self.model.num_timesteps >= at_step:
                raise Boom("crash for the test")
            return True

    with pytest.raises(Boom):
        train(TrainConfig(**trial.train_kwargs(), out=out / trial.name, vec_env="dummy", progress=False),
              callbacks=[CrashAt()])
    assert manifest(out / trial.name)["status"] == "failed"


def test_local_sweep_skips_complete_and_resumes_failed(tmp_path: Path, fake_dir: Path) -> None:
    out = tmp_path / "sweep"
    trials = fake_trials(fake_dir, "sparse,s2d-c1", "0", 320) + fake_trials(fake_dir, "dense", "0", 320)
    make_failed_run(trials[2], out, at_step=200)
    assert [p.state for p in plan(trials, out)] == ["new", "new", "resume"]
    lines: list[str] = []
    export = tmp_path / "results"
    report = run_sweep(trials, out, LocalExecutor(out, 1, workers=2), progress=False, echo=lines.append,
                       export=export)
    assert report.ok and report.complete == 3 and not report.failed, lines
    assert len(lines) == 3 and all(line.startswith("done    ") for line in lines), lines
    for trial in trials:  # each complete trial's small files, byte for byte; no checkpoint
        assert sorted(p.name for p in (export / trial.name).iterdir()) == ["eval.csv", "manifest.json",
                                                                          "progress.csv"]
        for name in ("eval.csv", "manifest.json", "progress.csv"):
            assert (export / trial.name / name).read_bytes() == (out / trial.name / name).read_bytes()
    for trial in trials:
        m = manifest(out / trial.name)
        assert m["status"] == "complete" and m["num_timesteps"] >= 320
        assert_clean_timeline(out / trial.name)
        record = json.loads(result_path(out, trial.name).read_text())
        assert record["status"] == "complete" and len(record["cpus"]) == 1 and record["train_s"] > 0
    resumed = manifest(out / trials[2].name)["sessions"]
    assert len(resumed) == 2 and resumed[1]["start_step"] > 0  # from its newest valid checkpoint, not step 0
    assert [len(manifest(out / t.name)["sessions"]) for t in trials[:2]] == [1, 1]
    # Again: everything is complete, nothing starts, nothing changes.
    before = {t.name: (out / t.name / "manifest.json").read_bytes() for t in trials}
    (export / trials[0].name / "eval.csv").unlink()  # a lost copy comes back on the next run of the sweep
    again = run_sweep(trials, out, LocalExecutor(out, 1, workers=2), progress=False, echo=lines.append,
                      export=export)
    assert again.ok and again.already_complete == 3 and not again.outcomes
    assert {t.name: (out / t.name / "manifest.json").read_bytes() for t in trials} == before
    assert (export / trials[0].name / "eval.csv").read_bytes() == (out / trials[0].name / "eval.csv").read_bytes()
    # The exported folder is a leaderboard input on its own: the same runs.csv as the sweep folder's.
    for src in (out, export):
        assert cli_main(["leaderboard", str(src), "-o", str(tmp_path / src.name / "board.csv")]) == 0
    assert ((tmp_path / out.name / "runs.csv").read_text().replace(str(out), "")
            == (tmp_path / export.name / "runs.csv").read_text().replace(str(export), ""))


def test_export_to_a_file_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a_file = tmp_path / "results.txt"
    a_file.write_text("keep")
    assert cli_main(["sweep", "--preset", "smoke", "--export", str(a_file), "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tolman: error:") and "\n" not in err and "--export" in err, err
    assert a_file.read_text() == "keep" and not (tmp_path / "s").exists()


def test_a_trial_held_elsewhere_is_skipped_or_waited_for(tmp_path: Path, fake_dir: Path) -> None:
    out = tmp_path / "sweep"
    (trial,) = fake_trials(fake_dir, "sparse", "0", 64)
    lines: list[str] = []
    with run_dir_lock(out / trial.name):  # as a `tolman train --out` of the same RUN_DIR would
        report = run_sweep([trial], out, LocalExecutor(out, 1, workers=1), busy="skip", progress=False,
                           echo=lines.append)
    assert report.skipped == [trial.name] and not report.ok and not report.outcomes
    assert lines == [f"skipped {trial.name}: held by PID {os.getpid()}"]
    assert not (out / trial.name / "manifest.json").exists()


def _sweep_cmd(fake_dir: Path, out: Path) -> list[str]:
    # Three trials on two slots: the third starts when one of the first two is complete. 16384 steps leave a trial
    # mid-run long enough to see its sweep die before it finishes (with 1280 and 4096 an orphan sometimes finished
    # first: its manifest step lags the real one, and the parent watch looks every 0.1 s).
    return [sys.executable, "-m", "tolman.cli", "sweep", "--envs", FAKE_ID, "--schedules", "sparse,dense,s2d-c1",
            "--seeds", "0", "--steps", "16384", "--recipe", str(fake_dir / "fake.yaml"), "--workers", "2",
            "--no-progress", "--out", str(out)]


def _wait_for(predicate: Any, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.2)


def _statuses(out: Path) -> dict[str, tuple[str, int]]:
    found = {}
    for path in out.glob("*/manifest.json"):
        try:
            m = json.loads(path.read_text())
        except ValueError:
            continue
        found[path.parent.name] = (m.get("status"), int(m.get("num_timesteps") or 0))
    return found


def test_sigkill_mid_sweep_then_restart_loses_and_duplicates_nothing(tmp_path: Path, fake_dir: Path) -> None:
    out = tmp_path / "sweep"
    cmd = _sweep_cmd(fake_dir, out)
    sweep = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        def one_done_one_mid_run() -> bool:
            # "Mid-run" means in its first half: the first two trials run side by side, so when one completes
            # the other is nearly done too and may finish during its stop (seen on an idle machine); the third,
            # started when a slot frees, is caught early instead.
            states = _statuses(out)
            return (any(s == "complete" for s, _ in states.values())
                    and any(s == "running" and 0 < n <= 16384 // 2 for s, n in states.values()))

        _wait_for(one_done_one_mid_run, 240, "a complete trial and a trial mid-run")
    finally:
        os.kill(sweep.pid, signal.SIGKILL)
        sweep.wait(30)
    states = _statuses(out)
    complete = {n for n, (s, _) in states.items() if s == "complete"}
    mid_run = {n for n, (s, step) in states.items() if s == "running" and step > 0}  # training, not starting up
    assert complete and mid_run
    frozen = {n: {f: (out / n / f).read_bytes() for f in ("manifest.json", "eval.csv", "progress.csv")}
              for n in complete}
    # The orphaned trials see their parent die and stop themselves (SIGTERM): a training one checkpoints and says
    # so; one still starting up just exits (its manifest may stay "running": the restart resumes it all the same).
    _wait_for(lambda: all(holder(out / ".sweep" / "claims" / n) is None for n in states), 120, "orphans to exit")
    assert all(_statuses(out)[n][0] == "interrupted" for n in mid_run), _statuses(out)
    stopped_at = {n: _statuses(out)[n][1] for n in mid_run}

    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    assert "3/3 trials complete" in rerun.stdout
    states = _statuses(out)
    assert len(states) == 3 and all(s == "complete" for s, _ in states.values())
    for name, files in frozen.items():  # a completed trial is never touched again
        assert {f: (out / name / f).read_bytes() for f in files} == files
        assert f"done    {name}" not in rerun.stdout
    for name in states:
        assert_clean_timeline(out / name)
    for name in mid_run:  # resumed where the kill left it, not from scratch
        sessions = manifest(out / name)["sessions"]
        assert len(sessions) == 2 and sessions[1]["start_step"] == stopped_at[name] > 0
        assert f"done    {name}" in rerun.stdout


# ------------------------------------------------------------------------------------------------ Ray


def test_ray_sweep_on_a_local_ray_instance(tmp_path: Path, fake_dir: Path) -> None:
    try:
        import ray
    except ImportError:
        if os.environ.get("CI"):
            raise  # CI installs the ray extra: a missing Ray there is a broken install, not a skip
        pytest.skip("Ray is not installed (pip install -e '.[ray]')")
    from tolman.agents.sweep.executors import RayExecutor

    out = tmp_path / "sweep"
    trials = fake_trials(fake_dir, "sparse,dense", "0-1", 128)
    assert not ray.is_initialized()
    executor = RayExecutor(out, cpus_per_trial=1, workers=2)  # ray.init(num_cpus=2)
    try:
        assert ray.cluster_resources()["CPU"] == 2 and executor.slots == 2
        lines: list[str] = []
        report = run_sweep(trials, out, executor, progress=False, echo=lines.append)
    finally:
        executor.close()
    assert not ray.is_initialized()  # it started Ray, so it shut it down
    assert report.ok and report.complete == 4, lines
    records = [json.loads(result_path(out, t.name).read_text()) for t in trials]
    assert all(r["status"] == "complete" and len(r["cpus"]) == 1 for r in records)
    assert len({r["pid"] for r in records}) == 4  # a fresh process per trial
    for trial in trials:
        assert manifest(out / trial.name)["status"] == "complete"
        assert_clean_timeline(out / trial.name)


# ------------------------------------------------------------------------------------------------ CLI


def test_readme_main_command_is_the_smoke_sweep_and_ci_runs_it() -> None:
    import re

    section = (ROOT / "README.md").read_text().split("## Quickstart", 1)[1]
    block = re.search(r"```[a-z]*\n(.*?)```", section, re.S)
    assert block is not None
    install, _, main_job = block.group(1).splitlines()[0].partition(" && ")
    assert 'pip install -c constraints.txt -e ".[dev,ray]"' in install  # the ray extra: the Ray test runs in CI
    sweep, _, board = main_job.partition(" && ")
    assert sweep.startswith("tolman sweep --preset smoke --out ") and board.startswith("tolman leaderboard ")
    ci = (ROOT / ".ci" / "run").read_text()
    assert '-e ".[dev,ray]"' in ci and 'MAIN_JOB="$(quickstart_line 1)"' in ci and 'bash -c "$MAIN_JOB"' in ci


def test_cli_dry_run_lists_the_plan(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert cli_main(["sweep", "--preset", "smoke", "--dry-run", "--out", str(tmp_path / "s")]) == 0
    text = capsys.readouterr().out
    assert "12 trials" in text and "12 new" in text and "Tolman-CrossMaze-v0__held_out_goal=2__s2d-c1__s1" in text
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize(("argv", "needle"), [
    (["--preset", "nope"], "--preset"),
    (["--envs", "Tolman/RoomSeen-v0"], "--envs and --steps are required"),
    (["--envs", "Tolman/Nope-v0", "--steps", "1k"], "unknown env"),
    (["--preset", "smoke", "--seeds", "3-1"], "--seeds"),
    (["--preset", "smoke", "--steps", "0"], "--steps"),
    (["--preset", "smoke", "--envs", "Tolman/Playroom-v0"], "not in the preset"),
    (["--preset", "smoke", "--schedules", "s2d-c7"], "s2d-c7"),
    (["--preset", "smoke", "--workers", "999"], "--workers"),
    (["--preset", "smoke", "--env-kwargs", "[1]"], "--env-kwargs"),
    (["--preset", "smoke", "--probes", "landscape"], "--probes"),
])
def test_bad_sweep_input_is_one_line_exit_2(argv: list[str], needle: str, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["sweep", *argv, "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tolman: error:") and "\n" not in err and needle in err, err
    assert not (tmp_path / "s").exists()


def test_a_run_dir_of_another_budget_is_a_conflict(tmp_path: Path, fake_dir: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sweep"
    (trial,) = fake_trials(fake_dir, "sparse", "0", 64)
    (out / trial.name).mkdir(parents=True)
    (out / trial.name / "manifest.json").write_text(json.dumps(
        {"status": "complete", "config": {**trial.identity(), "steps": 999}, "env": {"kwargs": {}}}))
    assert cli_main(["sweep", "--envs", FAKE_ID, "--schedules", "sparse", "--steps", "64", "--recipe",
                     str(fake_dir / "fake.yaml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tolman: error:") and "\n" not in err and "steps=999, not 64" in err, err
    assert sorted(p.name for p in (out / trial.name).iterdir()) == ["manifest.json"]  # nothing touched


def test_a_trial_waited_for_and_completed_elsewhere_is_not_run_again(tmp_path: Path, fake_dir: Path) -> None:
    import threading

    from tolman.agents.train import TrainConfig, train

    out = tmp_path / "sweep"
    (trial,) = fake_trials(fake_dir, "sparse", "0", 2048)
    other = threading.Thread(target=train, args=(TrainConfig(**trial.train_kwargs(), out=out / trial.name,
                                                             vec_env="dummy", progress=False),))
    other.start()  # another process's `tolman train` of the same RUN_DIR (it holds the RUN_DIR lock)
    try:
        deadline = time.monotonic() + 60
        while holder(out / trial.name) is None and other.is_alive():
            assert time.monotonic() < deadline
            time.sleep(0.05)
        lines: list[str] = []
        report = run_sweep([trial], out, LocalExecutor(out, 1, workers=1), busy="wait", progress=False,
                           echo=lines.append)
    finally:
        other.join(120)
    assert report.ok and report.complete == 1 and not report.outcomes, lines
    assert lines[0].startswith(f"waiting {trial.name}: held by PID")
    assert lines[-1] == f"skipped {trial.name}: completed by the process it waited for"
    assert len(manifest(out / trial.name)["sessions"]) == 1  # trained once, by its holder


def test_probes_run_on_the_final_checkpoint_and_a_finished_grid_is_probed_without_training(
        tmp_path: Path, fake_dir: Path) -> None:
    import csv
    from dataclasses import replace

    out, export, lines = tmp_path / "sweep", tmp_path / "results", []
    trials = fake_trials(fake_dir, "sparse", "0", 320)
    assert run_sweep(trials, out, LocalExecutor(out, 1, workers=1), progress=False, echo=lines.append,
                     export=export).ok
    run_dir = out / trials[0].name
    assert not (run_dir / "probes").exists()
    # The same grid with a probe: the complete run is probed, not trained again.
    probed = [replace(t, probes=("sharpness",)) for t in trials]
    assert [p.state for p in plan(probed, out)] == ["probe"]
    sessions = manifest(run_dir)["sessions"]
    report = run_sweep(probed, out, LocalExecutor(out, 1, workers=1), progress=False, echo=lines.append,
                       export=export)
    assert report.ok and report.already_complete == 0 and "; probed: sharpness  [" in lines[-1], lines
    assert manifest(run_dir)["sessions"] == sessions
    with (run_dir / "probes" / "sharpness.csv").open() as f:
        rows = list(csv.DictReader(f))
    final = int(manifest(run_dir)["checkpoints"][-1].removeprefix("step_").removesuffix(".zip"))
    assert [int(r["step"]) for r in rows] == [final] and float(rows[0]["sharpness"]) >= 0
    assert (export / trials[0].name / "probes" / "sharpness.csv").read_bytes() == (
        run_dir / "probes" / "sharpness.csv").read_bytes()
    assert [p.state for p in plan(probed, out)] == ["complete"]
    again = run_sweep(probed, out, LocalExecutor(out, 1, workers=1), progress=False, echo=lines.append)
    assert again.ok and not again.outcomes  # probed: nothing to do
    # The leaderboard reads the exported sharpness.
    assert cli_main(["leaderboard", str(export), "-o", str(tmp_path / "lb" / "board.csv"), "--reps", "200"]) == 0
    with (tmp_path / "lb" / "runs.csv").open() as f:
        assert float(next(csv.DictReader(f))["sharpness"]) == pytest.approx(float(rows[0]["sharpness"]))


def test_preset_and_flag_probes_reach_the_trials(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("probes: [sharpness]\ngrid:\n  - {envs: [Tolman/RoomSeen-v0], schedules: [sparse], seeds: 0, "
                    "steps: 10}\n  - {envs: [Tolman/RoomUnseen-v0], schedules: [sparse], seeds: 0, steps: 10, "
                    "probes: []}\n")
    groups = load_preset(str(path)).groups
    assert [g.probes for g in groups] == [("sharpness",), ()]
    assert [t.probes for t in expand(groups)] == [("sharpness",), ()]
    assert [t.probes for t in expand(override(groups, probes=("actions", "sharpness")))] == [
        ("actions", "sharpness")] * 2
    trial = expand(groups)[0]
    assert Trial.from_dict(json.loads(json.dumps(trial.to_dict()))) == trial


def test_eta_counts_time_from_the_first_training_trial_not_the_probing() -> None:
    from tolman.agents.sweep.runner import PlannedTrial, _Eta

    probed, new = (Trial("Tolman/RoomSeen-v0", {}, s, 0, 320) for s in ("sparse", "dense"))
    eta = _Eta([PlannedTrial(probed, "probe", 320), PlannedTrial(new, "new", 0)])
    assert eta.seconds_left() is None  # nothing trained yet
    eta.now[new.name] = 100
    assert eta.seconds_left() is None  # no training clock: probing alone says nothing about the rate
    eta.start_clock()
    eta.t0 -= 10.0  # 100 steps in the 10 s since training began
    assert eta.seconds_left() == pytest.approx(22.0, rel=0.05)
    eta.finish(new.name)
    assert eta.seconds_left() == 0.0


def test_validate_resolves_each_schedule_once_for_the_plan(tmp_path: Path) -> None:
    from tolman.agents.train.transition_points import resolve_c_points
    from tolman.schedules import Schedule

    trials = expand([Group((("Tolman/RoomSeen-v0", {}),), ("sparse", "s2d-c1", "d2s@300"), (0, 1), 1000)])
    resolved = validate(trials)
    assert list(resolved) == [t.name for t in trials]
    by_spec = {t.schedule: resolved[t.name] for t in trials if t.seed == 0}
    assert by_spec["sparse"].stages == ("sparse",) and by_spec["sparse"].switch_steps == ()
    assert by_spec["s2d-c1"].switch_steps == (resolve_c_points("Tolman/RoomSeen-v0", 1000)[0],)
    assert by_spec["d2s@300"].stages == ("dense", "sparse") and by_spec["d2s@300"].switch_steps == (300,)
    assert all(resolved[t.name] is by_spec[t.schedule] for t in trials)  # one parse per spec, env and budget
    planned = plan(trials, tmp_path / "sweep", resolved)
    assert [p.schedule for p in planned] == [resolved[t.name] for t in trials]
    assert all(Schedule.from_dict(json.loads(json.dumps(p.schedule.to_dict()))) == p.schedule for p in planned)
    assert all(p.schedule is None for p in plan(trials, tmp_path / "sweep"))


def test_the_resolved_schedules_are_written_to_the_plan_file(tmp_path: Path, fake_dir: Path) -> None:
    from tolman.schedules import Schedule

    out = tmp_path / "sweep"
    trials = fake_trials(fake_dir, "sparse,s2d@100", "0", 320)
    resolved = validate(trials)
    lines: list[str] = []
    with run_dir_lock(out / trials[0].name), run_dir_lock(out / trials[1].name):  # nothing trains: both skipped
        report = run_sweep(trials, out, LocalExecutor(out, 1, workers=1), busy="skip", progress=False,
                           echo=lines.append, schedules=resolved)
    assert report.skipped == [t.name for t in trials] and not report.outcomes, lines
    written = json.loads((out / ".sweep" / "plan.json").read_text())["trials"]
    assert [t["name"] for t in written] == [t.name for t in trials]
    assert [Schedule.from_dict(t["resolved_schedule"]) for t in written] == [resolved[t.name] for t in trials]
    assert written[1]["resolved_schedule"]["switch_steps"] == [100]


# ------------------------------------------------------------------------------------------ any Gymnasium env

CARTPOLE_PRESET = """
description: CartPole under a potential
recipe: default
cpus_per_trial: 1
train: {potential: "tolman.testbeds:cartpole_upright", success: "tolman.testbeds:terminated_with_reward",
        eval_every: 0, eval_episodes: 2}
grid:
  - envs: [CartPole-v1]
    schedules: [sparse, "s2d@256"]
    seeds: [0]
    steps: 512
"""


def test_a_sweep_trains_any_gymnasium_env_under_a_potential(tmp_path: Path) -> None:
    preset = tmp_path / "cartpole.yaml"
    preset.write_text(CARTPOLE_PRESET)
    trials = expand(load_preset(str(preset)).groups)
    schedules = validate(trials)  # the recipe's `vector` section and the wrapper's build check, as tolman train
    assert schedules["CartPole-v1__default__s2d@256__s0"].stages == ("sparse", "dense")
    assert cli_main(["sweep", "--preset", str(preset), "--out", str(tmp_path / "out"), "--workers", "1"]) == 0
    for name in ("CartPole-v1__default__sparse__s0", "CartPole-v1__default__s2d@256__s0"):
        manifest = json.loads((tmp_path / "out" / name / "manifest.json").read_text())
        assert manifest["status"] == "complete"
        assert manifest["reward_wrapper"]["potential"] == "tolman.testbeds:cartpole_upright"
        assert manifest["recipe"]["algo"] == "PPO"  # the vector section, not the maze's
    switched = json.loads((tmp_path / "out" / "CartPole-v1__default__s2d@256__s0" / "manifest.json").read_text())
    assert switched["stage_switches"] and all(int(e["step"]) >= 256 for e in switched["stage_switches"])


def test_a_bad_potential_fails_the_sweep_before_any_trial(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    preset = tmp_path / "cartpole.yaml"
    preset.write_text(CARTPOLE_PRESET.replace("tolman.testbeds:cartpole_upright", "tolman.testbeds:no_such_fn"))
    assert cli_main(["sweep", "--preset", str(preset), "--out", str(tmp_path / "out"), "--dry-run"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--potential" in err[0] and "no_such_fn" in err[0]
    assert not (tmp_path / "out").exists()
