"""What tolman knows about one benchmark env, in one record: :class:`MazeSpec`.

A Gymnasium ``EnvSpec`` says how to build an env. A benchmark needs more facts about it, and they used to be
spread over several tables (transition points, held-out splits, recipe sections); now each registered id has one
:class:`MazeSpec` holding all of them, and training, evaluation, benches, docs and tests read it
(:mod:`tolman.registry` keeps the table).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from tolman.validation import positive_int

__all__ = ["DEFAULT_C_FRACTIONS", "EvalSplit", "MazeSpec", "TransitionBudget"]

#: C1/C2/C3 as fractions of ``--steps`` for envs without a paper budget: the paper's maze points (1M, 2M, 3M of
#: 10M frames), the budget its headline table uses.
DEFAULT_C_FRACTIONS: tuple[float, float, float] = (0.1, 0.2, 0.3)


@dataclass(frozen=True)
class TransitionBudget:
    """The paper's training budget for one env and its three transition points, in global env steps.

    ``stages`` are the reward modes of the env's S2D schedules (``s2d-cK``): ``("sparse", "dense")``, or three for
    a three-stage curriculum (the FourObjects rooms: ``("sparse", "goal", "dense")``), whose third stage starts one
    unit ``N = C1`` after ``C_K`` (:mod:`tolman.agents.train.transition_points`), so ``C3 + C1`` must fit.
    """

    total_steps: int
    c_points: tuple[int, int, int]
    stages: tuple[str, ...] = ("sparse", "dense")

    def __post_init__(self) -> None:
        points = tuple(self.c_points)
        if len(points) != 3 or not all(isinstance(c, int) and not isinstance(c, bool) for c in points):
            raise ValueError(f"c_points must be three ints, got {self.c_points!r}")
        c1, c2, c3 = points
        if not 0 < c1 < c2 < c3 < self.total_steps:
            raise ValueError(f"need 0 < C1 < C2 < C3 < total_steps, got {self.c_points} / {self.total_steps}")
        stages = tuple(self.stages)
        if len(stages) not in (2, 3) or stages[0] != "sparse" or stages[-1] != "dense":
            raise ValueError(f"stages must be ('sparse', 'dense') or ('sparse', MODE, 'dense'), got {self.stages!r}")
        if len(stages) == 3 and not c3 + c1 < self.total_steps:
            raise ValueError(f"a three-stage budget needs C3 + C1 < total_steps, got {self.c_points} / "
                             f"{self.total_steps}")


@dataclass(frozen=True)
class EvalSplit:
    """Where a training env is evaluated.

    :ivar env_id: the env to evaluate on; None means the training env's own id.
    :ivar kwargs: kwargs added to the training env's (e.g. ``split="eval"``).
    :ivar split: the label in eval.csv's ``split`` column (``"train"``: no held-out split).
    :ivar per_goal: also report each ``info["goal_index"]`` separately (CrossMaze's three goals).
    :ivar held_out_kwarg: the env kwarg that names the goal never trained on (CrossMaze: ``held_out_goal``);
        eval.csv groups per-goal episodes into ``train`` and ``held_out`` by its resolved value.
    """

    env_id: str | None = None
    kwargs: dict[str, Any] = field(default_factory=dict)
    split: str = "eval"
    per_goal: bool = False
    held_out_kwarg: str | None = None

    @classmethod
    def training_env(cls) -> EvalSplit:
        """The explicit "no held-out split": evaluate on the training env itself (recorded and warned about)."""
        return cls(None, {}, "train")

    @property
    def on_training_env(self) -> bool:
        return self.env_id is None and not self.kwargs and self.split == "train"

    def resolved(self, train_id: str) -> EvalSplit:
        """This split with ``env_id`` filled in (``train_id`` when it evaluates on the training id)."""
        return EvalSplit(self.env_id or train_id, dict(self.kwargs), self.split, self.per_goal, self.held_out_kwarg)

    def held_out_goal(self, train_id: str, env_kwargs: Mapping[str, Any]) -> int | None:
        """The goal a run with these training ``env_kwargs`` holds out: its :attr:`held_out_kwarg` as given,
        else the env's default; None for a split without one."""
        if self.held_out_kwarg is None:
            return None
        if self.held_out_kwarg in env_kwargs:
            return int(env_kwargs[self.held_out_kwarg])
        from tolman.registry import default_env_kwargs  # the registry imports this module

        default = default_env_kwargs(train_id).get(self.held_out_kwarg)
        return None if default is None else int(default)


@dataclass(frozen=True)
class MazeSpec:
    """Everything the benchmark knows about one registered id.

    :ivar id: the Gymnasium id, e.g. ``Tolman/CrossMaze-v0``.
    :ivar entry_point: ``"module:Class"`` of the env.
    :ivar max_episode_steps: the TimeLimit (``truncated``) horizon.
    :ivar kwargs: constructor kwargs of this variant.
    :ivar eval_split: the held-out evaluation (:meth:`EvalSplit.training_env` for none).
    :ivar family: which section of a recipe file applies when it has none for this id (``maze``, ``room``,
        ...); every recipe file also has a ``"*"`` fallback section.
    :ivar budget: the paper's budget and transition points; None means C1–C3 are
        :data:`DEFAULT_C_FRACTIONS` of ``--steps``.
    :ivar summary: one line for docs and tables.
    :ivar variant_keys: constructor kwargs that name the task variant (CrossMaze: ``held_out_goal``). A run's
        leaderboard cell always shows them, its default filled in, so a run that names none and one that names
        the default are one cell (:func:`tolman.registry.variant_kwargs`).
    """

    id: str
    entry_point: str
    max_episode_steps: int
    eval_split: EvalSplit
    kwargs: dict[str, Any] = field(default_factory=dict)
    family: str = "maze"
    budget: TransitionBudget | None = None
    summary: str = ""
    variant_keys: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not self.id or ":" in self.id:
            raise ValueError(f"id must be a non-empty Gymnasium id without 'module:', got {self.id!r}")
        module, _, attr = str(self.entry_point).partition(":")
        if not module or not attr:
            raise ValueError(f"entry_point must look like 'package.module:Class', got {self.entry_point!r}")
        positive_int("max_episode_steps", self.max_episode_steps)
        if not isinstance(self.eval_split, EvalSplit):
            raise ValueError(
                f"eval_split must be an EvalSplit (EvalSplit.training_env() for none), got {self.eval_split!r}"
            )
        if not isinstance(self.kwargs, dict):
            raise ValueError(f"kwargs must be a dict, got {self.kwargs!r}")
        if not isinstance(self.family, str) or not self.family or self.family == "*":
            raise ValueError(f"family must be a non-empty name other than '*', got {self.family!r}")
        if not isinstance(self.variant_keys, tuple) or not all(isinstance(k, str) for k in self.variant_keys):
            raise ValueError(f"variant_keys must be a tuple of kwarg names, got {self.variant_keys!r}")
        if self.budget is not None and not isinstance(self.budget, TransitionBudget):
            raise ValueError(f"budget must be a TransitionBudget or None, got {self.budget!r}")
