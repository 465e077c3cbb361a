"""The latent-learning figures of the leaderboard: errors after reward onset and at the end."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from test_leaderboard import fake_run

from tolman.agents.leaderboard.latent import ERRORS_KEY, LATENT_COLUMNS, latent_columns, reward_onset
from tolman.agents.leaderboard.tables import RUN_COLUMNS, build_board, collect


def _progress(run: Path, rows: list[tuple[int, float | None]]) -> None:
    """progress.csv as SB3 writes it: a line per rollout, the errors blank where no episode ended."""
    with (run / "progress.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time/total_timesteps", ERRORS_KEY, "rollout/ep_len_mean"])
        w.writerows([(s, "" if v is None else v, 100) for s, v in rows])


def _latent_run(root: Path, schedule: str, seed: int, stages: list[str], switches: list[tuple[int, str]],
                rows: list[tuple[int, float | None]]) -> Path:
    run = fake_run(root, schedule, seed, [0.0, 0.5], env="Tolman/LatentMaze-v0", kwargs={}, steps=150_000)
    manifest = json.loads((run / "manifest.json").read_text())
    manifest["schedule"]["stages"] = stages
    manifest["stage_switches"] = [{"stage": 1, "mode": mode, "step": step, "env": env}
                                  for env, (step, mode) in enumerate(switches)]
    (run / "manifest.json").write_text(json.dumps(manifest))
    _progress(run, rows)
    return run


def test_reward_onset_is_the_first_paid_step() -> None:
    assert reward_onset({"schedule": {"stages": ["sparse"]}}) == 0
    assert reward_onset({"schedule": {"stages": ["sparse", "dense"]},
                         "stage_switches": [{"stage": 1, "mode": "dense", "step": 900}]}) == 0
    delayed = {"schedule": {"stages": ["none", "sparse"]},
               "stage_switches": [{"stage": 1, "mode": "sparse", "step": s, "env": e}
                                  for e, s in enumerate((50_400, 50_016, 51_200))]}
    assert reward_onset(delayed) == 50_016  # the first env's switch: from then on the learner is paid
    assert reward_onset({"schedule": {"stages": ["none"]}}) is None
    assert reward_onset({"schedule": {"stages": ["none", "sparse"]}, "stage_switches": []}) is None  # never came
    assert reward_onset({}) is None


def test_window_means_of_a_known_log(tmp_path: Path) -> None:
    rows = [(2048, None), (20_000, 10.0), (40_000, 8.0), (50_016, 6.0), (60_000, None), (80_000, 4.0),
            (100_016, 2.0), (120_000, 1.0), (150_000, 3.0)]
    rewarded = _latent_run(tmp_path, "sparse", 0, ["sparse"], [], rows)
    delayed = _latent_run(tmp_path, "none>sparse@50k", 0, ["none", "sparse"], [(50_016, "sparse"), (51_000, "sparse")],
                          rows)
    never = _latent_run(tmp_path, "none", 0, ["none"], [], rows)
    manifest = json.loads((rewarded / "manifest.json").read_text())
    # (0, 50k]: 10 and 8 (50,016 is past it) -> 9; the last 50k, (100k, 150k]: 2, 1, 3 -> 2
    assert latent_columns(rewarded, manifest) == {"reward_onset": 0, "errors_after_onset": 9.0, "errors_final": 2.0}
    # (50,016, 100,016]: the blank line skipped, 4 and 2 -> 3
    assert latent_columns(delayed, json.loads((delayed / "manifest.json").read_text()))["errors_after_onset"] == 3.0
    assert latent_columns(never, json.loads((never / "manifest.json").read_text())) == {
        "reward_onset": None, "errors_after_onset": None, "errors_final": 2.0}
    assert latent_columns(rewarded, manifest, window=20_000)["errors_after_onset"] == 10.0
    with pytest.raises(ValueError, match="window must be a positive"):
        latent_columns(rewarded, manifest, window=0)


def test_the_leaderboard_pools_the_errors_and_leaves_other_envs_empty(tmp_path: Path) -> None:
    for seed, start in enumerate((10.0, 12.0, 14.0)):
        _latent_run(tmp_path / "runs", "sparse", seed, ["sparse"], [], [(25_000, start), (150_000, 1.0)])
    fake_run(tmp_path / "runs", "dense", 0, [0.0, 0.5])  # a cross-maze run: no errors column in its log
    assert RUN_COLUMNS[-len(LATENT_COLUMNS):] == LATENT_COLUMNS  # appended last: earlier columns read as before
    runs, _ = collect([tmp_path / "runs"])
    by_env = {r["env"]: r for r in runs}
    assert all(by_env["Tolman/CrossMaze-v0"][c] is None for c in LATENT_COLUMNS)
    board = {(r["env"], r["metric"]): r for r in build_board(runs, reps=200).rows}
    row = board[("Tolman/LatentMaze-v0", "errors_after_onset")]
    assert row["n_runs"] == 3 and row["iqm"] == pytest.approx(12.0) and row["ci_low"] <= 12.0 <= row["ci_high"]
    assert board[("Tolman/LatentMaze-v0", "errors_final")]["iqm"] == pytest.approx(1.0)
    assert ("Tolman/CrossMaze-v0", "errors_after_onset") not in board
