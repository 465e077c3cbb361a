"""Torch threads per phase (agents/train/threads.py): what runs during rollouts and updates is what the manifest gets,
and ``auto`` settles on the faster update count (timed with a fake clock: no timed tests)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import pytest
import torch
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import DummyVecEnv

from tolman.agents.learners.sequence_ppo import SequencePPO
from tolman.agents.train import threads as threads_module
from tolman.agents.train.envs import cpu_count
from tolman.agents.train.recipes import load_recipe
from tolman.agents.train.threads import ThreadSwitch, resolve_threads
from tolman.testing import FakeMazeEnv


class _RolloutThreads(BaseCallback):
    """Records torch's thread count at every env step of a rollout."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: set[int] = set()

    def _on_step(self) -> bool:
        self.seen.add(torch.get_num_threads())
        return True


def _learn_observing(model: Any, switch: ThreadSwitch, rollouts: int = 2) -> tuple[set[int], set[int]]:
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
    assert resolve_threads("all") == cpu_count() == ThreadSwitch(update_threads="all").used["update_threads"]
    assert ThreadSwitch().used["rollout_threads"] == 1
    assert resolve_threads(3) == 3
    with pytest.raises(ValueError, match="rollout_threads"):
        ThreadSwitch(rollout_threads="auto")  # auto is for updates only


def _auto_run(monkeypatch: pytest.MonkeyPatch, cost: Any, updates: int = 40) -> tuple[list[int], ThreadSwitch]:
    """``updates`` rollouts and updates under ``auto`` on a 2-core machine whose update on n threads takes
    ``cost(n, i)`` seconds of a fake clock (i: the update's index). Returns the threads each update ran with."""
    monkeypatch.setattr(threads_module, "cpu_count", lambda: 2)
    now = [0.0]
    switch = ThreadSwitch(clock=lambda: now[0])
    venv = DummyVecEnv([lambda: FakeMazeEnv(episode_length=5) for _ in range(2)])
    model = RecurrentPPO("MlpLstmPolicy", venv, n_steps=2, batch_size=4, n_epochs=1, seed=0, device="cpu",
                         policy_kwargs={"lstm_hidden_size": 4, "net_arch": []})
    ran: list[int] = []

    def fake_timed_train() -> None:  # the switch's logic is under test, not the update: skip its work
        ran.append(torch.get_num_threads())
        now[0] += cost(ran[-1], len(ran) - 1)

    model.train = fake_timed_train
    before = torch.get_num_threads()
    try:
        model.learn(updates * 4, callback=switch)
    finally:
        torch.set_num_threads(before)
    assert len(ran) == updates
    return ran, switch


def test_auto_takes_all_cores_when_they_are_faster(monkeypatch: pytest.MonkeyPatch) -> None:
    ran, switch = _auto_run(monkeypatch, lambda n, i: {1: 1.6, 2: 1.1}[n])
    # warm-up (1, untimed), time 1, time 2, then 2 except a probe of 1 after 16 updates (it loses: next gap 32)
    assert ran[:3] == [1, 1, 2] and ran[3:18] == [2] * 15 and ran[18] == 1 and ran.count(1) == 3
    assert switch.used["update_threads"] == 2
    assert switch.used["update_threads_auto"] == {"1": {"updates": 3, "median_s": 1.6},
                                                  "2": {"updates": 37, "median_s": 1.1}}
    assert {int(k): v["updates"] for k, v in switch.used["update_threads_auto"].items()} == Counter(ran)


def test_auto_keeps_one_thread_when_other_processes_hold_the_cores(monkeypatch: pytest.MonkeyPatch) -> None:
    ran, switch = _auto_run(monkeypatch, lambda n, i: {1: 2.1, 2: 23.0}[n])
    assert ran[:3] == [1, 1, 2] and ran[18] == 2 and ran.count(2) == 2  # a timing and a probe; the next: 32 later
    assert switch.used["update_threads"] == 1
    assert {int(k): v["updates"] for k, v in switch.used["update_threads_auto"].items()} == Counter(ran)


