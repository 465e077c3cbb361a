"""The auxiliary outcome task (recipe ``outcome_aux``): labels, their reach back, the balanced sample, the update,
the recipe's checks and a SequencePPO run on a scripted env whose terminations are known."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.vec_env import DummyVecEnv

from tolman.agents.learners.networks import CompactCNN
from tolman.agents.learners.outcome_aux import (
    OUTCOMES,
    OutcomeAux,
    OutcomeReplay,
    balanced_sample,
    outcome_aux_update,
    outcome_extractors,
    outcome_labels,
    reach_back,
)
from tolman.agents.learners.sequence_ppo import SequencePPO
from tolman.agents.train.recipes import load_recipe

# goal 0 ends in success at its 3rd step, goal 1 in failure at its 5th, goal 2 never (the time limit of 6 cuts it)
_ENDS = {0: (3, True), 1: (5, False), 2: (None, False)}


class _Outcomes(gym.Env):
    """Goals cycle 0, 1, 2; the image is the goal's shade, so an outcome head can learn the labels."""

    def __init__(self) -> None:
        self.observation_space = spaces.Dict({"image": spaces.Box(0, 255, (16, 16, 3), np.uint8),
                                              "goal": spaces.Discrete(3)})
        self.action_space = spaces.Discrete(3)
        self._goal, self._t, self._episodes = 0, 0, 0

    def _obs(self) -> dict[str, Any]:
        return {"image": np.full((16, 16, 3), 80 * self._goal, np.uint8), "goal": self._goal}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        self._goal, self._t, self._episodes = self._episodes % 3, 0, self._episodes + 1
        return self._obs(), {}

    def step(self, action: int) -> tuple[dict, float, bool, bool, dict]:
        self._t += 1
        end, success = _ENDS[self._goal]
        terminated = end == self._t
        reward = (1.0 if success else -1.0) if terminated else 0.0
        return self._obs(), reward, terminated, False, {"is_success": terminated and success}


def _model(outcome_aux: dict | None = None, n_envs: int = 2, learning_rate: float = 3e-4,
           **policy_kwargs: Any) -> SequencePPO:
    env = DummyVecEnv([lambda: TimeLimit(_Outcomes(), 6)] * n_envs)
    return SequencePPO(
        "MultiInputLstmPolicy", env, n_steps=14, n_epochs=2, seed=0, device="cpu", outcome_aux=outcome_aux,
        learning_rate=learning_rate,
        minibatch={"sequences": "chunks", "length": 7, "count": 2},
        policy_kwargs={"features_extractor_class": CompactCNN, "lstm_hidden_size": 8, "net_arch": [],
                       "features_extractor_kwargs": {"features_dim": 16, "convs": [[4, 3, 2]],
                                                     "outcome_classes": 3 if outcome_aux is not None else 0},
                       **policy_kwargs})


# ------------------------------------------------------------------------------------------- labels
def test_labels_separate_success_failure_and_truncation() -> None:
    infos = [{"is_success": True}, {"is_success": False}, {"TimeLimit.truncated": True, "is_success": False},
             {"is_success": True}]
    assert outcome_labels(infos, np.array([True, True, True, False])).tolist() == [1, 2, 0, 0]
    assert OUTCOMES[1] == "success" and OUTCOMES[2] == "failure"


def test_labels_reach_back_within_their_episode_only() -> None:
    labels = np.zeros((8, 2), dtype=np.int64)
    starts = np.zeros((8, 2), dtype=np.float32)
    labels[5, 0] = 1  # env 0: an episode from row 4 ends at row 5 in success
    starts[4, 0] = 1
    labels[2, 1], labels[7, 1] = 2, 1  # env 1: ends at row 2 (failure), the next one (from row 3) at row 7
    starts[3, 1] = 1
    spread = reach_back(labels, starts, horizon=4)
    assert spread[:, 0].tolist() == [0, 0, 0, 0, 1, 1, 0, 0], "not past row 4, where the episode began"
    assert spread[:, 1].tolist() == [2, 2, 2, 0, 1, 1, 1, 1]
    assert reach_back(labels, starts, horizon=1).tolist() == labels.tolist()


def test_the_sample_holds_every_event_and_as_many_others() -> None:
    labels = np.zeros((10, 3), dtype=np.int64)
    labels[[1, 4, 9], [0, 2, 1]] = [1, 2, 1]
    picked = balanced_sample(labels, np.random.default_rng(0))
    flat = labels.reshape(-1)
    assert len(picked) == 6 and (flat[picked] > 0).sum() == 3 and len(set(picked.tolist())) == 6
    assert balanced_sample(np.zeros((4, 2), dtype=np.int64), np.random.default_rng(0)).size == 0
    crowded = np.ones((2, 2), dtype=np.int64)
    crowded[0, 0] = 0
    assert balanced_sample(crowded, np.random.default_rng(0)).tolist() == [0, 1, 2, 3], "fewer others: all of them"


