"""``tolman curves``: success curves of RUN_DIRs aggregated over seeds (synthetic run dirs, no training)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from tolman.agents.leaderboard.curves import load_run, summarise_curves
from tolman.cli import main as cli_main


def fake_run(root: Path, recipe: str, seed: int, train: list[tuple[int, float]],
             evals: list[tuple[int, float]], schedule: str = "sparse") -> Path:
    run = root / f"{recipe}__{seed}"
    run.mkdir(parents=True)
    manifest = {"run_name": run.name, "config": {"recipe": recipe, "schedule": schedule}, "seed": seed,
                "env": {"id": "Tolman/RoomSeen-v0", "kwargs": {}}}
    (run / "manifest.json").write_text(json.dumps(manifest))
    with (run / "progress.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time/total_timesteps", "rollout/success_rate", "train/loss"])
        w.writerow([0, "", 1.0])  # SB3 leaves a key empty before the first finished episode
        for step, value in train:
            w.writerow([step, value, 0.5])
    with (run / "eval.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", "split", "goal", "success_rate", "episode_length", "return", "n_episodes"])
        for step, value in evals:
            w.writerow([step, "unseen", "all", value, 30, 1.0, 40])
            w.writerow([step, "unseen", "held_out", 1.0 - value, 30, 1.0, 40])
    return run


def test_load_run_reads_both_curves_and_the_goal_group(tmp_path: Path) -> None:
    run = fake_run(tmp_path, "default", 3, [(100, 0.1), (200, 0.3)], [(0, 0.0), (200, 0.25)])
    curves = load_run(run)
    assert curves.label == "default" and curves.seed == 3 and curves.env_id == "Tolman/RoomSeen-v0"
    np.testing.assert_array_equal(curves.train[0], [100, 200])  # the empty first row is skipped, not read as 0
    np.testing.assert_array_equal(curves.train[1], [0.1, 0.3])
    np.testing.assert_array_equal(curves.eval[1], [0.0, 0.25])
    np.testing.assert_array_equal(load_run(run, goal="held_out").eval[1], [1.0, 0.75])
    assert load_run(run, group_by="schedule").label == "sparse"


def test_summary_is_mean_min_max_on_a_common_grid_without_extrapolation(tmp_path: Path) -> None:
    a = load_run(fake_run(tmp_path, "default", 0, [(100, 0.0), (300, 0.4)], [(0, 0.0), (300, 0.2)]))
    b = load_run(fake_run(tmp_path, "default", 1, [(100, 0.2), (200, 0.6)], [(0, 0.0), (300, 0.6)]))
    c = load_run(fake_run(tmp_path, "paper", 0, [(100, 0.5)], [(0, 0.5)]))
    rows = summarise_curves([a, b, c])
    train = {r["step"]: r for r in rows if r["label"] == "default" and r["source"] == "train"}
    # b stops at 200: nothing past it; at 200, a is interpolated to 0.2.
    assert sorted(train) == [100, 200]
    assert train[200]["mean"] == pytest.approx(0.4) and train[200]["min"] == pytest.approx(0.2)
    assert train[200]["max"] == pytest.approx(0.6) and train[200]["n_runs"] == 2
    evals = {r["step"]: r["mean"] for r in rows if r["label"] == "default" and r["source"] == "eval"}
    assert evals == {0: 0.0, 300: pytest.approx(0.4)}
    assert [r["n_runs"] for r in rows if r["label"] == "paper"] == [1, 1]


def test_cli_writes_png_and_summary_csv(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    runs = [fake_run(tmp_path / "runs", r, s, [(100, 0.1 * s), (200, 0.2 + 0.1 * s)], [(0, 0.0), (200, 0.3)])
            for r in ("default", "paper") for s in (0, 1)]
    out = tmp_path / "plots" / "curves.png"
    out.parent.mkdir()
    assert cli_main(["curves", *map(str, runs), "--out", str(out), "--title", "test",
                     "--reference", "random policy=0.06"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 5000
    with out.with_suffix(".csv").open() as f:
        rows = list(csv.DictReader(f))
    assert {r["label"] for r in rows} == {"default", "paper"}
    last = [r for r in rows if r["label"] == "paper" and r["source"] == "train"][-1]
    assert float(last["mean"]) == pytest.approx(0.25) and int(last["n_runs"]) == 2
    printed = capsys.readouterr().out
    assert "default" in printed and "paper" in printed and "0.250" in printed


def test_cli_rejects_a_directory_that_is_not_a_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["curves", str(tmp_path), "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tolman: error: run_dirs:") and "\n" not in err
    assert not (tmp_path / "x.png").exists()


@pytest.mark.parametrize("reference", ["0.5", "random=", "random=1.5", "random=abc"])
def test_cli_rejects_a_bad_reference(tmp_path: Path, reference: str, capsys: pytest.CaptureFixture[str]) -> None:
    run = fake_run(tmp_path, "default", 0, [(100, 0.1)], [(0, 0.0)])
    assert cli_main(["curves", str(run), "--out", str(tmp_path / "x.png"), "--reference", reference]) == 2
    assert "--reference" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def protocol_run(root: Path, schedule: str, seed: int) -> Path:
    """A run with the 20,000-step protocol's columns: training episode length, eval success within 500 steps."""
    run = root / f"{schedule}__{seed}"
    run.mkdir(parents=True)
    manifest = {"run_name": run.name, "config": {"recipe": "default", "schedule": schedule}, "seed": seed,
                "env": {"id": "Tolman/CrossMaze-v0", "kwargs": {}}}
    (run / "manifest.json").write_text(json.dumps(manifest))
    with (run / "progress.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time/total_timesteps", "rollout/success_rate", "rollout/ep_len_mean"])
        for step, length in ((10_000, ""), (20_000, 3000 - 100 * seed), (40_000, 1000 - 100 * seed)):
            w.writerow([step, 1.0 if length else "", length])
    with (run / "eval.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", "split", "goal", "success_rate", "episode_length", "return", "n_episodes",
                    "success_tight", "episode_length_median"])
        for step, tight in ((0, 0.0), (40_000, 0.5 + 0.25 * seed)):
            w.writerow([step, "eval", "all", 1.0, 900, 0.9, 12, tight, 400])
    return run


