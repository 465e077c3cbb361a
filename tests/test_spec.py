"""One spec per maze: registration rules, the user maze of the README, and every reader of the spec (transition
points, held-out splits, recipe sections, the trainer via ``module:Id``)."""

from __future__ import annotations

import inspect
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest
from conftest import ENV_IDS, USER_DIR, USER_ID, USER_MODULE

import tolman
from tolman import EvalSplit, TransitionBudget
from tolman.agents.train.envs import check_env_id, eval_split_for
from tolman.agents.train.recipes import load_recipe
from tolman.agents.train.transition_points import resolve_c_points
from tolman.gallery import env_class
from tolman.registry import BUILTIN_SPECS, check_ids, env_constructor, get_spec, specs

CROSS = "tolman.mazes.cross_maze:CrossMazeEnv"


def _arguments_section(doc: str) -> str:
    return doc.split("## Arguments", 1)[1].split("## ", 1)[0]


@pytest.mark.parametrize("cls", sorted({env_class(i) for i in ENV_IDS}, key=lambda c: c.__name__),
                         ids=lambda c: c.__name__)
def test_docstring_arguments_name_every_constructor_kwarg(cls: type) -> None:
    section = _arguments_section(inspect.cleandoc(cls.__doc__ or ""))
    named = set(re.findall(r"``(\w+)``", section))
    kwargs = [p for p in inspect.signature(cls.__init__).parameters if p != "self"]
    missing = [k for k in kwargs if k not in named]
    assert kwargs and not missing, f"{cls.__name__} docstring's Arguments lacks {missing}"


def test_duplicate_id_is_rejected() -> None:
    with pytest.raises(ValueError, match="'Tolman/CrossMaze-v0' is already registered"):
        tolman.register("Tolman/CrossMaze-v0", CROSS, max_episode_steps=10, eval_split=EvalSplit.training_env())
    with pytest.raises(ValueError, match="already registered"):
        tolman.register(USER_ID, CROSS, max_episode_steps=10, eval_split=EvalSplit.training_env())


def test_eval_split_naming_an_unknown_id_is_rejected_and_registers_nothing() -> None:
    with pytest.raises(ValueError, match=r"Test/Orphan-v0: eval_split names unknown env id 'Test/Nowhere-v0'"):
        tolman.register("Test/Orphan-v0", CROSS, max_episode_steps=10, eval_split=EvalSplit("Test/Nowhere-v0"))
    assert "Test/Orphan-v0" not in gym.registry and get_spec("Test/Orphan-v0") is None


def test_layout_without_spawn_is_rejected_naming_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "nospawn.txt"
    bad.write_text("#####\n#0.1#\n#.2.#\n#####\n")
    with pytest.raises(ValueError, match=r"nospawn\.txt: the layout has no spawn cell"):
        tolman.register("Test/NoSpawn-v0", CROSS, max_episode_steps=10, kwargs={"layout": str(bad)},
                        eval_split=EvalSplit.training_env())
    assert "Test/NoSpawn-v0" not in gym.registry
    typo = tmp_path / "typo.txt"
    typo.write_text("#####\n#0S1#\n#.X.#\n#####\n")
    with pytest.raises(ValueError, match=r"typo\.txt, line 3, column 3: unknown layout character 'X'"):
        gym.make("Tolman/CrossMaze-v0", layout=str(typo))


@pytest.mark.parametrize(("field", "value", "match"), [
    ("max_episode_steps", 0, "max_episode_steps must be a positive int"),
    ("entry_point", "no_colon", "entry_point must look like"),
    ("family", "*", "family must be a non-empty name"),
    ("eval_split", None, "eval_split must be an EvalSplit"),
])
def test_invalid_spec_fields(field: str, value: object, match: str) -> None:
    kwargs = {"max_episode_steps": 10, "eval_split": EvalSplit.training_env(), "entry_point": CROSS, field: value}
    with pytest.raises(ValueError, match=match):
        tolman.register("Test/Bad-v0", **kwargs)


def test_budget_must_be_increasing() -> None:
    with pytest.raises(ValueError, match="0 < C1 < C2 < C3 < total_steps"):
        TransitionBudget(100, (10, 5, 20))


def test_the_user_maze_is_registered_from_outside_the_package() -> None:
    spec = get_spec(USER_ID)
    # after every built-in id; other tests may register mazes of their own later, so not necessarily the last one
    assert specs().index(spec) >= len(BUILTIN_SPECS) and spec.family == "maze" and spec.budget is None
    assert Path(spec.kwargs["layout"]).parent == USER_DIR
    assert not Path(spec.kwargs["layout"]).is_relative_to(Path(tolman.__file__).parent.parent)
    env = gym.make(f"{USER_MODULE}:{USER_ID}", obs_width=16, obs_height=16)
    try:
        _, info = env.reset(seed=0)
        assert env.spec.max_episode_steps == 500 and info["goal_index"] in (0, 1)
        assert env.unwrapped.layout.hash == info["layout_hash"]
    finally:
        env.close()


def test_module_id_form_is_resolved_everywhere() -> None:
    assert check_env_id(f"{USER_MODULE}:{USER_ID}") == USER_ID
    assert check_ids([f"{USER_MODULE}:{USER_ID}", "Tolman/RoomSeen-v0"]) == [USER_ID, "Tolman/RoomSeen-v0"]
    with pytest.raises(ValueError, match="cannot import module 'no_such_module_xyz'"):
        check_env_id("no_such_module_xyz:User/MyMaze-v0")
    with pytest.raises(ValueError, match="--ids: unknown env id"):
        check_ids(["Nope/Nope-v0"])


