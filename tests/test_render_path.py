"""The render-path alternatives of ``tolman bench render``: which keep the env's pixels, and the bench's CLI."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from tolman.cli import main
from tolman.geometry import MeshData
from tolman.render_bench import measure_render, split_quads, upright_first, view_matrix
from tolman.world import pb


@pytest.mark.parametrize(("env_id", "size", "identical"), [
    ("Tolman/CrossMaze-v0", (114, 64), True), ("Tolman/Playroom-v0", (114, 64), False),
    ("Tolman/RoomSeen-v0", (42, 42), False),
])
def test_which_alternatives_keep_the_pixels(env_id: str, size: tuple[int, int], identical: bool) -> None:
    """Walls drawn first, and the view matrix built in Python, keep every frame (RGBA and depth) of a random walk
    in the cross maze but not in the rooms (depth ties at wall/floor edges; float32 vs float64 rounding of the
    view matrix): neither is adopted, since neither is measurably faster either (docs/render.md)."""
    rows = {r.alternative: r for r in measure_render(env_id, size, n_poses=120, repeats=2,
                                                     alternatives=("order:walls_first", "python:numpy_view"))}
    assert rows["order:walls_first"].pixel_identical is identical
    assert rows["python:numpy_view"].pixel_identical is identical


def test_pixel_check_can_fail() -> None:
    """Negative control: front-to-back sorted copies change a few pixels at depth ties, and the check sees it."""
    rows = {r.alternative: r for r in measure_render("Tolman/CrossMaze-v0", (114, 64), n_poses=120, repeats=2,
                                                     alternatives=("order:sorted8", "tess:split2"))}
    assert rows["order:sorted8"].pixel_identical is False
    assert rows["tess:split2"].pixel_identical is False


def test_view_matrix_matches_pybullet() -> None:
    for eye, yaw in [((1.0, 2.0, 0.5), 0.3), ((7.25, -3.5, 1.2), -2.9), ((0.0, 0.0, 0.0), math.pi / 2)]:
        target = (eye[0] + math.cos(yaw), eye[1] + math.sin(yaw), eye[2])
        assert view_matrix(eye, yaw) == pytest.approx(list(pb.computeViewMatrix(eye, target, (0, 0, 1))), abs=1e-6)


def test_mesh_rewrites_keep_the_geometry() -> None:
    m = MeshData()
    m.quad([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], (0.0, 0.0, 1.0), (0.0, 0.0, 0.5, 0.5))
    m.quad([(0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1)], (0.0, -1.0, 0.0), (0.5, 0.5, 1.0, 1.0))
    first = upright_first(m)
    assert sorted(first.indices) == sorted(m.indices) and first.vertices == m.vertices
    assert all(first.normals[i][2] < 0.5 for i in first.indices[:6])  # the wall's two triangles come first
    split = split_quads(m)
    assert len(split.indices) == 4 * len(m.indices)
    assert {tuple(v) for v in split.vertices} >= {tuple(v) for v in m.vertices}


def test_bench_render_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sub" / "render.csv"
    assert main(["bench", "render", "--obs", "16x16", "--poses", "8", "--repeats", "2",
                 "--alternatives", "control:baseline", "profile:1x1", "order:walls_first", "--csv", str(out)]) == 0
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["env_id", "obs", "alternative", "poses", "repeats", "us_per_frame", "frames_per_s",
                             "speedup", "pixel_identical"]
    assert [r["alternative"] for r in rows] == ["baseline", "control:baseline", "profile:1x1", "order:walls_first"]
    assert all(float(r["speedup"]) > 0 and float(r["frames_per_s"]) > 0 for r in rows)
    assert rows[0]["obs"] == "16x16" and rows[3]["pixel_identical"] == "True"
    assert "order:walls_first" in capsys.readouterr().out


@pytest.mark.parametrize(("argv", "flag"), [
    (["--poses", "0"], "--poses"),
    (["--repeats", "1"], "--repeats"),
    (["--obs", "16"], "--obs"),
    (["--alternatives", "bogus"], "--alternatives"),
    (["--ids", "Nope-v0"], "--ids"),
])
def test_bench_render_bad_input(argv: list[str], flag: str, tmp_path: Path,
                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "render", *argv, "--csv", str(tmp_path / "r.csv")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and flag in err