def test_metrics_load_the_training_and_eval_series_they_have(tmp_path: Path) -> None:
    run = load_run(protocol_run(tmp_path, "dense", 0), metrics=["episode_length", "success_tight"])
    np.testing.assert_array_equal(run.curve("episode_length", "train")[0], [20_000, 40_000])
    np.testing.assert_array_equal(run.curve("episode_length", "train")[1], [3000, 1000])
    np.testing.assert_array_equal(run.curve("episode_length", "eval")[1], [900, 900])
    np.testing.assert_array_equal(run.curve("success_tight", "eval")[1], [0.0, 0.5])
    assert ("success_tight", "train") not in run.curves, "the training log has no success within 500 steps"
    np.testing.assert_array_equal(run.train[1], [3000, 1000])  # the first metric's, as before
    with pytest.raises(ValueError, match="--metric"):
        load_run(protocol_run(tmp_path / "x", "dense", 0), metrics=["steps_per_s"])


def test_cli_draws_one_panel_per_metric_and_source(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    runs = [protocol_run(tmp_path / "runs", schedule, seed) for schedule in ("dense", "sparse") for seed in (0, 1)]
    out = tmp_path / "curves.png"
    assert cli_main(["curves", *map(str, runs), "--out", str(out), "--group-by", "schedule",
                     "--metric", "episode_length", "--metric", "success_tight",
                     "--reference", "episode_length/train:random policy=9046",
                     "--reference", "success_tight:random=0"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with out.with_suffix(".csv").open() as f:
        rows = list(csv.DictReader(f))
    assert {(r["metric"], r["source"]) for r in rows} == {
        ("episode_length", "train"), ("episode_length", "eval"), ("success_tight", "eval")}
    last = [r for r in rows if r["label"] == "dense" and r["metric"] == "success_tight"][-1]
    assert (int(last["step"]), float(last["mean"]), float(last["min"]), float(last["max"])) == (
        40_000, pytest.approx(0.625), 0.5, 0.75)
    length = [r for r in rows if r["label"] == "sparse" and (r["metric"], r["source"]) == ("episode_length", "train")]
    assert [float(r["mean"]) for r in length] == [2950.0, 950.0]
    printed = capsys.readouterr().out
    assert "episode_length (train)" in printed and "success_tight (eval)" in printed


def test_cli_rejects_a_rate_reference_out_of_range_and_runs_without_the_metric(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = protocol_run(tmp_path, "dense", 0)
    assert cli_main(["curves", str(run), "--out", str(tmp_path / "a.png"), "--metric", "success_tight",
                     "--reference", "random=9046"]) == 2
    assert "--reference" in capsys.readouterr().err
    assert cli_main(["curves", str(run), "--out", str(tmp_path / "a.png"), "--metric", "episode_length",
                     "--reference", "episode_length/test:random=9046"]) == 2  # no such source
    assert "--reference" in capsys.readouterr().err
    old = fake_run(tmp_path, "default", 0, [(100, 0.1)], [(0, 0.0)])  # an eval.csv from before success_tight
    assert cli_main(["curves", str(old), "--out", str(tmp_path / "b.png"), "--metric", "success_tight"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tolman: error:") and "\n" not in err
    assert not (tmp_path / "a.png").exists() and not (tmp_path / "b.png").exists()


def test_legend_shows_recipe_files_by_name_unless_names_collide() -> None:
    from tolman.agents.leaderboard.curves import _legend_labels

    assert _legend_labels(["default", "results/t/a.yaml", "x/b.yml"]) == {
        "default": "default", "results/t/a.yaml": "a", "x/b.yml": "b"}
    # Two files of one name (or a file named like a built-in recipe) keep their paths: never two groups, one label.
    both = ["r1/a.yaml", "r2/a.yaml"]
    assert _legend_labels(both) == {p: p for p in both}
    assert _legend_labels(["default", "mine/default.yaml"])["mine/default.yaml"] == "mine/default.yaml"


def test_the_starvation_diagnostics_are_training_curves(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """goal_arrivals, shaping_nonzero and explained_variance come from progress.csv only (no eval series)."""
    run_dir = protocol_run(tmp_path, "dense", 0)
    with (run_dir / "progress.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time/total_timesteps", "diagnostics/goal_arrivals", "diagnostics/shaping_nonzero",
                    "train/explained_variance", "train/entropy_loss", "train/outcome_aux_accuracy"])
        w.writerows([[1024, 0, 0.0, "", "", ""], [2048, 3, 0.125, -0.5, -0.82, 0.5], [3072, 7, 0.25, 0.4, -1.05, 0.75]])
    run = load_run(run_dir, metrics=["goal_arrivals", "shaping_nonzero", "explained_variance", "entropy_loss",
                                     "outcome_aux_accuracy"])
    np.testing.assert_array_equal(run.curve("outcome_aux_accuracy", "train")[1], [0.5, 0.75])
    np.testing.assert_array_equal(run.curve("entropy_loss", "train")[1], [-0.82, -1.05])
    np.testing.assert_array_equal(run.curve("goal_arrivals", "train")[1], [0, 3, 7])
    np.testing.assert_array_equal(run.curve("shaping_nonzero", "train")[1], [0.0, 0.125, 0.25])
    np.testing.assert_array_equal(run.curve("explained_variance", "train")[0], [2048, 3072])
    assert not any(source == "eval" for _, source in run.curves)
    out = tmp_path / "diag.png"
    assert cli_main(["curves", str(run_dir), "--out", str(out), "--metric", "goal_arrivals"]) == 0
    assert out.is_file() and "goal_arrivals" in out.with_suffix(".csv").read_text()


def test_terminated_rate_is_an_eval_curve_and_rows_written_before_it_are_skipped(tmp_path: Path) -> None:
    run_dir = fake_run(tmp_path, "default", 0, [(100, 0.1)], [])
    with (run_dir / "eval.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", "split", "goal", "success_rate", "terminated_rate"])
        w.writerows([[0, "unseen", "all", 0.2, ""], [100, "unseen", "all", 0.4, 0.9], [200, "unseen", "all", 0.5, 1.0]])
    run = load_run(run_dir, metrics=["terminated_rate"])
    steps, values = run.curve("terminated_rate", "eval")
    np.testing.assert_array_equal(steps, [100, 200])  # the blank row of an older writer is not read as 0
    np.testing.assert_array_equal(values, [0.9, 1.0])
    assert ("terminated_rate", "train") not in run.curves