def test_env_constructor_reads_any_gymnasium_entry_point_without_building_an_env() -> None:
    from tolman.mazes.cross_maze import CrossMazeEnv

    assert env_constructor("Tolman/CrossMaze-v0") is CrossMazeEnv is env_class("Tolman/CrossMaze-v0")
    assert env_constructor(f"{USER_MODULE}:{USER_ID}") is env_class(USER_ID)
    assert env_constructor("CartPole-v1").__name__ == "CartPoleEnv"  # not a tolman id: still readable
    with pytest.raises(ValueError, match="'CartPole-v1' is not registered with tolman"):
        env_class("CartPole-v1")
    with pytest.raises(ValueError, match="'Nope/Nope-v0' is not registered with Gymnasium"):
        env_constructor("Nope/Nope-v0")


def test_transition_points_come_from_the_spec() -> None:
    assert resolve_c_points("Tolman/CrossMaze-v0", 100_000) == (10_000, 20_000, 30_000)
    assert resolve_c_points("Tolman/RoomSeen-v0", 100_000) == (5_000, 10_000, 25_000)
    # No paper budget: C1-C3 are 10/20/30 % of the run.
    assert resolve_c_points(USER_ID, 50_000) == (5_000, 10_000, 15_000)


def test_eval_splits_come_from_the_spec() -> None:
    room = eval_split_for("Tolman/RoomSeen-v0")
    assert (room.env_id, room.split, room.kwargs) == ("Tolman/RoomUnseen-v0", "unseen", {})
    user = eval_split_for(f"{USER_MODULE}:{USER_ID}")
    assert (user.env_id, user.split, user.kwargs, user.per_goal) == (USER_ID, "eval", {"split": "eval"}, True)
    # Ids without a spec (plain gymnasium registrations) are evaluated on themselves, labelled "train".
    assert eval_split_for("CartPole-v1").split == "train"
    assert EvalSplit.training_env().on_training_env


@pytest.mark.parametrize("recipe", ["default", "paper"])
def test_recipe_sections_by_family_with_fallback(recipe: str, tmp_path: Path) -> None:
    assert load_recipe(recipe, "Tolman/CrossMaze-v0").section == "maze"
    assert load_recipe(recipe, "Tolman/RoomUnseen-v0").section == "room"
    assert load_recipe(recipe, USER_ID).section == "maze"
    assert load_recipe(recipe, "Some/Other-v0").section == "*"  # every built-in recipe file has a fallback
    own = tmp_path / "own.yaml"
    own.write_text("Tolman/Playroom-v0: {policy: CnnLstmPolicy, n_steps: 64}\nmaze: {policy: CnnLstmPolicy}\n")
    assert load_recipe(str(own), "Tolman/Playroom-v0").section == "Tolman/Playroom-v0"  # an id beats its family
    assert load_recipe(str(own), "Tolman/CrossMaze-v0").section == "maze"
    with pytest.raises(ValueError, match="has no section for 'Tolman/RoomSeen-v0', its family or '\\*'"):
        load_recipe(str(own), "Tolman/RoomSeen-v0")


def test_tolman_train_on_the_user_maze(tmp_path: Path) -> None:
    """The README recipe end to end: a module outside the package, on PYTHONPATH, trained by ``module:Id``."""
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(USER_DIR), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(
        [sys.executable, "-m", "tolman.cli", "train", "--env", f"{USER_MODULE}:{USER_ID}", "--steps", "2048",
         "--n-envs", "2", "--schedule", "s2d-c1", "--eval-every", "0", "--eval-episodes", "3",
         "--env-kwargs", json.dumps({"obs_width": 24, "obs_height": 16}), "--out", str(out)],
        capture_output=True, text=True, timeout=600, env=env, cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["num_timesteps"] >= 2048
    assert manifest["recipe"]["section"] == "maze"
    assert manifest["schedule"]["switch_steps"] == [205]  # 10 % of 2048, no paper budget
    assert manifest["eval_env"]["id"] == USER_ID and manifest["eval_env"]["split"] == "eval"
    assert list((out / "checkpoints").glob("step_*.zip"))
    rows = (out / "eval.csv").read_text().splitlines()
    assert len(rows) > 1 and {"0", "1", "2"} <= {r.split(",")[2] for r in rows[1:]}


def test_the_evaluator_is_told_the_held_out_goal_not_left_to_ask_the_env() -> None:
    """The split resolves the held-out goal from the run's kwargs and the env's default (before: the evaluator
    read it back from a live env with ``get_attr`` and turned any error into None)."""
    cross = eval_split_for("Tolman/CrossMaze-v0")
    assert cross.held_out_kwarg == "held_out_goal"
    assert cross.held_out_goal("Tolman/CrossMaze-v0", {}) == 2
    assert cross.held_out_goal("Tolman/CrossMaze-v0", {"held_out_goal": 0, "obs_width": 32}) == 0
    assert eval_split_for("Tolman/RoomSeen-v0").held_out_goal("Tolman/RoomSeen-v0", {}) is None
