"""``tolman leaderboard``: statistics with known answers (against rliable itself), runs.csv from synthetic RUN_DIRs,
aggregates recomputed from runs.csv alone, incomplete runs counted, pooling refused, Markdown, plots, CLI errors."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tolman.agents.leaderboard.stats import (
    iqm,
    iqm_estimates,
    performance_profiles,
    poi_estimates,
    probability_of_improvement,
)
from tolman.agents.leaderboard.tables import build_board, code_version, collect, variant_kwargs
from tolman.cli import main as cli_main

ROOT = Path(__file__).resolve().parents[1]
EVAL_HEADER = ["step", "split", "goal", "success_rate", "episode_length", "return", "n_episodes", "success_tight",
               "episode_length_median", "n_finished", "n_unfinished", "max_episode_steps", "episode_limit",
               "tight_limit"]


def head_sha() -> str:
    return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()



def _stages(schedule: str) -> list[str]:
    """The stages the trainer stores for the fixture's schedule names (as parse_schedule gives them)."""
    if schedule.lower().startswith("s2d") or schedule.lower().startswith("sparse>dense"):
        return ["sparse", "dense"]
    if schedule.lower().startswith("d2s"):
        return ["dense", "sparse"]
    return ["sparse"] if schedule == "rnd" else [schedule]


