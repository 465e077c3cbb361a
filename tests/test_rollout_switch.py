"""Shorter rollouts from a step on (agents/learners/rollout_switch.py, SequencePPO, the recipe key, the trainer).

The switch lands at the first rollout boundary >= ``at``, the rollouts after it are the short ones, the landing step
is saved with checkpoints and recorded in the manifest, and a run ends at the first boundary >= its budget on the
short rollouts' grid, uninterrupted or stopped and resumed on either side of the switch.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import pytest
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv
from stop_at import StopAt

from tolman.agents.learners.rollout_switch import RolloutSwitch, budget_with_switch
from tolman.agents.learners.sequence_ppo import SequencePPO
from tolman.agents.train import TrainConfig, train
from tolman.agents.train.recipes import load_recipe
from tolman.testing import FakeMazeEnv

FAKE = "Fake/RolloutSwitchMaze-v0"
if FAKE not in gym.registry:
    gym.register(FAKE, entry_point="tolman.testing:FakeMazeEnv")

CHUNKS = {"sequences": "chunks", "length": 8, "count": 2}
#: Rollouts of 2 envs x 32 = 64 steps, then 2 x 16 = 32 from the first boundary >= 300 (320).
RECIPE = """
"*":
  policy: MlpLstmPolicy
  n_steps: 32
  minibatch: {sequences: chunks, length: 8, count: 2}
  n_epochs: 1
  gamma: 0.9
  policy_kwargs: {lstm_hidden_size: 8, net_arch: []}
  eval: {episodes: 2}
  rollout_switch: {at: 300, n_steps: 16}
