"""Misuse of every subcommand ends in one line naming the flag, exit code 2, and nothing written.

Each row runs ``tolman.cli.main`` in-process from a scratch working directory (so a default output would land in
it) and compares the tree under it before and after: paths, sizes and mtimes. Every row fails before an env is
built for real or anything trains; the RUN_DIRs are bare manifests.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import tolman  # noqa: F401  (registers the ids)
from tolman.cli import main


def _run_dir(root: Path, name: str = "run", status: str = "complete", manifest: object = None,
             eval_csv: str | None = None) -> Path:
    run = root / name
    run.mkdir(parents=True)
    if manifest is None:
        manifest = {"run_name": name, "status": status, "env": {"id": "Tolman/RoomSeen-v0", "kwargs": {}}, "seed": 0,
                    "steps": 1000, "config": {"recipe": "default", "schedule": "sparse"}}
    (run / "manifest.json").write_text(json.dumps(manifest))
    if eval_csv is not None:
        (run / "eval.csv").write_text(eval_csv)
    return run


def _setup(tmp: Path) -> None:
    _run_dir(tmp, "a")
    _run_dir(tmp, "b")
    _run_dir(tmp, "listed", manifest=[1, 2])
    _run_dir(tmp, "evaluated", eval_csv="goal,step,success_rate\nall,100,0.5\n")
    _run_dir(tmp, "training", status="running")
    (tmp / "afile.txt").write_text("x")
    (tmp / "adir").mkdir()


SWEEP = ["sweep", "--envs", "Tolman/RoomSeen-v0", "--schedules", "sparse", "--steps", "1000"]
TRAIN_ANY = ["train", "--env", "CartPole-v1", "--steps", "64", "--out", "r", "--vec-env", "dummy"]

#: (id, argv, what the one line must contain)
ROWS: list[tuple[str, list[str], str]] = [
    # probe
    ("probe-actions-seed", ["probe", "actions", "a", "--seed", "-1"], "--seed"),
    ("probe-record-seed", ["probe", "record", "a", "--seed", "-1"], "--seed"),
    ("probe-rnn-distance-out-file", ["probe", "rnn-distance", "a", "b", "--out", "afile.txt"], "--out"),
    ("probe-out-under-file", ["probe", "actions", "a", "b", "--out", "afile.txt/sub"], "--out"),
    ("probe-map-decoding-folds", ["probe", "map-decoding", "a", "--folds", "1"], "--folds"),
    ("probe-episodes", ["probe", "actions", "a", "--episodes", "0"], "--episodes"),
    ("probe-missing-run-dir", ["probe", "actions", "nowhere"], "does not exist"),
    # gallery
    ("gallery-seed", ["gallery", "--seed", "-1", "--out", "g"], "--seed"),
    ("gallery-out-file", ["gallery", "--out", "afile.txt"], "--out"),
    # curves
    ("curves-out-dir", ["curves", "evaluated", "--out", "adir"], "--out"),
    ("curves-csv-dir", ["curves", "evaluated", "--out", "c.png", "--csv", "adir"], "--csv"),
    ("curves-out-parent-file", ["curves", "evaluated", "--out", "afile.txt/c.png"], "--out"),
    ("curves-manifest-list", ["curves", "listed", "--out", "c.png"], "list"),
    ("curves-goal", ["curves", "evaluated", "--out", "c.png", "--goal", "9"], "--goal"),
    # leaderboard
    ("leaderboard-o-dir", ["leaderboard", "a", "-o", "adir"], "-o"),
    ("leaderboard-o-parent-file", ["leaderboard", "a", "-o", "afile.txt/lb.csv"], "-o"),
    ("leaderboard-md-dir", ["leaderboard", "a", "-o", "lb.csv", "--md", "adir"], "--md"),
    ("leaderboard-plots-file", ["leaderboard", "a", "-o", "lb.csv", "--plots", "afile.txt"], "--plots"),
    ("leaderboard-runs-csv-dir", ["leaderboard", "a", "-o", "lb.csv", "--runs-csv", "adir"], "--runs-csv"),
    ("leaderboard-no-complete", ["leaderboard", "training", "-o", "out/lb.csv"], "no complete runs"),
    # bench: every bench's --csv, checked before it runs
    *[(f"bench-{name}-csv-dir", ["bench", name, "--csv", "adir"], "--csv")
      for name in ("envs", "horizon", "culling", "train", "sweep", "leaderboard", "probes", "render")],
    ("bench-envs-seed", ["bench", "envs", "--seed", "-1"], "--seed"),
    ("bench-culling-rooms", ["bench", "culling", "--ids", "Tolman/RoomSeen-v0"], "--ids"),
    # sweep: --dry-run checks what a real run would
    ("sweep-workers-0", [*SWEEP, "--dry-run", "--out", "s", "--workers", "0"], "--workers"),
    ("sweep-workers-99", [*SWEEP, "--dry-run", "--out", "s", "--workers", "99"], "--workers"),
    ("sweep-cpus-0", [*SWEEP, "--dry-run", "--out", "s", "--cpus-per-trial", "0"], "--cpus-per-trial"),
    ("sweep-cpus-64", [*SWEEP, "--dry-run", "--out", "s", "--cpus-per-trial", "64"], "--cpus-per-trial"),
    ("sweep-out-file", [*SWEEP, "--dry-run", "--out", "afile.txt"], "--out"),
    ("sweep-out-file-real", [*SWEEP, "--out", "afile.txt"], "--out"),
    ("sweep-env-kwargs", [*SWEEP, "--out", "s", "--env-kwargs", '{"bogus": 1}'], "--env-kwargs"),
    # train --potential: refused before a RUN_DIR or a worker exists (a non-float Φ at the check's one reset)
    *[(f"train-potential-{name}", [*TRAIN_ANY, "--potential", potential], "--potential")
      for name, potential in (("missing-module", "no_such_module_xyz:phi"),
                              ("missing-function", "tolman.testbeds:nope"), ("wrong-signature", "operator:not_"),
                              ("non-float", "operator:is_"), ("not-a-reference", "tolman.testbeds"))],
    ("train-success-without-potential", [*TRAIN_ANY, "--success", "tolman.testbeds:terminated_with_reward"],
     "--success"),
    ("train-success-signature", [*TRAIN_ANY, "--potential", "tolman.testbeds:cartpole_upright", "--success",
                                 "operator:not_"], "--success"),
]


def _tree(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(root.rglob("*"))}


@pytest.mark.parametrize(("argv", "needle"), [r[1:] for r in ROWS], ids=[r[0] for r in ROWS])
def test_misuse_is_one_line_exit_2_and_writes_nothing(argv: list[str], needle: str, tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    _setup(tmp_path)
    monkeypatch.chdir(tmp_path)
    before = _tree(tmp_path)
    code = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.strip().splitlines() if not line.startswith("tolman: warning:")]
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("tolman: error: ") and needle in lines[0], err
    assert "Traceback" not in err
    assert _tree(tmp_path) == before


def test_probing_a_run_still_training_warns(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    _setup(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(["probe", "actions", "training"]) == 2  # no checkpoints: refused while loading
    err = capsys.readouterr().err
    assert "has no checkpoints" in err
    (tmp_path / "training" / "checkpoints").mkdir()
    (tmp_path / "training" / "checkpoints" / "step_10.zip").write_bytes(b"not a zip")
    assert main(["probe", "actions", "training", "--checkpoints", "last"]) == 2  # the zip is unreadable
    err = capsys.readouterr().err
    assert "tolman: warning:" in err and "still training" in err


def test_leaderboard_warns_about_a_complete_run_without_eval_csv(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from tolman.agents.leaderboard.cli import _warn_without_eval

    _warn_without_eval([{"run": "a", "run_dir": str(_run_dir(tmp_path, "a")), "status": "complete"}])
    err = capsys.readouterr().err
    assert err.startswith("tolman: warning: run a") and "no eval.csv" in err


def test_help_texts_are_clean(capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (["leaderboard", "--help"], ["--help"]):
        with pytest.raises(SystemExit):
            main(argv)
        out = capsys.readouterr().out
        assert "%%" not in out and "pybullet build time" not in out


def test_sweep_plan_says_trial_once_and_no_preset_wall_time(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "--preset", "smoke", "--envs", "Tolman/RoomSeen-v0", "--schedules", "sparse",
                 "--seeds", "0", "--dry-run", "--out", "s"]) == 0
    out = capsys.readouterr().out
    assert " 1 trial in " in out and "expected wall time" not in out
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("get", [lambda env: env.unwrapped.top_down, lambda env: env.get_wrapper_attr("top_down")],
                         ids=["unwrapped", "wrapper_attr"])
def test_top_down_through_wrappers_takes_a_list(get: Callable[[gym.Env], Callable[..., np.ndarray]]) -> None:
    env = gym.make("Tolman/RoomSeen-v0", obs_width=8, obs_height=8)
    try:
        env.reset(seed=0)
        image = get(env)(trajectory=[(1.0, 1.0), (2.0, 1.5)])
        assert image.ndim == 3 and image.shape[2] == 3
        with pytest.raises(ValueError, match="trajectory"):
            get(env)(trajectory=[1.0, 2.0])
    finally:
        env.close()


def test_stopped_trial_says_whether_it_checkpointed(tmp_path: Path) -> None:
    from tolman.agents.sweep.runner import _stopped_state

    run = _run_dir(tmp_path, "t", status="running")
    assert "before its first checkpoint" in _stopped_state(run) and "'running'" in _stopped_state(run)
    (run / "checkpoints").mkdir()
    (run / "checkpoints" / "step_2048.zip").write_bytes(b"")
    assert "checkpointed at step 2,048" in _stopped_state(run)