def test_auto_follows_a_machine_that_frees_up(monkeypatch: pytest.MonkeyPatch) -> None:
    ran, switch = _auto_run(monkeypatch, lambda n, i: 2.0 if n == 1 else (20.0 if i < 10 else 1.0))
    assert ran[2] == 2 and 2 not in ran[3:18]  # slow at first: stays on 1 until the probe
    assert ran[18] == 2 and switch.used["update_threads"] == 2  # the probe found 2 fast and took over; then the
    assert ran[19:] == [2] * 15 + [1] + [2] * 5  # gap is back to 16, and the next probe of 1 loses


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
    assert default.threads == {"rollout": 1, "update": "auto"}
    assert default.torch_threads() == {"rollout_threads": 1, "update_threads": "auto"}
    assert default.to_dict()["threads"] == {"rollout": 1, "update": "auto"}  # as written; ThreadSwitch.used resolves
    assert load_recipe("paper", "Tolman/CrossMaze-v0").threads == default.threads
    one = load_recipe(str(_recipe(tmp_path, "threads: {update: 1}")), "Fake/x")
    assert one.torch_threads() == {"rollout_threads": 1, "update_threads": 1}
    assert ThreadSwitch(**one.torch_threads()).used == one.torch_threads()
    every = load_recipe(str(_recipe(tmp_path, "threads: {update: all}")), "Fake/x")
    assert every.torch_threads()["update_threads"] == cpu_count()


@pytest.mark.parametrize(("extra", "match"), [
    ("threads: {update: 0}", r"threads\.update"),
    ("threads: {rollout: many}", r"threads\.rollout"),
    ("threads: {rollout: auto}", r"threads\.rollout"),
    ("threads: {updates: 2}", "unknown threads keys"),
    ("threads: 2", "threads must be a mapping"),
])
def test_bad_recipe_threads_rejected(tmp_path: Path, extra: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        load_recipe(str(_recipe(tmp_path, extra)), "Fake/x")


def test_bench_variants_change_one_thing() -> None:
    from tolman.agents.bench.train import apply_variant

    default = load_recipe("default", "Tolman/RoomSeen-v0")
    assert apply_variant(default, "") == default
    assert apply_variant(default, "threads:1").torch_threads() == {"rollout_threads": 1, "update_threads": 1}
    assert apply_variant(default, "threads:all").torch_threads()["update_threads"] == cpu_count()
    assert apply_variant(apply_variant(default, "threads:1"), "threads:auto") == default
    stock = apply_variant(default, "rollout")
    assert stock.algo_class() is RecurrentPPO and stock.learner_kwargs(8)["batch_size"] == 8 * stock.n_steps
    chunks = apply_variant(stock, "chunks:32:4+threads:1")
    assert chunks.algo_class() is SequencePPO and "batch_size" not in chunks.hyperparams
    assert chunks.learner_kwargs(8)["minibatch"] == {"sequences": "chunks", "length": 32, "count": 4}
    assert chunks.threads["update"] == 1
    assert {k: v for k, v in stock.hyperparams.items() if k != "batch_size"} == chunks.hyperparams
    assert apply_variant(chunks, "rollout").hyperparams == stock.hyperparams
    assert apply_variant(default, "envs:4").minibatch == {"sequences": "envs", "count": 4}
    assert apply_variant(default, "rnd") == default  # not a recipe change: the measurement wraps the envs


def test_bench_rnd_variant_trains_the_bonus_as_the_trainer_does(monkeypatch: pytest.MonkeyPatch) -> None:
    from tolman.agents.bench.train import measure_train_speed
    from tolman.agents.learners.rnd import RNDRewardWrapper

    updates: list[float] = []
    real_update = RNDRewardWrapper.update
    monkeypatch.setattr(RNDRewardWrapper, "update", lambda self: updates.append(real_update(self)) or updates[-1])
    plain = measure_train_speed("Tolman/RoomSeen-v0", "default", 64, n_envs=2, zero_cost=True)
    assert updates == [] and plain.variant == ""
    row = measure_train_speed("Tolman/RoomSeen-v0", "default", 64, n_envs=2, zero_cost=True, variant="rnd")
    assert row.variant == "rnd" and row.steps > 0
    rollout = 2 * load_recipe("default", "Tolman/RoomSeen-v0").n_steps  # the room section's, not a literal
    assert len(updates) == row.steps // rollout + 1  # one predictor update per rollout, the warm-up's included


@pytest.mark.parametrize(("variant", "match"), [
    ("threads:0", r"threads\.update"), ("threads", "unknown variant"), ("chunks:32", "chunks:LENGTH:COUNT"),
    ("chunks:a:4", "not an int"), ("envs:0", r"minibatch\.count"), ("rollout:2", "unknown variant"),
    ("rnd:2", "unknown variant"),
])
def test_bad_bench_variants_rejected(variant: str, match: str) -> None:
    from tolman.agents.bench.train import apply_variant

    with pytest.raises(ValueError, match=match):
        apply_variant(load_recipe("default", "Tolman/RoomSeen-v0"), variant)