def test_the_update_learns_labels_the_features_carry() -> None:
    torch.manual_seed(0)
    model = _model({"coef": 1.0}, learning_rate=3e-3)
    goals = np.array([0, 1, 2] * 8)
    batch = {"image": np.stack([np.full((3, 16, 16), 80.0 * g, np.float32) for g in goals]),
             "goal": goals[:, None].astype(np.float32)}
    first = outcome_aux_update(model.policy, batch, goals, coef=1.0, steps=1, max_grad_norm=None)
    for _ in range(30):
        last = outcome_aux_update(model.policy, batch, goals, coef=1.0, steps=5, max_grad_norm=0.5)
    assert last["loss"] < first["loss"] / 4 and last["accuracy"] == 1.0 and first["n"] == 24.0


# ------------------------------------------------------------------------------------------- configuration
def test_the_spec_parses_once_with_defaults_and_names_bad_keys() -> None:
    assert OutcomeAux.parse({}) == OutcomeAux(1.0, 4, 0, 256, None)
    assert OutcomeAux.parse({"horizon": 2}).horizon == 2 and OutcomeAux.parse({"steps": 16}).steps == 16
    assert OutcomeAux.parse({"replay": 512, "batch": 64}).to_dict() == {"coef": 1.0, "horizon": 4, "replay": 512,
                                                                         "batch": 64, "steps": None}
    for bad, match in (({"coef": 0}, r"outcome_aux\.coef"), ({"coef": "x"}, r"outcome_aux\.coef"),
                       ({"horizon": 0}, r"outcome_aux\.horizon"), ({"lag": 1}, "unknown keys"),
                       ({"replay": -1}, r"outcome_aux\.replay"), ({"replay": True}, r"outcome_aux\.replay"),
                       ({"batch": 1}, r"outcome_aux\.batch"), ({"steps": 0}, r"outcome_aux\.steps"),
                       ({"steps": 2.5}, r"outcome_aux\.steps"), (1.0, "must be a mapping")):
        with pytest.raises(ValueError, match=match):
            OutcomeAux.parse(bad)


def _recipe(tmp_path: Path, room_extra: str) -> Path:
    path = tmp_path / "r.yaml"
    path.write_text(f"""room:
  algo: RecurrentPPO
  policy: MultiInputLstmPolicy
  n_steps: 16
  minibatch: {{sequences: chunks, length: 8, count: 2}}
  policy_kwargs:
    features_extractor_class: tolman.agents.learners.networks:CompactCNN
    features_extractor_kwargs: {{features_dim: 16}}
{room_extra}
""")
    return path


def test_the_recipe_adds_the_head_and_refuses_what_cannot_carry_it(tmp_path: Path) -> None:
    recipe = load_recipe(str(_recipe(tmp_path, "  outcome_aux: {coef: 0.5}")), "Tolman/RoomSeen-v0")
    spec = {"coef": 0.5, "horizon": 4, "replay": 0, "batch": 256, "steps": None}
    assert recipe.outcome_aux == spec
    assert recipe.resolved_policy_kwargs()["features_extractor_kwargs"] == {"features_dim": 16, "outcome_classes": 3}
    assert recipe.learner_kwargs(2)["outcome_aux"] == spec and recipe.to_dict()["outcome_aux"] == spec
    no_minibatch = _recipe(tmp_path, "  outcome_aux: {}").read_text().replace(
        "  minibatch: {sequences: chunks, length: 8, count: 2}\n", "")
    (tmp_path / "r.yaml").write_text(no_minibatch)
    with pytest.raises(ValueError, match="outcome_aux runs in SequencePPO's update; it needs minibatch"):
        load_recipe(str(tmp_path / "r.yaml"), "Tolman/RoomSeen-v0")
    nature = _recipe(tmp_path, "  outcome_aux: {}").read_text().replace(
        "tolman.agents.learners.networks:CompactCNN", "stable_baselines3.common.torch_layers:CombinedExtractor")
    (tmp_path / "r.yaml").write_text(nature)
    with pytest.raises(ValueError, match="it needs policy_kwargs.features_extractor_class"):
        load_recipe(str(tmp_path / "r.yaml"), "Tolman/RoomSeen-v0")
    with pytest.raises(ValueError, match="outcome_aux.coef"):
        load_recipe(str(_recipe(tmp_path, "  outcome_aux: {coef: -1}")), "Tolman/RoomSeen-v0")


def test_a_model_without_the_head_is_refused_before_any_rollout() -> None:
    env = DummyVecEnv([lambda: TimeLimit(_Outcomes(), 6)])
    with pytest.raises(ValueError, match="outcome_aux needs a features extractor with an outcome_head"):
        SequencePPO("MultiInputLstmPolicy", env, n_steps=14, seed=0, device="cpu", outcome_aux={},
                    minibatch={"sequences": "chunks", "length": 7, "count": 1},
                    policy_kwargs={"features_extractor_class": CompactCNN, "lstm_hidden_size": 8,
                                   "features_extractor_kwargs": {"features_dim": 16, "convs": [[4, 3, 2]]}})


