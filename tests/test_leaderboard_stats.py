"""Issue #26's statistics with known answers: paired contrasts by seed (agents/leaderboard/paired.py), time-to-learn
with censoring, Kaplan–Meier and log-rank (agents/leaderboard/survival.py), Clopper–Pearson per run and Holm, and the
``tolman leaderboard`` flags that write them."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy import stats
from test_leaderboard import fake_run, read_csv

from tolman.agents.leaderboard.paired import holm, paired_rows, parse_contrasts
from tolman.agents.leaderboard.survival import (
    Learned,
    km_curve,
    km_median,
    logrank_rows,
    parse_learned,
    time_to_learn,
)
from tolman.agents.leaderboard.tables import clopper_pearson
from tolman.cli import main as cli_main


def run_row(schedule: str, seed: int, **metrics: float) -> dict[str, Any]:
    """A complete runs.csv row of one cell."""
    return {"run": f"{schedule}__s{seed}", "status": "complete", "env": "Tolman/CrossMaze-v0",
            "kwargs": '{"held_out_goal":2}', "split": "eval/train", "recipe": "default", "schedule": schedule,
            "stages": "sparse>dense" if schedule.startswith("s2d") else schedule, "seed": str(seed), "steps": "1000",
            **{k: str(v) for k, v in metrics.items()}}


def ttl_row(schedule: str, i: int, time: float, event: bool) -> dict[str, Any]:
    return {"run": f"{schedule}__s{i}", "env": "E", "kwargs": "{}", "split": "eval/all", "recipe": "default",
            "schedule": schedule, "seed": i, "steps": 100_000, "criterion": "success_tight>=0.75", "time": time,
            "event": int(event)}


def generate_ttl(rng: np.random.Generator, schedule: str, n: int, p_learn: float, hazard: float) -> list[dict]:
    """The test's own generator: of ``n`` runs, each learns with probability ``p_learn`` at a geometric number of
    evaluations (every 2,500 steps, success probability ``hazard`` per evaluation); the rest, and any past the
    100k budget, are censored at the budget."""
    rows = []
    for i in range(n):
        step = 2500 * rng.geometric(hazard)
        learned = rng.random() < p_learn and step <= 100_000
        rows.append(ttl_row(schedule, i, step if learned else 100_000, learned))
    return rows


# --------------------------------------------------------------------------------------------- Clopper–Pearson


def test_clopper_pearson_known_values() -> None:
    # 0 of n: upper 1 - (α/2)^(1/n); n of n: lower (α/2)^(1/n) (textbook closed forms)
    assert clopper_pearson(0.0, 4) == (0.0, pytest.approx(1 - 0.025 ** 0.25, abs=1e-6))
    assert clopper_pearson(1.0, 4) == (pytest.approx(0.025 ** 0.25, abs=1e-6), 1.0)
    assert clopper_pearson(0.0, 4)[1] == pytest.approx(0.602365, abs=1e-6)
    for k, n in ((6, 8), (3, 12), (10, 40)):  # against the beta quantiles that define the interval
        low, high = clopper_pearson(k / n, n)
        assert low == pytest.approx(stats.beta.ppf(0.025, k, n - k + 1), abs=1e-6)
        assert high == pytest.approx(stats.beta.ppf(0.975, k + 1, n - k), abs=1e-6)
    assert clopper_pearson(0.3, 8) == (None, None)  # not a whole number of successes over 8 episodes
    assert clopper_pearson(None, 8) == (None, None) and clopper_pearson(0.5, None) == (None, None)


def test_runs_csv_gets_the_exact_intervals_last(tmp_path: Path) -> None:
    from tolman.agents.leaderboard.latent import LATENT_COLUMNS
    from tolman.agents.leaderboard.tables import CP_COLUMNS, FINAL_EVAL_COLUMNS, GOAL_USE_COLUMNS, RUN_COLUMNS, collect

    # appended (then the final evaluation's, goal use's, the latent maze's): every earlier column reads as before
    appended = (*CP_COLUMNS, *FINAL_EVAL_COLUMNS, *GOAL_USE_COLUMNS, *LATENT_COLUMNS)
    assert RUN_COLUMNS[-len(appended):] == appended
    fake_run(tmp_path, "dense", 0, [0.0, 0.75])  # 12 episodes: 9 successes, success_tight 0.375 (4.5: no interval)
    (row,), _ = collect([tmp_path])
    assert (row["success_rate_ci_low"], row["success_rate_ci_high"]) == clopper_pearson(9 / 12, 12)
    assert row["success_rate_ci_low"] == pytest.approx(stats.beta.ppf(0.025, 9, 4), abs=1e-6)
    assert row["success_tight_ci_low"] is None


# --------------------------------------------------------------------------------------------- paired by seed


def test_a_dominating_schedule_has_paired_poi_one_where_unpaired_is_not() -> None:
    # A large seed effect, and the method better than the baseline by 0.05 at every seed.
    seed_effect = np.linspace(0.0, 0.9, 10)
    runs = [run_row("dense", s, success_tight=e) for s, e in enumerate(seed_effect)]
    runs += [run_row("s2d-c2", s, success_tight=e + 0.05, episode_length=100 - s) for s, e in enumerate(seed_effect)]
    rows = paired_rows(runs, [("s2d-c2", "dense")], reps=500)
    (row,) = [r for r in rows if r["metric"] == "success_tight"]  # only metrics both schedules have
    assert row["n_pairs"] == 10 and row["seeds"] == "0;1;2;3;4;5;6;7;8;9"
    assert row["paired_poi"] == 1.0 and row["paired_poi_ci_low"] == 1.0
    assert row["diff"] == pytest.approx(0.05) and row["diff_ci_low"] == pytest.approx(0.05)
    assert row["unpaired_poi"] == pytest.approx(0.55) and row["unpaired_poi_ci_low"] < 0.5  # the seed effect hides it
    assert row["p_value"] == pytest.approx(2 / 2 ** 10, rel=1e-5)  # exact sign flips: all + and all - only
    assert row["primary"] is False and row["p_holm"] is None


def test_a_single_pair_has_the_exact_sign_flip_p_of_one() -> None:
    # A grid's first chunk: one seed per schedule. Its two sign patterns are equally extreme.
    runs = [run_row("dense", 0, success_tight=0.25), run_row("s2d-c2", 0, success_tight=1.0)]
    (row,) = [r for r in paired_rows(runs, [("s2d-c2", "dense")], primary=[("s2d-c2", "dense")], reps=100)
              if r["metric"] == "success_tight"]
    assert row["n_pairs"] == 1 and row["diff"] == pytest.approx(0.75) and row["p_value"] == 1.0
    assert row["p_holm"] == 1.0


def test_pairs_are_by_seed_ties_count_half_and_lower_is_better_for_lengths() -> None:
    runs = [run_row("dense", s, success_tight=0.5, episode_length=300) for s in (0, 1, 2)]
    runs += [run_row("s2d-c2", s, success_tight=v, episode_length=200) for s, v in ((1, 0.5), (2, 1.0), (7, 1.0))]
    rows = {r["metric"]: r for r in paired_rows(runs, [("s2d-c2", "dense")], reps=200)}
    assert rows["success_tight"]["seeds"] == "1;2" and rows["success_tight"]["paired_poi"] == 0.75  # tie + win
    assert rows["episode_length"]["paired_poi"] == 1.0 and rows["episode_length"]["diff"] == -100
    with pytest.raises(ValueError, match="no complete run has schedule 'rnd'"):
        paired_rows(runs, [("rnd", "dense")])
    with pytest.raises(ValueError, match="two complete runs"):
        paired_rows([*runs, run_row("dense", 1, success_tight=0.1)], [("s2d-c2", "dense")])


def test_holm_known_values_and_only_over_primary_rows() -> None:
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])  # 3p, max(2p, ...), monotone
    assert holm([0.5, 0.9]) == pytest.approx([1.0, 1.0]) and holm([]) == []
    runs = [run_row(s, seed, success_tight=v + seed / 10) for seed in range(6)
            for s, v in (("sparse", 0.0), ("dense", 0.1), ("s2d-c2", 0.3))]
    rows = paired_rows(runs, [("s2d-c2", "dense")], [("s2d-c2", "sparse"), ("dense", "sparse")], reps=200)
    by = {(r["method"], r["baseline"]): r for r in rows}
    assert by[("s2d-c2", "dense")]["primary"] is False and by[("s2d-c2", "dense")]["p_holm"] is None
    primary = [by[("s2d-c2", "sparse")], by[("dense", "sparse")]]
    assert all(r["primary"] and r["holm_m"] == 2 for r in primary)
    assert [r["p_holm"] for r in primary] == pytest.approx(holm([r["p_value"] for r in primary]), abs=1e-6)


def test_contrast_flags_parse_and_refuse() -> None:
    assert parse_contrasts("s2d-c2:dense, s2d-c2:sparse,") == [("s2d-c2", "dense"), ("s2d-c2", "sparse")]
    assert parse_contrasts(None) == []
    for bad in ("s2d-c2", "a:b:c", ":dense", "dense:dense"):
        with pytest.raises(ValueError, match="--contrasts"):
            parse_contrasts(bad)
    assert parse_learned("success_tight>=0.75") == Learned("success_tight", ">=", 0.75)
    assert parse_learned("episode_length <= 500").met(400)
    for bad in ("success_tight>0.75", "nonsense>=1", "success_tight>=x"):
        with pytest.raises(ValueError, match="--learned"):
            parse_learned(bad)


# --------------------------------------------------------------------------------------------- time to learn


def curve(run: str, schedule: str, values: list[float], steps: int = 100) -> list[dict[str, Any]]:
    return [{"run": run, "status": "complete", "env": "E", "kwargs": "{}", "split": "eval/all", "recipe": "default",
             "schedule": schedule, "seed": 0, "steps": steps, "step": i * steps // (len(values) - 1),
             "success_tight": v} for i, v in enumerate(values)]


def test_a_run_that_never_learns_is_censored_not_dropped() -> None:
    rows = (curve("a", "dense", [0.0, 0.8, 0.5, 1.0]) + curve("b", "dense", [0.0, 0.5, 0.7, 0.7])
            + curve("c", "dense", [0.0, 0.0], steps=0)  # an external policy: nothing trained
            + [{**r, "status": "failed"} for r in curve("d", "dense", [1.0, 1.0])])
    ttl = {r["run"]: r for r in time_to_learn(rows, Learned("success_tight", ">=", 0.75))}
    assert set(ttl) == {"a", "b"}
    assert (ttl["a"]["time"], ttl["a"]["event"]) == (33, 1)  # the first evaluation at the threshold
    assert (ttl["b"]["time"], ttl["b"]["event"]) == (100, 0)  # censored at the budget
    times, surv = km_curve(list(ttl.values()))
    assert list(times) == [0, 33, 100] and list(surv) == [1.0, 0.5, 0.5]  # the censored run stays at risk
    assert km_median(list(ttl.values())) == 33
    assert km_median([ttl["b"]]) is None  # nobody learned: no median
    late = curve("e", "dense", [0.0, 0.0, 0.0, 0.0])
    late[-1]["step"] = 104  # the trainer's last evaluation past the budget: censored there, not before it
    assert time_to_learn(late, Learned("success_tight", ">=", 0.75))[0]["time"] == 104


def test_a_dominating_schedule_has_a_log_rank_p_below_001() -> None:
    rng = np.random.default_rng(0)
    ttl = generate_ttl(rng, "s2d-c2", 15, 1.0, 0.3) + generate_ttl(rng, "sparse", 15, 0.2, 0.05)
    (row,) = logrank_rows(ttl, [], [("s2d-c2", "sparse")])
    assert row["p_value"] < 0.01 and row["p_holm"] == row["p_value"] and row["holm_m"] == 1
    assert row["n_method"] == row["n_baseline"] == 15 and row["events_method"] == 15
    assert row["events_baseline"] < 15  # censored runs counted in n, not in events
    data = [stats.CensoredData(uncensored=[r["time"] for r in ttl if r["schedule"] == s and r["event"]],
                               right=[r["time"] for r in ttl if r["schedule"] == s and not r["event"]])
            for s in ("s2d-c2", "sparse")]
    assert row["p_value"] == pytest.approx(stats.logrank(*data).pvalue, rel=1e-5)  # censored runs included
    (none,) = logrank_rows([ttl_row("a", 0, 100_000, False), ttl_row("b", 0, 100_000, False)], [("a", "b")])
    assert none["p_value"] is None and none["p_holm"] is None  # no event: nothing to test
    (same,) = logrank_rows([ttl_row("a", 0, 50_000, True), ttl_row("b", 0, 50_000, True)], [("a", "b")])
    with np.errstate(invalid="ignore"):
        assert math.isnan(stats.logrank(*(stats.CensoredData(uncensored=[50_000]),) * 2).statistic)
    assert (same["statistic"], same["p_value"]) == (0.0, 1.0), "zero variance: observed = expected, not nan"


def test_identical_schedules_give_uniform_log_rank_p() -> None:
    rng = np.random.default_rng(26)
    ps = []
    for _ in range(60):
        ttl = generate_ttl(rng, "a", 20, 0.7, 0.08) + generate_ttl(rng, "b", 20, 0.7, 0.08)
        ps.append(logrank_rows(ttl, [("a", "b")])[0]["p_value"])
    assert stats.kstest(ps, "uniform").pvalue > 0.01
    assert 0.3 < np.mean(ps) < 0.7 and np.mean(np.array(ps) < 0.05) < 0.15


# --------------------------------------------------------------------------------------------- CLI


def test_cli_writes_the_new_tables_and_leaves_the_old_ones_alone(tmp_path: Path) -> None:
    for seed in range(4):  # held-out success: s2d-c1 reaches 0.75 at step 50, sparse never
        fake_run(tmp_path / "runs", "sparse", seed, [0.0, 0.1, 0.2 + 0.01 * seed])
        fake_run(tmp_path / "runs", "s2d-c1", seed, [0.0, 0.8, 0.9 + 0.01 * seed])
    plain, stats_dir = tmp_path / "plain", tmp_path / "stats"
    assert cli_main(["leaderboard", str(tmp_path / "runs"), "-o", str(plain / "leaderboard.csv"),
                     "--reps", "200"]) == 0
    assert sorted(p.name for p in plain.iterdir()) == ["curves.csv", "improvement.csv", "leaderboard.csv",
                                                       "paper.csv", "runs.csv"]
    assert cli_main(["leaderboard", str(tmp_path / "runs"), "-o", str(stats_dir / "leaderboard.csv"), "--reps", "200",
                     "--paired-csv", str(stats_dir / "paired.csv"), "--survival-csv", str(stats_dir / "ttl.csv"),
                     "--km-plot", str(stats_dir / "km.png"), "--primary", "s2d-c1:sparse",
                     "--learned", "success_rate>=0.75"]) == 0
    for name in ("leaderboard.csv", "improvement.csv", "paper.csv", "runs.csv", "curves.csv"):
        assert (stats_dir / name).read_bytes() == (plain / name).read_bytes()
    paired = read_csv(stats_dir / "paired.csv")
    assert {r["metric"] for r in paired} >= {"success_rate", "episode_length"}
    success = next(r for r in paired if r["metric"] == "success_rate")
    assert success["paired_poi"] == "1.0" and success["primary"] == "True" and success["holm_m"] == "1"
    ttl = read_csv(stats_dir / "ttl.csv")
    assert len(ttl) == 8 and {(r["schedule"], r["time"], r["event"]) for r in ttl} == {("s2d-c1", "50", "1"),
                                                                                        ("sparse", "100", "0")}
    (logrank,) = read_csv(stats_dir / "ttl_logrank.csv")
    assert float(logrank["p_value"]) < 0.05 and logrank["criterion"] == "success_rate>=0.75"
    assert (stats_dir / "km.png").stat().st_size > 10_000


def test_cli_refuses_bad_statistics_flags_before_any_work(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fake_run(tmp_path / "runs", "sparse", 0, [0.0, 0.1])
    for flags, message in ((["--contrasts", "sparse"], "--contrasts"), (["--learned", "wins>=1"], "--learned"),
                           (["--km-plot", str(tmp_path)], "--km-plot")):
        assert cli_main(["leaderboard", str(tmp_path / "runs"), "-o", str(tmp_path / "out" / "lb.csv"),
                         *flags]) == 2
        assert message in capsys.readouterr().err
        assert not (tmp_path / "out").exists()
