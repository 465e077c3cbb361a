"""A preset's pre-registered analysis (``analysis``, agents/sweep/analysis.py): parsed once and typed when the preset
loads, refused with the key named when malformed, and applied by ``tolman leaderboard --preset``, which refuses a
flag that contradicts it."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_leaderboard import fake_run, read_csv

from tolman.agents.sweep.analysis import Analysis, parse_analysis
from tolman.agents.sweep.grid import load_preset
from tolman.cli import main as cli_main

GRID = """
grid:
  - envs: [{id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}]
    schedules: [sparse, dense, s2d-c1]
    seeds: 0-3
    steps: 100
"""


def write_preset(tmp_path: Path, analysis: str) -> Path:
    path = tmp_path / "registered.yaml"
    path.write_text(GRID + analysis)
    return path


def test_the_analysis_is_parsed_once_into_types(tmp_path: Path) -> None:
    preset = load_preset(str(write_preset(tmp_path, """
analysis:
  learned: success_rate>=0.75
  goal: held_out
  primary: [s2d-c1:sparse, s2d-c1:dense]
  contrasts: dense:sparse
  alpha: 0.01
""")))
    assert preset.analysis == Analysis("success_rate>=0.75", "held_out", (("s2d-c1", "sparse"), ("s2d-c1", "dense")),
                                       (("dense", "sparse"),), 0.01)
    assert preset.analysis.flag(preset.analysis.primary) == "s2d-c1:sparse,s2d-c1:dense"
    assert load_preset("laptop").analysis is None  # a preset without one
    assert parse_analysis({}, "a") == Analysis()  # every key optional, the leaderboard's defaults


@pytest.mark.parametrize("analysis, message", [
    ({"primery": ["s2d-c1:sparse"]}, "unknown keys ['primery']"),
    ({"learned": "wins>=1"}, "learned"),
    ({"primary": ["s2d-c1"]}, "a.primary"),
    ({"primary": [["s2d-c1", "sparse"]]}, "a.primary must be a list of METHOD:BASELINE strings"),
    ({"contrasts": ["s2d-c3:sparse"]}, "a.contrasts names schedules the grid does not run: s2d-c3"),
    ({"alpha": 1.5}, "a.alpha must be a number in (0, 1)"),
    ({"alpha": True}, "a.alpha"),
    ({"goal": ""}, "a.goal"),
    (["s2d-c1:sparse"], "a must be a mapping"),
])
def test_a_malformed_analysis_is_refused_naming_the_key(analysis: object, message: str) -> None:
    with pytest.raises(ValueError) as exc:
        parse_analysis(analysis, "a", schedules=["sparse", "dense", "s2d-c1"])
    assert message in str(exc.value)


def test_a_malformed_analysis_fails_the_sweep_before_any_trial(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    preset = write_preset(tmp_path, "analysis: {primary: [s2d-c9:sparse]}\n")
    assert cli_main(["sweep", "--preset", str(preset), "--out", str(tmp_path / "out"), "--dry-run"]) == 2
    assert "analysis.primary names schedules the grid does not run: s2d-c9" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def runs(root: Path) -> Path:
    for seed in range(4):  # held-out success: s2d-c1 reaches 0.75 at step 50, sparse never, dense at 100
        fake_run(root, "sparse", seed, [0.0, 0.1, 0.2 + 0.01 * seed])
        fake_run(root, "dense", seed, [0.0, 0.5, 0.8 + 0.01 * seed])
        fake_run(root, "s2d-c1", seed, [0.0, 0.8, 0.9 + 0.01 * seed])
    return root


def test_leaderboard_preset_applies_the_registered_analysis(tmp_path: Path) -> None:
    preset = write_preset(tmp_path, """
analysis: {learned: success_rate>=0.75, primary: [s2d-c1:sparse, s2d-c1:dense], contrasts: [dense:sparse]}
""")
    source = runs(tmp_path / "runs")
    by_preset, by_flags = tmp_path / "preset", tmp_path / "flags"
    assert cli_main(["leaderboard", str(source), "-o", str(by_preset / "lb.csv"), "--reps", "200", "--preset",
                     str(preset), "--paired-csv", str(by_preset / "paired.csv"),
                     "--survival-csv", str(by_preset / "ttl.csv")]) == 0
    assert cli_main(["leaderboard", str(source), "-o", str(by_flags / "lb.csv"), "--reps", "200",
                     "--learned", "success_rate>=0.75", "--primary", "s2d-c1:sparse,s2d-c1:dense",
                     "--contrasts", "dense:sparse", "--paired-csv", str(by_flags / "paired.csv"),
                     "--survival-csv", str(by_flags / "ttl.csv")]) == 0
    for name in ("paired.csv", "ttl.csv", "ttl_logrank.csv", "lb.csv"):
        assert (by_preset / name).read_bytes() == (by_flags / name).read_bytes()
    logrank = {(r["method"], r["baseline"]): r for r in read_csv(by_preset / "ttl_logrank.csv")}
    assert set(logrank) == {("s2d-c1", "sparse"), ("s2d-c1", "dense"), ("dense", "sparse")}
    assert {k for k, r in logrank.items() if r["primary"] == "True"} == {("s2d-c1", "sparse"), ("s2d-c1", "dense")}
    assert {r["holm_m"] for r in logrank.values() if r["primary"] == "True"} == {"2"}  # Holm over the primary two
    assert {r["criterion"] for r in logrank.values()} == {"success_rate>=0.75"}


@pytest.mark.parametrize("flags, message", [
    (["--primary", "s2d-c1:dense"], "--primary 's2d-c1:dense' differs from what --preset"),
    (["--learned", "success_tight>=0.5"], "--learned 'success_tight>=0.5' differs"),
])
def test_a_flag_that_contradicts_the_preset_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                      flags: list[str], message: str) -> None:
    preset = write_preset(tmp_path, "analysis: {learned: success_rate>=0.75, primary: [s2d-c1:sparse]}\n")
    source = runs(tmp_path / "runs")
    assert cli_main(["leaderboard", str(source), "-o", str(tmp_path / "out" / "lb.csv"), "--preset", str(preset),
                     *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert message in err[-1] and len(err) == 1
    assert not (tmp_path / "out").exists()
    # the same values as the preset's are not a contradiction
    assert cli_main(["leaderboard", str(source), "-o", str(tmp_path / "ok" / "lb.csv"), "--reps", "100",
                     "--preset", str(preset), "--primary", "s2d-c1:sparse"]) == 0


def test_leaderboard_preset_without_an_analysis_is_one_line_exit_2(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    source = runs(tmp_path / "runs")
    assert cli_main(["leaderboard", str(source), "-o", str(tmp_path / "out" / "lb.csv"), "--preset", "laptop"]) == 2
    assert "declares no 'analysis'" in capsys.readouterr().err
