"""Layouts as data: every shipped layout parses, malformed ones are rejected with the source and line, and the
layout hash identifies a layout (stable, content-based, and reported in ``info``)."""

from __future__ import annotations

import inspect
import re
from importlib import resources

import gymnasium as gym
import pytest
from conftest import BUILTIN_IDS, SMALL

from tolman.gallery import env_class
from tolman.layout import GOAL_DIGITS, LEGEND, SPAWN, WALL, load_layout, parse_layout
from tolman.registry import env_ids, get_spec

#: Changing a shipped layout changes its hash, and so the meaning of every result on it: bump the env version.
GOLDEN_HASHES = {"cross": "3e58c2a0a5f0fa75", "playroom": "f10fcc68ff3778fa", "room": "afb18805c1fccb9b",
                 "detour": "3e90224cf2b225c0", "latent": "ca0742e696af70de", "shortcut": "8c833b76031ab78b",
                 "fourobjects": "2b1d6973ca767e11", "fourobjects3": "e14523ece8504be6"}


def layout_source(env_id: str) -> str:
    """The layout an id builds: its registered ``layout`` kwarg, else its class's default, else (a class that picks
    its layout from another kwarg, as FourObjects from ``level``) the one a built env loaded."""
    spec = get_spec(env_id)
    default = spec.kwargs.get("layout", inspect.signature(env_class(env_id)).parameters["layout"].default)
    if default is not None:
        return default
    env = gym.make(env_id, **SMALL)
    try:
        return env.unwrapped.layout.name.removesuffix(".txt")
    finally:
        env.close()


def _shipped() -> list[str]:
    folder = resources.files("tolman.mazes").joinpath("layouts")
    return sorted(p.name[: -len(".txt")] for p in folder.iterdir() if p.name.endswith(".txt"))


def test_every_shipped_layout_is_known() -> None:
    assert _shipped() == sorted(GOLDEN_HASHES)
    assert {layout_source(i) for i in BUILTIN_IDS} == set(GOLDEN_HASHES), "every shipped layout is used"


@pytest.mark.parametrize("name", _shipped())
def test_shipped_layout_parses(name: str) -> None:
    lay = load_layout(name)
    assert lay.name == f"{name}.txt"
    assert lay.height >= 3 and all(len(row) == lay.width for row in lay.rows)
    assert all(ch in LEGEND for row in lay.rows for ch in row)
    assert set(lay.rows[0]) == set(lay.rows[-1]) == {WALL}
    assert all(row[0] == row[-1] == WALL for row in lay.rows)
    assert lay.cells(SPAWN)
    assert re.fullmatch(r"[0-9a-f]{16}", lay.hash)
    mask = lay.wall_mask()
    assert mask.shape == (lay.height, lay.width) and mask.sum() == sum(row.count(WALL) for row in lay.rows)
    # Round trip of the documented grid-to-world convention (row 0 is north).
    for r, c in lay.cells(SPAWN + GOAL_DIGITS):
        assert lay.world_to_cell(*lay.cell_center(r, c)) == (r, c)


GOOD = """; a comment line
#####
#S.0#
#####
"""

# (case, text, line of the error or None where no single line is at fault)
BAD = [
    ("unknown character", "; x\n#####\n#S.0#\n#.X.#\n#####\n", 4),
    ("non-rectangular", "#####\n#S.0#\n#..#\n#####\n", 3),
    ("not enclosed: open edge row", "#####\n#S.0#\n##.##\n", 3),
    ("not enclosed: open side", "; x\n\n#####\n#S.0.\n#####\n", 4),
    ("no spawn", "#####\n#..0#\n#####\n", None),
    ("unreachable goal", "#######\n#S.#.0#\n#######\n", 2),
    ("unreachable goal zone", "#######\n#S.#G.#\n#######\n", 2),
    ("too few rows", "#####\n#####\n", None),
]


def test_good_layout_parses() -> None:
    lay = parse_layout(GOOD, source="good.txt")
    assert lay.rows == ("#####", "#S.0#", "#####") and lay.goal_indices() == [0]


@pytest.mark.parametrize(("case", "text", "line"), BAD, ids=[b[0] for b in BAD])
def test_malformed_layout_names_source_and_line(case: str, text: str, line: int | None) -> None:
    with pytest.raises(ValueError) as err:
        parse_layout(text, source="mazes/bad.txt")
    message = str(err.value)
    assert message.startswith("mazes/bad.txt"), message
    if line is not None:
        assert f"line {line}:" in message or f"line {line}," in message, message


def test_malformed_layout_file_is_named(tmp_path) -> None:
    path = tmp_path / "broken.txt"
    path.write_text("#####\n#S.0#\n#.?.#\n#####\n")
    with pytest.raises(ValueError, match=re.escape(f"{path}, line 3")):
        load_layout(path)
    with pytest.raises(ValueError, match="does not exist"):
        load_layout(tmp_path / "missing.txt")
    with pytest.raises(ValueError, match="unknown layout 'nope'"):
        load_layout("nope")


def test_layout_hash_is_stable_and_content_based() -> None:
    hashes = {name: load_layout(name).hash for name in _shipped()}
    assert hashes == GOLDEN_HASHES  # the same in every process and on every machine
    assert len(set(hashes.values())) == len(hashes)
    text = resources.files("tolman.mazes").joinpath("layouts", "cross.txt").read_text()
    assert parse_layout(text, "anywhere.txt").hash == hashes["cross"]  # the source name is not hashed
    assert parse_layout("; new comment\n\n" + text + "\n; trailing\n", "x").hash == hashes["cross"]
    changed = text.replace("#0....C", "#0...#C", 1)
    assert changed != text and parse_layout(changed, "x").hash != hashes["cross"]
    assert parse_layout(text, "x", cell_size=2.0).hash != hashes["cross"]


@pytest.mark.parametrize("env_id", env_ids())
def test_info_layout_hash_matches_the_layout(env_id: str, make_env) -> None:
    env = make_env(env_id, **SMALL)
    source = layout_source(env_id)
    expected = load_layout(source).hash
    assert expected == GOLDEN_HASHES.get(source, expected), "a shipped layout changed: bump the env version"
    walled = getattr(env.unwrapped, "walled_cells", "")  # a variant that closes labelled cells (Shortcut's training)
    if walled:
        expected = load_layout(source).with_walls(walled).hash
    assert env.unwrapped.layout.hash == expected
    _, info = env.reset(seed=0)
    assert info["layout_hash"] == expected
    for a in (0, 1, 2, 0):
        assert env.step(a)[4]["layout_hash"] == expected


def test_a_folder_named_like_a_packaged_layout_does_not_shadow_it(tmp_path, monkeypatch) -> None:
    (tmp_path / "cross").mkdir()
    monkeypatch.chdir(tmp_path)
    assert load_layout("cross").hash == GOLDEN_HASHES["cross"]
    with pytest.raises(ValueError, match="does not exist"):
        load_layout("missing.txt")
