"""``tolman probe final-eval`` (issue #26's large final evaluation): the episodes, cap and seed it promises on a tiny
trained run, the trainer's own evaluation code behind it, the sweep's probe check, and the leaderboard's
``final_eval_*`` columns with known answers."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from test_leaderboard import fake_run, read_csv
from test_probes_e2e import ENV_KWARGS, RECIPE  # a tiny CNN-LSTM; 32-step episodes cap the final eval below 500

from tolman.agents.leaderboard.tables import FINAL_EVAL_COLUMNS, build_board, clopper_pearson, collect
from tolman.agents.sweep.probes import SWEEP_PROBES, missing_probes, parse_probes
from tolman.agents.train import TrainConfig, train
from tolman.agents.train.evaluation import EVAL_COLUMNS, ModelActor, eval_seed
from tolman.cli import main
from tolman.probes import load_run
from tolman.probes.final_eval import COLUMNS, FINAL_EVAL_SEED_SHIFT, evaluator_for, final_eval_seed


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """CrossMaze (goal 2 held out), 1,024 steps, checkpoints at 512 and 1,024 (a few seconds)."""
    root = tmp_path_factory.mktemp("final_eval_run")
    (root / "tiny.yaml").write_text(RECIPE)
    result = train(TrainConfig(env_id="Tolman/CrossMaze-v0", schedule="dense", seed=3, steps=1024,
                               out=root / "run", recipe=str(root / "tiny.yaml"), n_envs=2, checkpoint_every=512,
                               eval_every=0, eval_episodes=3, env_kwargs=ENV_KWARGS, vec_env="dummy", progress=False))
    assert result.status == "complete"
    return result.run_dir


def probe(*args: object) -> int:
    return main(["probe", "final-eval", *(str(a) for a in args), "--no-progress"])


def test_final_eval_runs_thirty_episodes_per_goal_capped_with_its_own_seed(tiny_run: Path) -> None:
    assert probe(tiny_run) == 0
    rows = read_csv(tiny_run / "probes" / "final_eval.csv")
    assert list(rows[0]) == list(COLUMNS) and COLUMNS[:len(EVAL_COLUMNS)] == EVAL_COLUMNS
    assert {r["step"] for r in rows} == {"1024"}  # the last checkpoint by default
    n = {r["goal"]: int(r["n_episodes"]) for r in rows}
    # 90 requested, rounded up to 12 lanes of 8; a third per goal; goal 2 is held out.
    assert n == {"0": 32, "1": 32, "2": 32, "train": 64, "held_out": 32, "all": 96}
    for r in rows:
        assert int(r["episode_limit"]) == 32 == int(r["tight_limit"])  # the tight 500, capped at the run's 32
        assert r["success_rate"] == r["success_tight"]  # the cap is the tight limit
        assert int(r["seed"]) == final_eval_seed(3) == eval_seed(3) + FINAL_EVAL_SEED_SHIFT != eval_seed(3)
        low, high = clopper_pearson(float(r["success_rate"]), int(r["n_episodes"]))
        assert (float(r["success_ci_low"]), float(r["success_ci_high"])) == (low, high)


def test_final_eval_is_the_trainers_evaluation_of_the_checkpoint_and_repeats(tiny_run: Path) -> None:
    assert probe(tiny_run, "--checkpoints", "512,1024", "--episodes-per-goal", 4) == 0
    first = (tiny_run / "probes" / "final_eval.csv").read_bytes()
    rows = read_csv(tiny_run / "probes" / "final_eval.csv")
    assert {r["step"] for r in rows} == {"512", "1024"} and {r["n_episodes"] for r in rows if r["goal"] == "all"} \
        == {"12"}
    # The same rows from the trainer's HeldOutEvaluator, built by hand on the loaded checkpoint.
    run = load_run(tiny_run)
    evaluator = evaluator_for(run, episodes_per_goal=4)
    try:
        expect = evaluator.measure(1024, ModelActor(run.load_model(1024), evaluator.deterministic))
    finally:
        evaluator.close()
    got = [r for r in rows if r["step"] == "1024"]
    assert [{k: str(v) for k, v in e.items()} for e in expect] == [{k: r[k] for k in EVAL_COLUMNS} for r in got]
    assert probe(tiny_run, "--checkpoints", "512,1024", "--episodes-per-goal", 4) == 0
    assert (tiny_run / "probes" / "final_eval.csv").read_bytes() == first  # seeded: the same file again


@pytest.mark.parametrize("args, message", [
    (["--episodes-per-goal", "0"], "--episodes-per-goal"),
    (["--episode-limit", "-5"], "--episode-limit"),
    (["--seed", "4"], "unrecognized arguments: --seed"),  # the seed is the run's: not an option
])
def test_bad_final_eval_options_are_one_line_exit_2(tiny_run: Path, capsys: pytest.CaptureFixture[str],
                                                    args: list[str], message: str) -> None:
    before = sorted(p.name for p in (tiny_run / "probes").glob("*")) if (tiny_run / "probes").exists() else []
    try:
        code = probe(tiny_run, *args)
    except SystemExit as exc:  # argparse's own errors exit; tolman's return 2
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert message in err[-1] and "Traceback" not in "\n".join(err)
    after = sorted(p.name for p in (tiny_run / "probes").glob("*")) if (tiny_run / "probes").exists() else []
    assert after == before


def test_final_eval_is_a_sweep_probe_checked_at_the_final_step(tiny_run: Path, tmp_path: Path) -> None:
    assert parse_probes("sharpness,final-eval") == ("sharpness", "final-eval")
    assert SWEEP_PROBES["final-eval"] == "final_eval.csv"
    manifest = json.loads((tiny_run / "manifest.json").read_text())
    empty = tmp_path / "run"
    empty.mkdir()
    assert missing_probes(empty, ["final-eval"], manifest) == ["final-eval"]
    (empty / "probes").mkdir()
    with (empty / "probes" / "final_eval.csv").open("w", newline="") as f:
        csv.writer(f).writerows([["step", "goal"], [512, "all"]])
    assert missing_probes(empty, ["final-eval"], manifest) == ["final-eval"]  # only an earlier checkpoint's
    assert probe(tiny_run) == 0
    assert missing_probes(tiny_run, ["final-eval"], manifest) == []


def write_final_eval(run: Path, step: int, goal: str, successes: int, n: int) -> None:
    (run / "probes").mkdir(exist_ok=True)
    low, high = clopper_pearson(successes / n, n)
    with (run / "probes" / "final_eval.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerow({"step": step, "split": "eval", "goal": goal, "success_rate": round(successes / n, 6),
                    "n_episodes": n, "episode_limit": 500, "success_ci_low": low, "success_ci_high": high})


def test_leaderboard_reads_the_final_evaluation_of_the_primary_goal_at_the_final_step(tmp_path: Path) -> None:
    for seed, k in enumerate((30, 24, 12, 6)):
        run = fake_run(tmp_path / "runs", "dense", seed, [0.0, 0.5], steps=100)
        write_final_eval(run, 100, "held_out", k, 32)
    stale = fake_run(tmp_path / "runs", "sparse", 0, [0.0, 0.5], steps=100)
    write_final_eval(stale, 50, "held_out", 32, 32)  # an earlier checkpoint's: not the run's final figure
    other = fake_run(tmp_path / "runs", "sparse", 1, [0.0, 0.5], steps=100)
    write_final_eval(other, 100, "train", 32, 32)  # another goal group than the run is judged on
    fake_run(tmp_path / "runs", "sparse", 2, [0.0, 0.5], steps=100)  # never probed
    runs, _ = collect([tmp_path / "runs"])
    by = {(r["schedule"], r["seed"]): r for r in runs}
    dense0 = by[("dense", 0)]
    assert dense0["final_eval_success"] == pytest.approx(30 / 32) and dense0["final_eval_n"] == 32
    assert dense0["final_eval_limit"] == 500
    assert (dense0["final_eval_ci_low"], dense0["final_eval_ci_high"]) == pytest.approx(clopper_pearson(30 / 32, 32))
    for seed in (0, 1, 2):
        assert all(by[("sparse", seed)][c] is None for c in FINAL_EVAL_COLUMNS)
    board = {(r["schedule"], r["metric"]): r for r in build_board(runs, reps=200).rows}
    pooled = board[("dense", "final_eval_success")]
    # IQM of four values: the mean of the middle two (24/32 and 12/32), as for every metric
    assert pooled["n_runs"] == 4 and pooled["iqm"] == pytest.approx((24 + 12) / 64)
    assert ("sparse", "final_eval_success") not in board  # no run of it has one: no row made up