"""


pytestmark = pytest.mark.usefixtures("one_torch_thread")


class RolloutSizes(BaseCallback):
    """The env steps of every rollout, from its start to its end."""

    def __init__(self) -> None:
        super().__init__()
        self.sizes: list[int] = []
        self._start = 0

    def _on_rollout_start(self) -> None:
        self._start = self.model.num_timesteps

    def _on_rollout_end(self) -> None:
        self.sizes.append(self.model.num_timesteps - self._start)

    def _on_step(self) -> bool:
        return True


def _venv() -> DummyVecEnv:
    venv = DummyVecEnv([lambda: FakeMazeEnv(episode_length=(3, 9)) for _ in range(2)])
    venv.seed(0)
    return venv


def _model(**kwargs: Any) -> SequencePPO:
    return SequencePPO("MlpLstmPolicy", _venv(), n_steps=16, n_epochs=1, seed=0, device="cpu", minibatch=CHUNKS,
                       policy_kwargs={"lstm_hidden_size": 8, "net_arch": []}, **kwargs)


# ------------------------------------------------------------------------------------------------------ the value


def test_parse_and_budget() -> None:
    switch = RolloutSwitch.parse({"at": 50_000, "n_steps": 32}, base_n_steps=64)
    assert switch == RolloutSwitch(50_000, 32) and switch.to_dict() == {"at": 50_000, "n_steps": 32}
    assert switch.landing_step(512) == 50_176  # the first 512-step boundary >= 50,000
    assert switch.landing_step(500) == 50_000
    # Budget 150,100 with 8 envs: 512-step rollouts end at 150,528; after the switch 256-step ones end at 150,272.
    assert budget_with_switch(150_100, 512, None, 8) == 150_528
    assert budget_with_switch(150_100, 512, switch, 8) == 150_272
    # A switch that lands at or after the budget changes nothing.
    assert budget_with_switch(50_000, 512, switch, 8) == budget_with_switch(50_000, 512, None, 8) == 50_176


@pytest.mark.parametrize(("value", "match"), [
    ({"at": 100}, "exactly the keys at and n_steps"),
    ({"at": 100, "n_steps": 8, "when": 1}, "exactly the keys at and n_steps"),
    ("50k", "exactly the keys at and n_steps"),
    ({"at": 0, "n_steps": 8}, r"rollout_switch\.at"),
    ({"at": True, "n_steps": 8}, r"rollout_switch\.at"),
    ({"at": 100, "n_steps": 2.5}, r"rollout_switch\.n_steps"),
    ({"at": 100, "n_steps": 12}, "divide it"),  # 16 % 12 != 0: later boundaries would leave the budget's grid
    ({"at": 100, "n_steps": 16}, "smaller than the section's n_steps"),
])
def test_bad_values_name_the_key(value: Any, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RolloutSwitch.parse(value, base_n_steps=16)


# ------------------------------------------------------------------------------------------------------ the learner


def test_rollouts_shorten_at_the_first_boundary_at_or_after_at() -> None:
    model = _model(rollout_switch={"at": 50, "n_steps": 8})
    sizes = RolloutSizes()
    model.learn(32 * 3 + 16 * 2, callback=sizes)
    # 32-step rollouts (16 x 2 envs) until the boundary at 64 >= 50, then 16-step ones.
    assert sizes.sizes == [32, 32, 16, 16, 16, 16]
    assert model.rollout_switched_at == 64 and model.n_steps == 8
    assert model.rollout_buffer.buffer_size == 8 and model.rollout_buffer.sampler.n_steps == 8


def test_the_switch_survives_save_and_load(tmp_path: Path) -> None:
    before = _model(rollout_switch={"at": 100, "n_steps": 8})
    before.learn(64)  # two long rollouts: not switched yet
    before.save(tmp_path / "before.zip")
    resumed = SequencePPO.load(tmp_path / "before.zip", env=_venv(), device="cpu")
    assert resumed.rollout_switched_at is None and resumed.n_steps == 16
    sizes = RolloutSizes()
    resumed.learn(64, callback=sizes, reset_num_timesteps=False)
    assert sizes.sizes == [32, 32] and resumed.rollout_switched_at == 128  # switched after the update at 128
    resumed.save(tmp_path / "after.zip")
    again = SequencePPO.load(tmp_path / "after.zip", env=_venv(), device="cpu")
    assert (again.n_steps, again.rollout_switched_at, again.rollout_buffer.buffer_size) == (8, 128, 8)


def test_without_a_switch_nothing_changes() -> None:
    model = _model()
    sizes = RolloutSizes()
    model.learn(96, callback=sizes)
    assert sizes.sizes == [32, 32, 32] and model.rollout_switched_at is None and model.rollout_switch is None


# ------------------------------------------------------------------------------------------------------ the recipe


def _recipe(tmp_path: Path, text: str = RECIPE) -> str:
    path = tmp_path / "switch.yaml"
    path.write_text(text)
    return str(path)


def test_recipe_key(tmp_path: Path) -> None:
    recipe = load_recipe(_recipe(tmp_path), FAKE)
    assert recipe.rollout_switch == {"at": 300, "n_steps": 16}
    assert recipe.to_dict()["rollout_switch"] == {"at": 300, "n_steps": 16}
    assert recipe.learner_kwargs(2)["rollout_switch"] == {"at": 300, "n_steps": 16}
    assert recipe.budget_timesteps(980, 2) == 992  # 32-step rollouts after 320: not 64-step ones' 1,024
    assert recipe.budget_timesteps(300, 2) == 320  # the switch lands at the budget: 64-step rollouts throughout
    assert "rollout_switch" not in load_recipe("default", "Tolman/RoomSeen-v0").learner_kwargs(8)


@pytest.mark.parametrize(("edit", "match"), [
    (("  minibatch: {sequences: chunks, length: 8, count: 2}\n", "  batch_size: 64\n"), "needs minibatch"),
    (("n_steps: 16}", "n_steps: 3}"), "divide it"),
    # 2 envs x 4 steps in chunks of 4: 2 chunks cannot fill 4 minibatches; caught at load, not at the switch.
    (("count: 2}", "count: 4}"), r"minibatch\.count"),
])
def test_bad_recipe_rejected_before_training(tmp_path: Path, edit: tuple[str, str], match: str) -> None:
    text = RECIPE.replace(*edit)
    if "count: 4" in text:
        text = text.replace("n_steps: 16}", "n_steps: 4}").replace("length: 8", "length: 4")
    with pytest.raises(ValueError, match=match):
        load_recipe(_recipe(tmp_path, text), FAKE).learner_kwargs(2)


# ------------------------------------------------------------------------------------------------------ the trainer


def _config(out: Path, recipe: str, **overrides: Any) -> TrainConfig:
    base: dict[str, Any] = dict(env_id=FAKE, schedule="sparse", steps=980, out=out, recipe=recipe, n_envs=2,
                                vec_env="dummy", checkpoint_every=64, eval_every=512,
                                env_kwargs={"episode_length": 25}, progress=False)
    return TrainConfig(**{**base, **overrides})


def _n_steps_logged(run_dir: Path) -> list[int]:
    with open(run_dir / "progress.csv", newline="") as f:
        return [int(float(r["train/n_steps"])) for r in csv.DictReader(f) if r.get("train/n_steps")]


def test_trainer_ends_on_the_short_grid_and_records_the_switch(tmp_path: Path) -> None:
    recipe = _recipe(tmp_path)
    whole = train(_config(tmp_path / "whole", recipe))
    m = json.loads((tmp_path / "whole" / "manifest.json").read_text())
    assert whole.status == "complete" and whole.num_timesteps == 992
    assert (m["rollout"], m["budget_timesteps"], m["num_timesteps"], m["rollout_switched_at"]) == (64, 992, 992, 320)
    logged = _n_steps_logged(tmp_path / "whole")
    assert logged and logged[0] == 32 and logged[-1] == 16

    out = tmp_path / "stopped"
    for i, at in enumerate((130, 400)):  # once before the switch, once after it
        stopped = train(_config(out, recipe, resume=i > 0), callbacks=[StopAt(at)])
        assert stopped.status == "interrupted"
    assert json.loads((out / "manifest.json").read_text())["rollout_switched_at"] == 320
    final = train(_config(out, recipe, resume=True))
    m = json.loads((out / "manifest.json").read_text())
    assert final.status == "complete" and final.num_timesteps == 992
    assert (m["budget_timesteps"], m["rollout_switched_at"]) == (992, 320)
    assert [s["start_step"] for s in m["sessions"]] == [0, 192, 416]
