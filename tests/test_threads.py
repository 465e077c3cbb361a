"""Torch threads per phase (agents/threads.py): what runs during rollouts and updates is what the manifest gets."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import torch
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import DummyVecEnv

from tolman.agents.envs import cpu_count
from tolman.agents.recipes import load_recipe
from tolman.agents.sequence_ppo import SequencePPO
from tolman.agents.threads import ThreadSwitch, resolve_threads
from tolman.testing import FakeMazeEnv


class _RolloutThreads(BaseCallback):
    """Records torch's thread count at every env step of a rollout."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: set[int] = set()

    def _on_step(self) -> bool:
        self.seen.add(torch.get_num_threads())
        return True


def _learn_observing(model: Any, switch: ThreadSwitch, rollouts: int = 3) -> tuple[set[int], set[int]]:
    """Threads seen during rollout steps and inside ``train()``, over ``rollouts`` rollouts and updates."""
    update_seen: set[int] = set()
    train = model.train

    def observed_train() -> None:
        update_seen.add(torch.get_num_threads())
        train()

    model.train = observed_train
    probe = _RolloutThreads()
    model.learn(rollouts * model.n_steps * model.n_envs, callback=CallbackList([switch, probe]))
    return probe.seen, update_seen


@pytest.mark.parametrize("cls", [RecurrentPPO, SequencePPO], ids=["stock", "sequences"])
def test_threads_during_rollouts_and_updates_are_what_is_reported(cls: type) -> None:
    kwargs = ({"minibatch": {"sequences": "envs", "count": 2}} if cls is SequencePPO else {"batch_size": 16})
    venv = DummyVecEnv([lambda: FakeMazeEnv(episode_length=(3, 9)) for _ in range(2)])
    model = cls("MlpLstmPolicy", venv, n_steps=8, n_epochs=1, seed=0, device="cpu",
                policy_kwargs={"lstm_hidden_size": 8}, **kwargs)
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(3)  # neither phase's count: the switch must set both
        switch = ThreadSwitch(rollout_threads=1, update_threads=2)
        rollout_seen, update_seen = _learn_observing(model, switch)
        assert rollout_seen == {switch.used["rollout_threads"]} == {1}
        assert update_seen == {switch.used["update_threads"]} == {2}
        assert switch.used == {"rollout_threads": 1, "update_threads": 2}
        assert torch.get_num_threads() == 3  # learn() hands back the count it found
    finally:
        torch.set_num_threads(before)


def test_all_cores_is_the_affinity_mask() -> None:
    assert resolve_threads("all") == cpu_count() == ThreadSwitch().used["update_threads"]
    assert ThreadSwitch().used["rollout_threads"] == 1
    assert resolve_threads(3) == 3


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "two"])
def test_bad_thread_counts_rejected(bad: Any) -> None:
    with pytest.raises(ValueError, match="update_threads"):
        ThreadSwitch(update_threads=bad)
    with pytest.raises(ValueError, match="rollout_threads"):
        ThreadSwitch(rollout_threads=bad)


def _recipe(tmp_path: Path, extra: str) -> Path:
    path = tmp_path / "r.yaml"
    path.write_text(f'"*": {{policy: MlpLstmPolicy, {extra}}}\n')
    return path


def test_recipe_threads_key(tmp_path: Path) -> None:
    default = load_recipe("default", "Tolman/RoomSeen-v0")
    assert default.threads == {"rollout": 1, "update": "all"}
    assert default.torch_threads() == {"rollout_threads": 1, "update_threads": cpu_count()}
    assert default.to_dict()["threads"] == {"rollout": 1, "update": "all"}  # as written; the manifest resolves
    one = load_recipe(str(_recipe(tmp_path, "threads: {update: 1}")), "Fake/x")
    assert one.torch_threads() == {"rollout_threads": 1, "update_threads": 1}
    assert ThreadSwitch(**one.torch_threads()).used == one.torch_threads()


@pytest.mark.parametrize(("extra", "match"), [
    ("threads: {update: 0}", r"threads\.update"),
    ("threads: {rollout: many}", r"threads\.rollout"),
    ("threads: {updates: 2}", "unknown threads keys"),
    ("threads: 2", "threads must be a mapping"),
])
def test_bad_recipe_threads_rejected(tmp_path: Path, extra: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        load_recipe(str(_recipe(tmp_path, extra)), "Fake/x")