# ------------------------------------------------------------------------------------------- in training
def test_a_run_records_the_known_outcomes_trains_the_head_and_saves_it(tmp_path: Path) -> None:
    torch.manual_seed(0)
    model = _model({"coef": 1.0, "horizon": 2})
    head = [extractor.outcome_head.weight.detach().clone() for extractor in outcome_extractors(model.policy)]
    assert len(head) == 1, "a shared extractor: one head"
    model.learn(total_timesteps=2 * 14 * 2)
    # One goal cycle (lengths 3, 5 and the time limit's 6) per 14-step rollout, in each env.
    expected = np.zeros(14, dtype=np.int64)
    expected[2], expected[7] = 1, 2  # success at row 2, failure at row 7; the truncation at row 13 stays 0
    assert model._outcome_labels is not None
    np.testing.assert_array_equal(model._outcome_labels, np.stack([expected, expected], axis=1))
    assert not torch.equal(head[0], model.policy.features_extractor.outcome_head.weight), "the head trained"
    model.save(tmp_path / "m.zip")
    loaded = SequencePPO.load(tmp_path / "m.zip", device="cpu")
    assert loaded.outcome_aux == {"coef": 1.0, "horizon": 2, "replay": 0, "batch": 256, "steps": None}
    assert loaded._outcome_labels.shape == (14, 2) and loaded._outcome_replay is None
    torch.testing.assert_close(loaded.policy.features_extractor.outcome_head.weight,
                               model.policy.features_extractor.outcome_head.weight)


def test_unshared_extractors_each_train_a_head() -> None:
    model = _model({"coef": 1.0}, share_features_extractor=False)
    extractors = outcome_extractors(model.policy)
    assert len(extractors) == 2 and extractors[0] is not extractors[1]
    before = [e.outcome_head.weight.detach().clone() for e in extractors]
    model.learn(total_timesteps=14 * 2)
    assert all(not torch.equal(b, e.outcome_head.weight) for b, e in zip(before, extractors, strict=True))


def test_without_outcome_aux_nothing_is_recorded() -> None:
    model = _model(None)
    model.learn(total_timesteps=14 * 2)
    assert model.outcome_aux is None and model._outcome_labels is None
    assert model.policy.features_extractor.outcome_head is None


def test_the_replay_keeps_the_newest_frames_of_each_kind_in_their_dtype() -> None:
    space = spaces.Dict({"image": spaces.Box(0, 255, (1, 2, 2), np.uint8), "goal": spaces.Discrete(3)})
    replay = OutcomeReplay(3, space)
    def frames(values: list[int]) -> dict[str, np.ndarray]:
        return {"image": np.array([np.full((1, 2, 2), v, np.float32) for v in values]),
                "goal": np.array([[v % 3] for v in values], np.float32)}
    replay.add(frames([1, 2, 3, 4, 5]), np.array([1, 0, 2, 0, 0]))
    replay.add(frames([6, 7, 8]), np.array([2, 1, 0]))
    assert (replay.size(True), replay.size(False), len(replay)) == (3, 3, 6), "each ring holds its last 3"
    obs, labels = replay.sample(np.random.default_rng(0), batch=100)
    assert obs["image"].dtype == np.uint8 and obs["goal"].dtype == np.float32
    by_value = dict(zip(obs["image"][:, 0, 0, 0].tolist(), labels.tolist(), strict=True))
    assert by_value == {3: 2, 6: 2, 7: 1, 4: 0, 5: 0, 8: 0}, "events 3, 6, 7; others 4, 5, 8 (1 and 2 pushed out)"
    obs, labels = replay.sample(np.random.default_rng(1), batch=4)
    assert len(labels) == 4 and (labels > 0).sum() == 2
    with pytest.raises(ValueError, match="holds no ending step"):
        OutcomeReplay(4, space).sample(np.random.default_rng(0), 8)


def test_a_run_with_replay_trains_from_it() -> None:
    torch.manual_seed(0)
    model = _model({"coef": 1.0, "horizon": 2, "replay": 64, "batch": 8})
    head = model.policy.features_extractor.outcome_head.weight.detach().clone()
    model.learn(total_timesteps=3 * 14 * 2)
    replay = model._outcome_replay
    assert replay is not None
    # Per rollout and env: 2 ending steps reached back over 2 steps (rows 1-2 and 6-7): 4 events, 4 others drawn.
    assert (replay.size(True), replay.size(False)) == (3 * 2 * 4, 3 * 2 * 4)
    assert not torch.equal(head, model.policy.features_extractor.outcome_head.weight)


@pytest.mark.parametrize(("steps", "expected"), [(None, 2), (5, 5)])
def test_steps_sets_the_gradient_steps_per_rollout(steps: int | None, expected: int,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """``steps`` unset: the learner's n_epochs (2 here); set: that many, with the replay or without."""
    import tolman.agents.learners.outcome_aux as outcome_aux

    taken: list[int] = []
    real_step = outcome_aux._step
    monkeypatch.setattr(outcome_aux, "_step", lambda *a, **k: (taken.append(1), real_step(*a, **k)))
    spec = {"coef": 1.0, "horizon": 2, "replay": 64, "batch": 8}
    model = _model(spec if steps is None else {**spec, "steps": steps})
    model.learn(total_timesteps=2 * 14 * 2)
    assert len(taken) == 2 * expected, "two rollouts, each with terminations"