def fake_run(root: Path, schedule: str, seed: int, success: list[float], *, env: str = "Tolman/CrossMaze-v0",
             kwargs: dict[str, Any] | None = None, steps: int = 100, status: str = "complete",
             lengths: list[float] | None = None, sharpness: list[tuple[int, float]] | None = None,
             sha: str | None = None, dirty: bool = False, old_columns: bool = False) -> Path:
    """A RUN_DIR as tolman train writes it, with held-out ``success`` at evenly spaced steps 0..steps."""
    kwargs = {"held_out_goal": 2} if kwargs is None else kwargs
    run = root / f"{env.replace('/', '-')}__{schedule}__s{seed}"
    run.mkdir(parents=True)
    switch = [steps // 10] if "-c1" in schedule else []
    manifest = {
        "run_name": run.name, "status": status, "seed": seed, "steps": steps,
        "num_timesteps": steps if status == "complete" else steps // 2,
        "config": {"env_id": env, "schedule": schedule, "seed": seed, "steps": steps, "recipe": "default"},
        "env": {"id": env, "kwargs": {**kwargs, "obs_width": 57, "obs_height": 32, "shaping_gamma": 0.99},
                "max_episode_steps": 20000},
        "recipe": {"env_kwargs": {"obs_width": 57, "obs_height": 32}, "hyperparams": {"gamma": 0.99}},
        "schedule": {"spec": schedule, "stages": _stages(schedule), "switch_steps": switch},
        "stage_switches": [{"stage": 1, "mode": "dense", "step": t + d, "env": e} for t in switch
                           for e, d in enumerate((0, 7))],
        "git": {"sha": sha, "dirty": dirty}, "versions": {"tolman": "0.1.0"},
    }
    (run / "manifest.json").write_text(json.dumps(manifest))
    header = EVAL_HEADER[:7] if old_columns else EVAL_HEADER
    lengths = lengths or [500.0] * len(success)
    with (run / "eval.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for i, (value, length) in enumerate(zip(success, lengths, strict=True)):
            step = round(i * steps / max(1, len(success) - 1))
            for goal, v in (("0", 1.0), ("train", 1.0), ("held_out", value), ("all", (2 + value) / 3)):
                row = [step, "eval", goal, v, length, 0.5, 12, v / 2, length, 12, 0, 20000, 5000, 500]
                w.writerow(row[:len(header)])
    if sharpness:
        (run / "probes").mkdir()
        with (run / "probes" / "sharpness.csv").open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["step", "sharpness", "loss"])
            w.writerows([(s, v, 0.1) for s, v in sharpness])
    return run


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


# --------------------------------------------------------------------------------------------- statistics


def test_iqm_of_known_samples() -> None:
    assert iqm([0, 1, 2, 3, 4, 5, 6, 7]) == pytest.approx(3.5)  # drops 0, 1 and 6, 7
    assert iqm([10, 1, 2, 3]) == pytest.approx(2.5)  # sorted 1 2 3 10: the middle two
    assert iqm([4.0]) == 4.0 and iqm([1, 3]) == 2.0  # too few runs to trim: the mean


def test_bootstrap_cis_bracket_the_iqm_and_are_reproducible() -> None:
    rng = np.random.default_rng(0)
    samples = [rng.random(n) for n in (3, 5, 5, 8, 1)] + [[0.4] * 5]
    state = np.random.get_state()
    first = iqm_estimates(samples, reps=500, seed=3)
    assert np.random.get_state()[1].tolist() == state[1].tolist()  # the caller's global RNG is left alone
    assert first == iqm_estimates(samples, reps=500, seed=3)
    for sample, est in zip(samples, first, strict=True):
        assert est.value == pytest.approx(iqm(sample))
        assert est.low <= est.value + 1e-12 and est.value <= est.high + 1e-12
        assert min(sample) - 1e-12 <= est.low and est.high <= max(sample) + 1e-12
    assert (first[4].low, first[4].high) == (first[4].value, first[4].value)  # one run: no spread
    assert (first[5].low, first[5].high) == (pytest.approx(0.4), pytest.approx(0.4))
    wide, narrow = iqm_estimates([[0, 1] * 3, [0.5, 0.6] * 3], reps=500)
    assert wide.high - wide.low > narrow.high - narrow.low


def test_a_cells_interval_does_not_depend_on_the_other_cells() -> None:
    # Adding a schedule to a leaderboard must not move the CIs of the schedules already on it.
    rng = np.random.default_rng(2)
    cell, pair = rng.random(5), (rng.random(5), rng.random(4))
    alone = iqm_estimates([cell], reps=400)[0]
    crowded = iqm_estimates([rng.random(5), cell, rng.random(5), rng.random(3)], reps=400)[1]
    assert alone == crowded
    assert poi_estimates([pair], reps=400)[0] == poi_estimates([(rng.random(5), rng.random(4)), pair], reps=400)[1]
    taus = np.linspace(0, 1, 5)
    _, few = performance_profiles({"a": cell}, taus, reps=400)
    _, many = performance_profiles({"b": rng.random(5), "a": cell}, taus, reps=400)
    np.testing.assert_array_equal(few["a"], many["a"])
    assert iqm_estimates([cell], reps=400, seed=1)[0] != alone  # the seed still matters


def test_intervals_agree_with_rliables_own_bootstrap() -> None:
    # Same resampling scheme as rliable's StratifiedBootstrap for one task, other random stream: at many
    # replications the percentile bounds agree closely (deterministic: both are seeded).
    from rliable import library

    rng = np.random.default_rng(4)
    x, y = rng.random(6), rng.random(5)
    ours = iqm_estimates([x], reps=5_000)[0]
    state = np.random.get_state()
    np.random.seed(0)  # rliable draws from numpy's global RNG
    _, theirs = library.get_interval_estimates({"x": x.reshape(-1, 1)}, _iqm_column, reps=5_000)
    _, theirs_poi = library.get_interval_estimates({"p": [x.reshape(-1, 1), y.reshape(-1, 1)]}, _poi_column,
                                                   reps=5_000)
    np.random.set_state(state)
    assert (ours.low, ours.high) == (pytest.approx(theirs["x"][0][0], abs=0.02),
                                     pytest.approx(theirs["x"][1][0], abs=0.02))
    poi = poi_estimates([(x, y)], reps=5_000)[0]
    assert (poi.low, poi.high) == (pytest.approx(theirs_poi["p"][0][0], abs=0.04),
                                   pytest.approx(theirs_poi["p"][1][0], abs=0.04))


def _iqm_column(m: np.ndarray) -> np.ndarray:
    from rliable import metrics

    return np.array([metrics.aggregate_iqm(m)])


def _poi_column(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    from rliable import metrics

    return np.array([metrics.probability_of_improvement(x, y)])


def test_stacked_statistics_equal_rliables_own() -> None:
    from rliable import library, metrics

    from tolman.agents.leaderboard.stats import _column_iqm, _column_poi

    rng = np.random.default_rng(1)
    for n in (1, 2, 3, 4, 5, 8, 11):
        x = rng.random((n, 6))
        np.testing.assert_allclose(_column_iqm(x), [metrics.aggregate_iqm(x[:, [k]]) for k in range(6)])
    x, y = rng.integers(0, 4, (5, 7)).astype(float), rng.integers(0, 4, (3, 7)).astype(float)  # with ties
    np.testing.assert_allclose(_column_poi(x, y),
                               [metrics.probability_of_improvement(x[:, [k]], y[:, [k]]) for k in range(7)])
    taus = np.linspace(0, 1, 11)
    scores = {"a": [0.1, 0.5, 0.9], "b": [0.0, 0.2, 0.3]}
    ours, cis = performance_profiles(scores, taus, reps=200)
    theirs, _ = library.create_performance_profile({k: np.asarray(v).reshape(-1, 1) for k, v in scores.items()},
                                                   taus, reps=200)
    for k in scores:
        np.testing.assert_allclose(ours[k], theirs[k])
        assert np.all(cis[k][0] <= ours[k] + 1e-12) and np.all(ours[k] <= cis[k][1] + 1e-12)


def test_probability_of_improvement_known_answers() -> None:
    assert probability_of_improvement([5, 6, 7], [1, 2, 3]) == 1.0
    assert probability_of_improvement([1, 2, 3], [5, 6, 7]) == 0.0
    assert probability_of_improvement([1, 2], [1, 2]) == 0.5
    assert probability_of_improvement([2, 1], [1, 1]) == pytest.approx(0.75)  # ties count half
    dominating, even = poi_estimates([([5, 6, 7, 8], [1, 2, 3]), ([1, 2, 3], [1, 2, 3])], reps=300)
    assert (dominating.value, dominating.low, dominating.high) == (1.0, 1.0, 1.0)
    assert even.value == 0.5 and even.low < 0.5 < even.high


# --------------------------------------------------------------------------------------------- runs.csv


def test_runs_csv_rows_read_the_final_held_out_evaluation(tmp_path: Path) -> None:
    fake_run(tmp_path, "s2d-c1", 0, [0.0, 0.5, 1.0], lengths=[500, 300, 100], sharpness=[(50, 9.0), (100, 2.5)],
             sha=head_sha())
    fake_run(tmp_path, "sparse", 0, [0.25], env="Tolman/RoomSeen-v0", kwargs={}, old_columns=True)
    fake_run(tmp_path, "dense", 0, [0.0, 0.0], status="running")
    runs, curves = collect([tmp_path])
    by_schedule = {r["schedule"]: r for r in runs}
    s2d = by_schedule["s2d-c1"]
    assert s2d["split"] == "eval/held_out" and s2d["status"] == "complete"
    assert (s2d["success_rate"], s2d["success_tight"], s2d["episode_length"]) == (1.0, 0.5, 100.0)
    assert s2d["success_auc"] == pytest.approx(0.5)  # trapezoid of 0, .5, 1 over 0..100, divided by 100
    assert s2d["sharpness"] == 2.5  # the last probed checkpoint
    assert s2d["switch_steps"] == "10" and s2d["switched_at"] == "10-17"
    assert json.loads(s2d["kwargs"]) == {"held_out_goal": 2}  # the recipe's frame and the learner's gamma left out
    assert s2d["code_version"].startswith("tree:") and s2d["max_episode_steps"] == 20000
    room = by_schedule["sparse"]  # an eval.csv from before the 20,000-step protocol: missing columns stay empty
    assert room["split"] == "eval/held_out" and room["success_rate"] == 0.25 and room["success_tight"] is None
    assert room["success_auc"] is None and room["sharpness"] is None  # one evaluation, never probed
    assert by_schedule["dense"]["status"] == "running"
    assert sorted(c["step"] for c in curves if c["schedule"] == "s2d-c1") == [0, 50, 100]


def test_code_version_forms() -> None:
    sha = head_sha()
    tree = code_version({"git": {"sha": sha, "dirty": False}})
    assert tree.startswith("tree:") and code_version({"git": {"sha": sha, "dirty": True}}) == tree + "+dirty"
    assert code_version({"git": {"sha": "f" * 40}}) == "commit:ffffffffffff"  # not in this checkout
    assert code_version({"git": {"sha": None}, "versions": {"tolman": "0.1.0"}}) == "tolman-0.1.0"


def test_code_version_of_a_run_resumed_under_other_code_lists_each_sessions() -> None:
    sha = head_sha()
    tree = code_version({"git": {"sha": sha, "dirty": False}})
    session = {"git": {"sha": sha, "dirty": False}, "versions": {"tolman": "0.1.0"}}
    other = {"git": {"sha": "f" * 40, "dirty": False}, "versions": {"tolman": "0.1.0"}}
    top = {"git": other["git"], "versions": other["versions"]}
    assert code_version({**top, "sessions": [session, other]}) == f"{tree}>commit:ffffffffffff"
    assert code_version({**top, "sessions": [other, other]}) == "commit:ffffffffffff"
    # Sessions written before each kept its own git count as the top-level one.
    assert code_version({"git": session["git"], "sessions": [{"start_step": 0}, {"start_step": 9}]}) == tree


def test_variant_kwargs_keeps_what_differs_from_the_recipe() -> None:
    manifest = {"env": {"kwargs": {"obs_width": 24, "obs_height": 32, "shaping_gamma": 0.99, "held_out_goal": 0}},
                "recipe": {"env_kwargs": {"obs_width": 57, "obs_height": 32}, "hyperparams": {"gamma": 0.99}}}
    assert variant_kwargs(manifest) == {"obs_width": 24, "held_out_goal": 0}


# --------------------------------------------------------------------------------------------- aggregates


def board_grid(root: Path, **extra: Any) -> None:
    """S2D-C1 dominates sparse on success and episode length; dense is in between."""
    for seed in range(4):
        fake_run(root, "sparse", seed, [0.0, 0.1 + 0.01 * seed], lengths=[500, 400 + seed], **extra)
        fake_run(root, "dense", seed, [0.0, 0.4 + 0.05 * seed], lengths=[500, 300 - seed], **extra)
        fake_run(root, "s2d-c1", seed, [0.0, 0.8 + 0.05 * seed], lengths=[500, 100 + seed], **extra)


def test_board_statistics_and_probability_of_improvement(tmp_path: Path) -> None:
    board_grid(tmp_path / "runs")
    fake_run(tmp_path / "runs", "dense", 9, [0.0, 0.0], status="failed")
    fake_run(tmp_path / "runs", "d2s-c1", 0, [0.0, 0.0], status="running")
    runs, _ = collect([tmp_path / "runs"])
    board = build_board(runs, reps=300)
    assert (board.n_runs, board.n_complete) == (14, 12)
    rows = {(r["schedule"], r["metric"]): r for r in board.rows}
    s2d = rows[("s2d-c1", "success_rate")]
    assert s2d["n_runs"] == 4 and s2d["iqm"] == pytest.approx(iqm([0.8, 0.85, 0.9, 0.95]))
    assert s2d["mean"] == pytest.approx(0.875) and s2d["ci_low"] <= s2d["iqm"] <= s2d["ci_high"]
    assert rows[("dense", "success_rate")]["n_incomplete"] == 1 and rows[("dense", "success_rate")]["n_runs"] == 4
    orphan = rows[("d2s-c1", "success_rate")]  # only an incomplete run: a row that says so, no numbers
    assert orphan["n_runs"] == 0 and orphan["n_incomplete"] == 1 and orphan["iqm"] is None
    assert ("s2d-c1", "sharpness") not in rows  # never probed: no row rather than a made-up one
    poi = {(r["metric"], r["baseline"]): r for r in board.poi if r["method"] == "s2d-c1"}
    assert {b for _, b in poi} == {"sparse", "dense"}
    for metric in ("success_rate", "episode_length", "success_auc"):  # shorter episodes count as better
        assert poi[(metric, "sparse")]["probability"] == 1.0 and poi[(metric, "sparse")]["ci_low"] == 1.0
    assert "sharpness" not in {m for m, _ in poi}  # no direction, no probability of improvement


def test_s2d_is_read_from_the_stored_stages_not_the_spec_spelling(tmp_path: Path) -> None:
    """``S2D-C1`` and ``sparse>dense@10`` train as S2D, so they are compared against the baselines as S2D; a
    3-stage schedule that ends sparse is not S2D (before: ``startswith("s2d")`` on the spec string)."""
    for seed in range(3):
        fake_run(tmp_path, "sparse", seed, [0.0, 0.1 * seed])
        fake_run(tmp_path, "S2D-C1", seed, [0.0, 0.5 + 0.1 * seed])
        fake_run(tmp_path, "sparse>dense@10", seed, [0.0, 0.6 + 0.1 * seed])
    runs, _ = collect([tmp_path])
    assert {r["schedule"]: r["stages"] for r in runs} == {"sparse": "sparse", "S2D-C1": "sparse>dense",
                                                          "sparse>dense@10": "sparse>dense"}
    board = build_board(runs, reps=200)
    pairs = {(r["method"], r["baseline"]) for r in board.poi if r["metric"] == "success_rate"}
    assert pairs == {("S2D-C1", "sparse"), ("sparse>dense@10", "sparse")}
    with pytest.raises(ValueError, match="stages"):  # a runs.csv from before the column: refused, not guessed
        build_board([{k: v for k, v in r.items() if k != "stages"} for r in runs], reps=200)


def test_a_default_variant_kwarg_and_none_are_one_cell(tmp_path: Path) -> None:
    """A cross-maze run that names no ``held_out_goal`` holds out goal 2, so it pools with one that names 2
    (before: ``{}`` and ``{"held_out_goal": 2}`` were two cells); a kwarg at its default is dropped."""
    fake_run(tmp_path, "dense", 0, [0.0, 0.5], kwargs={})
    fake_run(tmp_path, "dense", 1, [0.0, 0.7], kwargs={"held_out_goal": 2})
    fake_run(tmp_path, "dense", 2, [0.0, 0.9], kwargs={"held_out_goal": 2, "obs_mode": "rgb"})
    fake_run(tmp_path, "dense", 3, [0.0, 0.9], kwargs={"held_out_goal": 1})
    runs, _ = collect([tmp_path])
    assert [r["kwargs"] for r in runs] == ['{"held_out_goal":2}'] * 3 + ['{"held_out_goal":1}']
    board = build_board(runs, reps=200)
    cells = {r["kwargs"]: r["n_runs"] for r in board.rows if r["metric"] == "success_rate"}
    assert cells == {'{"held_out_goal":2}': 3, '{"held_out_goal":1}': 1}


def test_cli_aggregates_are_recomputed_from_runs_csv_alone(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    board_grid(tmp_path / "runs")
    first = tmp_path / "first"
    assert cli_main(["leaderboard", str(tmp_path / "runs"), "-o", str(first / "leaderboard.csv"), "--md",
                     str(first / "leaderboard.md"), "--plots", str(first / "plots"), "--reps", "300"]) == 0
    printed = capsys.readouterr().out
    assert "## Tolman/CrossMaze-v0 (held_out_goal=2) · eval/held_out · recipe default" in printed
    assert "| s2d-c1 | 1.00 [1.00, 1.00] | 1.00 [1.00, 1.00] |" in printed
    runs = read_csv(first / "runs.csv")
    assert len(runs) == 12 and {r["status"] for r in runs} == {"complete"}
    board = read_csv(first / "leaderboard.csv")
    assert list(board[0])[:9] == ["env", "kwargs", "split", "recipe", "schedule", "steps", "n_runs", "n_incomplete",
                                  "metric"]
    assert {"iqm", "mean", "ci_low", "ci_high"} <= set(board[0])
    assert (first / "improvement.csv").is_file() and (first / "leaderboard.md").read_text().startswith("# Leaderboard")
    pngs = sorted(p.name for p in (first / "plots").glob("*.png"))
    assert len(pngs) == 2 and pngs[0].startswith("curves_") and pngs[1].startswith("profile_")
    assert all((first / "plots" / p).stat().st_size > 10_000 for p in pngs)
    shutil.rmtree(tmp_path / "runs")  # the run directories are gone: runs.csv is all there is
    second = tmp_path / "second"
    assert cli_main(["leaderboard", str(first / "runs.csv"), "-o", str(second / "leaderboard.csv"),
                     "--reps", "300"]) == 0
    for name in ("leaderboard.csv", "improvement.csv"):
        assert (second / name).read_bytes() == (first / name).read_bytes()


@pytest.mark.parametrize(("flag", "column", "make"), [
    ("--pool-budgets", "budgets", lambda root: fake_run(root, "sparse", 9, [0.0, 0.3], steps=200)),
    ("--pool-versions", "code versions", lambda root: fake_run(root, "sparse", 9, [0.0, 0.3], dirty=True)),
])
def test_different_budgets_or_versions_are_not_pooled_without_a_flag(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], flag: str, column: str, make: Any) -> None:
    board_grid(tmp_path / "runs")
    make(tmp_path / "runs")
    out = tmp_path / "lb.csv"
    assert cli_main(["leaderboard", str(tmp_path / "runs"), "-o", str(out), "--reps", "200"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"tolman: error: conflicting {column}") and flag in err and "\n" not in err
    assert not out.exists()
    md = tmp_path / "lb.md"
    assert cli_main(["leaderboard", str(tmp_path / "runs"), "-o", str(out), "--reps", "200", flag, "--md",
                     str(md)]) == 0
    sparse = [r for r in read_csv(out) if r["schedule"] == "sparse" and r["metric"] == "success_rate"]
    assert sparse[0]["n_runs"] == "5"
    # The Markdown says what the flag let through, per env variant, with the run counts.
    note = md.read_text().split("\n## ")[0]
    assert f"pools complete runs of 2 {column} ({flag}): " in note and note.count("pools complete runs") == 1
    assert "(1 runs)" in note and "(12 runs)" in note
    if flag == "--pool-budgets":
        assert sparse[0]["steps"] == "mixed"


def test_empty_directory_is_one_line_exit_2(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "tolman.cli", "leaderboard", str(tmp_path), "-o",
                           str(tmp_path / "lb.csv")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tolman: error: no RUN_DIRs"), proc.stderr


@pytest.mark.parametrize(("setup", "needle"), [
    (lambda root: fake_run(root, "sparse", 0, [0.0], status="running"), "no complete runs among the 1 found"),
    (lambda root: None, "does not exist"),
])
def test_bad_leaderboard_input_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str], setup: Any,
                                                  needle: str) -> None:
    root = tmp_path / "runs"
    setup(root)
    assert cli_main(["leaderboard", str(root), "-o", str(tmp_path / "lb.csv")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tolman: error:") and needle in err and "\n" not in err, err


def test_curve_axes_label_steps_in_k_and_m() -> None:
    from tolman.agents.leaderboard.axis_format import steps_label

    assert [steps_label(v) for v in (0, 500, 20_000, 150_000, 2_500_000, 10_000_000)] == [
        "0", "500", "20k", "150k", "2.5M", "10M"]


def test_wall_time_sums_the_sessions_and_is_empty_when_one_end_is_unknown() -> None:
    from tolman.agents.leaderboard.tables import _wall_s

    two = {"sessions": [{"started_at": "2026-12-16T08:00:00+00:00", "updated_at": "2026-12-16T08:05:00+00:00"},
                        {"started_at": "2026-12-16T09:00:00+00:00", "updated_at": "2026-12-16T09:01:30+00:00"}]}
    assert _wall_s(two) == 390.0  # the hour between the sessions is not counted
    # One session written before sessions kept updated_at: the run's own updated_at ends it.
    old = {"updated_at": "2026-12-16T08:10:00+00:00", "sessions": [{"started_at": "2026-12-16T08:00:00+00:00"}]}
    assert _wall_s(old) == 600.0
    # An earlier session of that era has no recorded end: unknown, not guessed.
    assert _wall_s({**old, "sessions": [{"started_at": "2026-12-16T07:00:00+00:00"}, *old["sessions"]]}) is None
    assert _wall_s({"sessions": []}) is None


def test_goal_option_judges_runs_on_another_goal_group(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fake_run(tmp_path / "runs", "sparse", 0, [0.0, 0.3])
    fake_run(tmp_path / "runs", "sparse", 1, [0.0, 0.6])
    out = tmp_path / "all" / "lb.csv"
    assert cli_main(["leaderboard", str(tmp_path / "runs"), "-o", str(out), "--reps", "200", "--goal", "all"]) == 0
    runs = read_csv(out.with_name("runs.csv"))
    assert {r["split"] for r in runs} == {"eval/all"}
    assert sorted(float(r["success_rate"]) for r in runs) == pytest.approx([2.3 / 3, 2.6 / 3])
    capsys.readouterr()
    # A goal group a run does not have is one line and exit 2, never a run judged on another group or dropped.
    assert cli_main(["leaderboard", str(tmp_path / "runs"), "-o", str(tmp_path / "x.csv"), "--goal", "7"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tolman: error: goal: ") and "'7'" in err and "held_out" in err and "\n" not in err
    assert cli_main(["leaderboard", str(out.with_name("runs.csv")), "-o", str(tmp_path / "y.csv"), "--goal",
                     "all"]) == 2
    assert "--goal" in capsys.readouterr().err and not (tmp_path / "y.csv").exists()


def _set_trained_steps(run: Path, num_timesteps: int) -> None:
    manifest = json.loads((run / "manifest.json").read_text())
    (run / "manifest.json").write_text(json.dumps({**manifest, "num_timesteps": num_timesteps}))


def test_runs_of_one_budget_that_trained_different_steps_are_not_pooled_without_a_flag(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """One budget, two trained step counts (a run resumed off the rollout grid ends a few steps late): refused in
    one line naming --pool-trained-steps; with the flag pooled, and the Markdown header says so."""
    board_grid(tmp_path / "runs")
    _set_trained_steps(tmp_path / "runs" / "Tolman-CrossMaze-v0__dense__s1", 108)
    out, md = tmp_path / "lb.csv", tmp_path / "lb.md"
    assert cli_main(["leaderboard", str(tmp_path / "runs"), "-o", str(out), "--reps", "200"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tolman: error: conflicting trained steps in Tolman/CrossMaze-v0") and "\n" not in err
    assert "num_timesteps 100 (11 runs), 108 (1 runs)" in err and "--pool-trained-steps" in err
    assert not out.exists()
    with pytest.raises(ValueError, match="--pool-trained-steps"):
        build_board(collect([tmp_path / "runs"])[0], reps=200)
    assert cli_main(["leaderboard", str(tmp_path / "runs"), "-o", str(out), "--reps", "200", "--md", str(md),
                     "--pool-trained-steps"]) == 0
    dense = [r for r in read_csv(out) if r["schedule"] == "dense" and r["metric"] == "success_rate"]
    assert dense[0]["n_runs"] == "4" and dense[0]["steps"] == "100"
    note = md.read_text().split("\n## ")[0]
    assert ("Tolman/CrossMaze-v0 {\"held_out_goal\":2} (recipe default) at steps 100 pools complete runs of 2 "
            "trained steps (--pool-trained-steps): 100 (11 runs), 108 (1 runs).") in note
    assert note.count("pools complete runs") == 1
    # One trained step count per budget needs no flag, also across budgets pooled with --pool-budgets.
    fake_run(tmp_path / "runs", "sparse", 9, [0.0, 0.3], steps=200)
    _set_trained_steps(tmp_path / "runs" / "Tolman-CrossMaze-v0__dense__s1", 100)
    capsys.readouterr()
    assert cli_main(["leaderboard", str(tmp_path / "runs"), "-o", str(out), "--reps", "200", "--md", str(md),
                     "--pool-budgets"]) == 0
    assert "trained steps" not in md.read_text().split("\n## ")[0]


def test_runs_evaluated_under_different_protocols_are_refused(tmp_path: Path) -> None:
    """A run evaluated with other episodes or limits (a ``tolman evaluate`` run, say) does not compare with the
    trained runs of its env and split, whatever its recipe; the same protocol is shown beside them."""
    protocol = {"episodes": 12, "lanes": 4, "max_episode_steps": 20000, "episode_limit": 5000, "tight_limit": 500,
                "deterministic": False}

    def with_protocol(run: Path, recipe: str, **changes: Any) -> None:
        data = json.loads((run / "manifest.json").read_text())
        data["evaluation"] = {**protocol, **changes}
        data["config"]["recipe"] = recipe
        (run / "manifest.json").write_text(json.dumps(data))

    for seed in range(2):
        with_protocol(fake_run(tmp_path, "dense", seed, [0.0, 0.5]), "default")
    external = fake_run(tmp_path / "ext", "sparse", 0, [0.0, 1.0])
    with_protocol(external, "external:bump-turn")
    runs, _ = collect([tmp_path])
    board = build_board(runs, reps=200)
    assert {r["recipe"] for r in board.rows} == {"default", "external:bump-turn"}
    with_protocol(external, "external:bump-turn", episodes=24)
    runs, _ = collect([tmp_path])
    with pytest.raises(ValueError, match="different protocols.*episodes=24"):
        build_board(runs, reps=200)
