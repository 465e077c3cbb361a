"""The tuning scripts whose figures results/tuning-maze quotes: scripts/paired_recipes.py and scripts/transfer_gap.py,
on synthetic RUN_DIRs with known answers."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path
from types import ModuleType

import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def _script(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def room_run(root: Path, schedule: str, seed: int, held_out: float, training: list[float] | None = None,
             status: str = "complete") -> Path:
    """A room RUN_DIR: final held-out ``success_rate`` and the ``rollout/success_rate`` column of progress.csv."""
    run = root / f"Tolman-RoomSeen-v0__default__{schedule}__s{seed}"
    run.mkdir(parents=True)
    manifest = {"run_name": run.name, "status": status, "seed": seed, "steps": 100,
                "schedule": {"spec": schedule, "name": schedule}}
    (run / "manifest.json").write_text(json.dumps(manifest))
    with (run / "eval.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", "split", "goal", "success_rate", "n_episodes"])
        w.writerow([0, "unseen", "all", 0.1, 40])
        w.writerow([100, "unseen", "all", held_out, 40])
    with (run / "progress.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time/total_timesteps", "rollout/success_rate"])
        for i, value in enumerate(training or [0.5]):
            w.writerow([i * 10, value])
        w.writerow([999, ""])  # an update row without a rollout figure
    return run


def test_paired_recipes_known_difference(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    paired = _script("paired_recipes")
    for seed in range(6):
        room_run(tmp_path / "base", "dense", seed, 0.4 + 0.02 * seed)
        room_run(tmp_path / "cand", "dense", seed, 0.5 + 0.02 * seed)  # +0.1 at every seed
    room_run(tmp_path / "cand", "dense", 7, 0.9)  # no baseline run at seed 7: not a pair
    room_run(tmp_path / "base", "sparse", 0, 0.5)  # nor a schedule only one side has
    room_run(tmp_path / "cand", "dense", 8, 0.0, status="interrupted")  # nor an incomplete run
    assert paired.main(["--candidate", str(tmp_path / "cand"), "--baseline", str(tmp_path / "base")]) == 0
    summary = capsys.readouterr().out.strip().splitlines()[-1]
    # every pair +0.1: the CI collapses onto it; 6 pairs all up: exact sign-flip p = 2 / 2^6
    assert summary == ("dense: 6 pairs, 6 up, 0 down, mean difference +0.100 [+0.100, +0.100], "
                       "sign-flip p 0.031")


def test_paired_recipes_refuses_a_guess(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    paired = _script("paired_recipes")
    room_run(tmp_path / "a" / "one", "dense", 0, 0.5)
    room_run(tmp_path / "a" / "two", "dense", 0, 0.6)
    room_run(tmp_path / "b", "dense", 0, 0.5)
    assert paired.main(["--candidate", str(tmp_path / "a"), "--baseline", str(tmp_path / "b")]) == 2
    assert "two complete runs of schedule dense, seed 0" in capsys.readouterr().err
    assert paired.main(["--candidate", str(tmp_path / "b"), "--baseline", str(tmp_path / "nowhere")]) == 2


def test_transfer_gap_known_means(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    gap = _script("transfer_gap")
    room_run(tmp_path, "dense", 0, 0.5, training=[0.0, 0.6, 0.6])  # last two rows: 0.6, gap -0.1
    room_run(tmp_path, "dense", 1, 0.4, training=[0.7])  # gap -0.3
    room_run(tmp_path, "sparse", 0, 0.6, training=[0.6, 0.6])  # gap 0
    assert gap.main([str(tmp_path), "--rows", "2"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[-2] == "dense: 2 runs, training 0.650, held-out 0.450, gap -0.200 (SE 0.100)"
    assert lines[-1].startswith("sparse: 1 runs, training 0.600, held-out 0.600, gap +0.000")
    assert gap.main([str(tmp_path), "--rows", "0"]) == 2
