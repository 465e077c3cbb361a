"""``tolman power`` (agents/leaderboard/power.py): the bootstrap power of a log-rank test of time-to-learn, on
synthetic time-to-learn CSVs with known answers."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from tolman.agents.leaderboard.power import (
    POWER_COLUMNS,
    Baseline,
    draw_arm,
    infer_eval_every,
    load_baseline,
    logrank_pvalues,
    power_table,
    scale_times,
    smallest_effects,
)
from tolman.cli import main

HEADER = ("run", "env", "kwargs", "split", "recipe", "schedule", "seed", "steps", "criterion", "time", "event",
          "n_evals")


def _csv(path: Path, runs: list[tuple[str, float, int]], env: str = "Tolman/CrossMaze-v0",
         steps: int = 100_000) -> Path:
    """A time-to-learn CSV: one row per ``(schedule, time, event)``."""
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(HEADER)
        for i, (schedule, time, event) in enumerate(runs):
            writer.writerow([f"r{i}", env, "{}", "eval/train", "default", schedule, i, steps, "success_tight>=0.75",
                             int(time), event, 10])
    return path


def _baseline(times: list[float], events: list[bool] | None = None, budget: float = 100_000) -> Baseline:
    t = np.array(times, dtype=float)
    e = np.ones(t.size, bool) if events is None else np.array(events, bool)
    return Baseline("dense", "Tolman/CrossMaze-v0", t, e, np.maximum(budget, t), {})


#: 30 runs, all learned, at varied times on a 1000-step grid (8k to 95k)
VARIED = [8000 + 3000 * i for i in range(30)]


def test_vectorised_logrank_matches_scipy() -> None:
    rng = np.random.default_rng(1)
    for _ in range(40):
        # ties within and across samples, censored runs at the same times as events
        x = (rng.integers(1, 8, 6) * 1000.0, rng.random(6) < 0.7)
        y = (rng.integers(1, 8, 5) * 1000.0, rng.random(5) < 0.7)
        cx, cy = draw_arm(6, 7, 3, rng), draw_arm(5, 6, 3, rng)
        p, _, any_event = logrank_pvalues(cx, cy, x, y)
        for s in range(3):
            tx, ex = np.repeat(x[0], cx[s]), np.repeat(x[1], cx[s])
            ty, ey = np.repeat(y[0], cy[s]), np.repeat(y[1], cy[s])
            assert any_event[s] == bool(ex.any() or ey.any())
            if not any_event[s]:
                assert np.isnan(p[s])
                continue
            ref = stats.logrank(stats.CensoredData(uncensored=tx[ex], right=tx[~ex]),
                                stats.CensoredData(uncensored=ty[ey], right=ty[~ey]))
            if np.isnan(ref.pvalue):
                assert np.isnan(p[s])
            else:
                assert p[s] == pytest.approx(float(ref.pvalue), rel=1e-9, abs=1e-12)


def test_direction_and_no_event() -> None:
    pool = (np.array([10.0, 20.0, 30.0, 40.0]), np.array([True, True, True, True]))
    fast = (pool[0] / 4, pool[1])
    ones = np.ones((1, 4), int) * 5
    _, faster, _ = logrank_pvalues(ones, ones, fast, pool)
    _, slower, _ = logrank_pvalues(ones, ones, pool, fast)
    _, same, _ = logrank_pvalues(ones, ones, pool, pool)
    assert faster[0] and not slower[0] and not same[0]
    censored = (np.array([50.0, 50.0]), np.array([False, False]))
    p, _, any_event = logrank_pvalues(np.array([[3, 2]]), np.array([[1, 4]]), censored, censored)
    assert np.isnan(p[0]) and not any_event[0]


def test_grid_rounding_and_budget_censoring() -> None:
    times = np.array([1000.0, 3000.0, 5000.0])
    events = np.array([True, True, True])
    budgets = np.array([6000.0, 6000.0, 6000.0])
    t, e = scale_times(times, events, budgets, 0.5, 1024)
    assert t.tolist() == [1024.0, 2048.0, 3072.0] and e.all()  # 500, 1500, 2500 rounded up
    t, e = scale_times(times, events, budgets, 0.5, 0)
    assert t.tolist() == [500.0, 1500.0, 2500.0] and e.all()  # no rounding
    t, e = scale_times(times, events, budgets, 1.5, 1000)
    assert t.tolist() == [2000.0, 5000.0, 6000.0] and e.tolist() == [True, True, False]  # 7500 > budget 6000
    t, e = scale_times(np.array([3000.0]), np.array([True]), np.array([6000.0]), 1.1, 100)
    assert t.tolist() == [3300.0]  # 3000 * 1.1 is 3300.0000000000005 in floats: that must not add a grid step
    t, e = scale_times(times, events, budgets, 1.0, 1000)
    assert t.tolist() == times.tolist() and e.all()  # effect 1 on the grid reproduces the runs


def test_censored_baseline_run_stays_censored() -> None:
    times = np.array([4000.0, 250880.0, 9000.0])
    events = np.array([True, False, True])
    budgets = np.array([250000.0, 250880.0, 250000.0])
    for effect in (0.25, 0.5, 2.0):
        t, e = scale_times(times, events, budgets, effect, 1024)
        assert not e[1] and t[1] == 250880.0  # neither an event nor moved
    t, e = scale_times(times, events, budgets, 0.25, 1024)
    assert e[0] and e[2] and t[0] == 1024.0 and t[2] == 3072.0


def test_shared_until_scales_only_the_time_after_the_switch() -> None:
    times = np.array([20_000.0, 50_000.0, 90_000.0, 250_000.0])
    events = np.array([True, True, True, False])
    budgets = np.array([250_000.0, 250_000.0, 250_000.0, 250_000.0])
    t, e = scale_times(times, events, budgets, 0.5, 10_000, shared_until=50_000)
    # learned by the switch: the baseline's own run; 90k -> 50k + 0.5 * 40k = 70k; the censored run stays censored
    assert t.tolist() == [20_000.0, 50_000.0, 70_000.0, 250_000.0] and e.tolist() == [True, True, True, False]
    t, e = scale_times(np.array([50_176.0, 60_000.0]), np.array([True, True]), np.array([2e5, 2e5]), 0.5, 10_240,
                       shared_until=50_176)
    assert t.tolist() == [50_176.0, 61_440.0]  # an off-grid time at T is kept; 55,088 is rounded up to 61,440
    t, e = scale_times(times, events, budgets, 3.0, 0, shared_until=50_000)
    assert t.tolist() == [20_000.0, 50_000.0, 170_000.0, 250_000.0]  # a slow-down after T
    t, e = scale_times(times, events, budgets, 0.5, 0, shared_until=0)
    assert t.tolist() == [10_000.0, 25_000.0, 45_000.0, 250_000.0]  # T = 0: the whole time is scaled


def test_direction_when_the_method_arm_has_all_learned_by_the_baselines_first_event() -> None:
    # Method: every run learned at 60k; baseline: one run at 60k, the rest at 100k-200k. Up to 60k (the method's
    # last time) the two curves have the same area; the method is faster only because its curve is 0 after 60k.
    method = (np.array([60_000.0, 60_000.0, 60_000.0]), np.array([True, True, True]))
    base = (np.array([60_000.0, 100_000.0, 200_000.0]), np.array([True, True, True]))
    counts = np.array([[1, 1, 1]])
    _, faster, _ = logrank_pvalues(counts, counts, method, base)
    assert faster.tolist() == [True]
    _, faster, _ = logrank_pvalues(counts, counts, base, method)
    assert faster.tolist() == [False]
    # A censored last run leaves the curve unknown past it: the comparison stops there (a tie on the area).
    censored = (np.array([60_000.0, 60_000.0, 60_000.0]), np.array([True, True, False]))
    _, faster, _ = logrank_pvalues(counts, counts, censored, (np.array([60_000.0, 60_000.0, 200_000.0]),
                                                             np.array([True, True, True])))
    assert faster.tolist() == [False]


def test_shared_until_pairs_the_arms() -> None:
    base = _baseline(VARIED)  # 8k-95k
    # Every run learns before T: each seed's method run is its baseline run, so no simulation can tell them apart.
    rows, _ = power_table(base, [10], [0.25], sims=300, seed=0, shared_until=100_000)
    assert rows[0]["power"] == 0 and rows[0]["shared_until"] == 100_000
    # T = 0 shares nothing but the draws: a large speed-up is still found (paired draws, scaled whole times).
    rows, _ = power_table(base, [10], [0.25], sims=300, seed=0, shared_until=0)
    assert rows[0]["power"] >= 0.9
    # Half the runs learn before T: the same speed-up after T is found less often than with independent arms.
    shared, _ = power_table(base, [8], [0.5], sims=600, seed=0, shared_until=50_000)
    free, _ = power_table(base, [8], [0.5], sims=600, seed=0)
    assert shared[0]["power"] < free[0]["power"] - 0.2, (shared[0]["power"], free[0]["power"])
    # A larger speed-up after T is not found less often (every method run that learns after T then learns at once).
    powers = [power_table(base, [8], [e], sims=600, seed=0, shared_until=50_000)[0][0]["power"]
              for e in (0.5, 0.25, 0.1)]
    assert powers[0] <= powers[1] <= powers[2], powers
    assert free[0]["shared_until"] == ""
    with pytest.raises(ValueError, match="--shared-until"):
        power_table(base, [8], [0.5], sims=10, shared_until=-1)


def test_infer_eval_every() -> None:
    assert infer_eval_every(np.array([25600.0, 75776.0, 100352.0, 250880.0]),
                            np.array([True, True, True, False])) == 1024  # the censored time is not an evaluation
    assert infer_eval_every(np.array([3000.0, 9000.0, 6000.0]), np.ones(3, bool)) == 3000
    assert infer_eval_every(np.array([1500.5]), np.ones(1, bool)) == 0


def test_draw_arm_counts() -> None:
    counts = draw_arm(7, 12, 50, np.random.Generator(np.random.PCG64(0)))
    assert counts.shape == (50, 7) and (counts.sum(axis=1) == 12).all()


def test_no_difference_gives_power_near_alpha() -> None:
    rows, _ = power_table(_baseline(VARIED), [10], [1.0], alpha=0.05, sims=400, seed=0, eval_every=None)
    assert rows[0]["power"] <= 0.12
    assert rows[0]["power"] > 0  # the arms are drawn independently: identical draws would never differ
    assert rows[0]["power_ci_low"] <= rows[0]["power"] <= rows[0]["power_ci_high"]


def test_large_speed_up_is_detected_and_power_grows_with_seeds() -> None:
    base = _baseline(VARIED)
    rows, _ = power_table(base, [20], [0.25], sims=300, seed=0)
    assert rows[0]["power"] >= 0.9
    rows, _ = power_table(base, [3, 8, 20], [0.7], sims=400, seed=0)
    power = [r["power"] for r in rows]
    assert power[0] < power[1] < power[2], power
    assert power[2] - power[0] > 0.3


def test_a_slow_down_is_not_detected_as_a_speed_up() -> None:
    # effect 3 is significant in nearly every simulation, but the wrong way round: not detected
    rows, _ = power_table(_baseline(VARIED), [20], [3.0], sims=200, seed=0)
    assert rows[0]["power"] <= 0.01


def test_holm_m_divides_alpha() -> None:
    base = _baseline(VARIED)
    one, _ = power_table(base, [6], [0.6], sims=400, seed=3)
    four, _ = power_table(base, [6], [0.6], sims=400, seed=3, holm_m=4)
    assert four[0]["alpha_per_test"] == 0.0125
    assert four[0]["power"] < one[0]["power"]  # same draws, stricter level


def test_smallest_effects() -> None:
    rows = [{"n_seeds": 5, "effect": e, "power": p} for e, p in ((1, 0.03), (0.75, 0.2), (0.5, 0.5), (0.33, 0.85))]
    rows += [{"n_seeds": 10, "effect": e, "power": p} for e, p in ((1, 0.9), (0.75, 0.79), (0.5, 0.95))]
    rows += [{"n_seeds": 2, "effect": 0.5, "power": 0.1}]
    assert smallest_effects(rows, 0.8) == {5: 0.33, 10: 0.5, 2: None}  # effect 1 is no speed-up, whatever its power


def test_load_baseline_filters_and_budget(tmp_path: Path) -> None:
    path = _csv(tmp_path / "s.csv", [("dense", 20000, 1), ("dense", 100000, 0), ("sparse", 50000, 1)])
    base = load_baseline(path, "dense")
    assert base.n_runs == 2 and base.n_events == 1 and base.budgets.tolist() == [100000.0, 100000.0]


def test_cli_writes_csv_and_plot_and_reproduces(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _csv(tmp_path / "s.csv", [("dense", t, 1) for t in VARIED[:12]] + [("dense", 100000, 0)] * 3)
    argv = [str(path), "--seeds", "4,8", "--effects", "1,0.5", "--sims", "100", "--no-progress"]
    assert main(["power", *argv, "-o", str(tmp_path / "a.csv"), "--plot", str(tmp_path / "a.png")]) == 0
    out = capsys.readouterr().out
    assert "smallest speed-up with power >= 0.8" in out
    assert "evaluation grid: 1000 steps (inferred" in out
    with (tmp_path / "a.csv").open() as handle:
        reader = csv.DictReader(handle)
        rows = list(reader)
    assert tuple(reader.fieldnames or ()) == POWER_COLUMNS
    assert [(r["n_seeds"], r["effect"]) for r in rows] == [("4", "1.0"), ("4", "0.5"), ("8", "1.0"), ("8", "0.5")]
    assert {r["baseline_runs"] for r in rows} == {"15"} and {r["baseline_events"] for r in rows} == {"12"}
    assert {r["eval_every"] for r in rows} == {"1000"}
    assert (tmp_path / "a.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["power", *argv, "-o", str(tmp_path / "b.csv")]) == 0
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    assert main(["power", *argv, "-o", str(tmp_path / "c.csv"), "--seed", "1"]) == 0
    assert (tmp_path / "c.csv").read_bytes() != (tmp_path / "a.csv").read_bytes()
    assert main(["power", *argv, "-o", str(tmp_path / "d.csv"), "--shared-until", "20000"]) == 0
    assert "shared trajectories: a seed's method run is its baseline run up to 20000 steps" in capsys.readouterr().out
    with (tmp_path / "d.csv").open() as handle:
        assert {r["shared_until"] for r in csv.DictReader(handle)} == {"20000"}
    assert not [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]  # atomic writes leave no temp file


@pytest.mark.parametrize(("extra", "content", "needle"), [
    (["--effects", "0"], "ok", "--effects"),
    (["--effects", "1,-0.5"], "ok", "--effects"),
    (["--seeds", "1,5"], "ok", "--seeds"),
    (["--seeds", "five"], "ok", "--seeds"),
    (["--alpha", "1.5"], "ok", "--alpha"),
    (["--power", "0"], "ok", "--power"),
    (["--sims", "0"], "ok", "--sims"),
    (["--holm-m", "0"], "ok", "--holm-m"),
    (["--eval-every", "-5"], "ok", "--eval-every"),
    (["--shared-until", "-5"], "ok", "--shared-until"),
    (["--shared-until", "nan"], "ok", "--shared-until"),
    ([], "two", "--schedule"),
    (["--schedule", "s2d-c2"], "two", "--schedule"),
    ([], "envs", "--env"),
    ([], "none_learned", "power cannot be estimated"),
    ([], "no_column", "SURVIVAL_CSV"),
    ([], "empty", "SURVIVAL_CSV"),
    ([], "bad_time", "SURVIVAL_CSV"),
    ([], "absent", "does not exist"),
])
def test_bad_input_exits_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str],
                                         content: str, needle: str) -> None:
    path = tmp_path / "s.csv"
    if content == "ok":
        _csv(path, [("dense", 20000, 1), ("dense", 40000, 1)])
    elif content == "two":
        _csv(path, [("dense", 20000, 1), ("sparse", 40000, 1)])
    elif content == "envs":
        _csv(path, [("dense", 20000, 1)])
        with path.open("a") as handle:
            handle.write('x,Tolman/RoomSeen-v0,{},eval/train,default,dense,1,100000,c,30000,1,10\n')
    elif content == "none_learned":
        _csv(path, [("dense", 100000, 0), ("dense", 100000, 0)])
    elif content == "no_column":
        path.write_text("run,env,schedule,time\nr,e,dense,100\n")
    elif content == "empty":
        path.write_text(",".join(HEADER) + "\n")
    elif content == "bad_time":
        _csv(path, [("dense", 20000, 1)])
        path.write_text(path.read_text().replace(",20000,", ",soon,"))
    out = tmp_path / "p.csv"
    assert main(["power", str(path), "-o", str(out), "--sims", "10", "--no-progress", *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("tolman: error: ") and needle in err[0], err
    assert not out.exists()
