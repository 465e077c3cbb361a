"""The single place where every tolman environment is registered, with Gymnasium and with its :class:`MazeSpec`.

Variants are kwargs on one ``register`` call, never subclasses; time limits go through ``max_episode_steps`` so
that ``truncated`` is the TimeLimit wrapper's job. A user maze is one layout file plus one :func:`register` call
in the user's own module (README, *Extending*); ``module:Id`` ids import that module first, the Gymnasium way.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Iterable, Mapping
from typing import Any

import gymnasium as gym

from tolman.references import import_reference
from tolman.spec import EvalSplit, MazeSpec, TransitionBudget

__all__ = ["BUILTIN_SPECS", "check_ids", "default_env_kwargs", "env_accepts", "env_constructor", "env_ids", "get_spec",
           "register", "register_envs", "register_specs", "resolve_env_id", "specs", "variant_kwargs"]

_MAZE_BUDGET = TransitionBudget(total_steps=10_000_000, c_points=(1_000_000, 2_000_000, 3_000_000))
_ROOM_BUDGET = TransitionBudget(total_steps=1_000_000, c_points=(50_000, 100_000, 250_000))
#: FourObjects: the paper's N = 1M updates (C at 1M/2M/3M, one env step per update as for the rooms above), three
#: stages (s2d-cK: the goal's bonus from C_K, the wrong objects' from C_K + 1M); 5M leaves C3's Stage-3 1M steps.
_FOUR_OBJECTS_BUDGET = TransitionBudget(total_steps=5_000_000, c_points=(1_000_000, 2_000_000, 3_000_000),
                                        stages=("sparse", "goal", "dense"))

#: The built-in benchmark, in the order of docs, benches and tests. Budgets: the paper's "hyperparams" table
#: (10M frames with C at 1M/2M/3M for the Minecraft mazes, 1M with 50k/100k/250k for the ViZDoom rooms).
BUILTIN_SPECS: tuple[MazeSpec, ...] = (
    MazeSpec(
        "Tolman/CrossMaze-v0", "tolman.mazes.cross_maze:CrossMazeEnv", 20_000,  # the paper's "Maximum # of Steps"
        # All three goals, reported per goal and as trained / held-out groups.
        EvalSplit(kwargs={"split": "eval"}, split="eval", per_goal=True, held_out_kwarg="held_out_goal"),
        family="maze", budget=_MAZE_BUDGET,
        summary="Tolman's cross maze: three goal arms behind a curtain, goal 2 held out",
        variant_keys=("held_out_goal",),
    ),
    MazeSpec(
        "Tolman/Playroom-v0", "tolman.mazes.playroom:PlayroomEnv", 20_000,
        EvalSplit(kwargs={"split": "eval"}, split="eval"),  # goal cells never trained on
        family="maze", budget=_MAZE_BUDGET,
        summary="a toddler playroom: 20-40 toys between a blue spawn zone and a red goal zone",
    ),
    # Tolman's own tests of a cognitive map (docs/classic.md); the paper's maze limit, random walks in the docstrings.
    MazeSpec(
        "Tolman/Detour-v0", "tolman.mazes.detour:DetourEnv", 20_000,
        EvalSplit(kwargs={"block": "B"}, split="block_b"),  # the block that tells a map from a habit hierarchy
        family="maze", summary="Tolman & Honzik's detour problem: three paths to the goal, block A or B at test",
        variant_keys=("block",),
    ),
    MazeSpec(
        "Tolman/LatentMaze-v0", "tolman.mazes.latent_maze:LatentMazeEnv", 20_000,
        EvalSplit.training_env(),  # Blodgett's measure is errors in the very maze explored
        family="maze", summary="Blodgett's six-unit T-maze for latent learning: errors are blind-alley entries",
    ),
    MazeSpec(
        "Tolman/Shortcut-v0", "tolman.mazes.shortcut:ShortcutEnv", 20_000,
        EvalSplit(kwargs={"phase": "test"}, split="shortcut"),  # route closed, seven arms open
        family="maze", summary="Tolman, Ritchie & Kalish's sunburst: an indirect route, then seven arms at test",
        variant_keys=("phase",),
    ),
    MazeSpec(
        "Tolman/RoomSeen-v0", "tolman.mazes.two_object_room:TwoObjectRoomEnv", 50,
        EvalSplit("Tolman/RoomUnseen-v0", split="unseen"), kwargs={"wall_set": "seen"},
        family="room", budget=_ROOM_BUDGET,
        summary="ViZDoom-like room: touch the target of a card and a skull (seen wall textures)",
    ),
    MazeSpec(
        "Tolman/RoomUnseen-v0", "tolman.mazes.two_object_room:TwoObjectRoomEnv", 50,
        EvalSplit("Tolman/RoomSeen-v0", split="seen"), kwargs={"wall_set": "unseen"},
        family="room", budget=_ROOM_BUDGET,
        summary="the same task with three wall textures never shown in Seen",
    ),
    *(MazeSpec(
        f"Tolman/FourObjects-Level{level}-v0", "tolman.mazes.four_objects:FourObjectsEnv", limit,
        EvalSplit.training_env(),  # the paper reports success on the level trained on
        kwargs={"level": level}, family="room", budget=_FOUR_OBJECTS_BUDGET, summary=summary,
    ) for level, limit, summary in (
        (1, 25, "ViZDoom-FourObjects Level 1: touch the target of four objects at fixed places, wall textures vary"),
        (2, 25, "ViZDoom-FourObjects Level 2: four objects at random places"),
        (3, 37, "ViZDoom-FourObjects Level 3: random places, wall textures vary, extra walls"),
    )),
)

_SPECS: dict[str, MazeSpec] = {}


def register_specs(new: Iterable[MazeSpec]) -> None:
    """Register several specs at once; their eval splits may name each other (RoomSeen <-> RoomUnseen).

    :raises ValueError: a duplicate id, an eval split naming an id that is neither registered nor in ``new``,
        or a ``layout`` kwarg that does not parse (the message names the file and line). Nothing is registered
        when any spec is rejected.
    """
    batch = list(new)
    ids = [s.id for s in batch]
    for spec in batch:
        if not isinstance(spec, MazeSpec):
            raise ValueError(f"register_specs takes MazeSpec records, got {spec!r}")
        if spec.id in _SPECS or spec.id in gym.registry or ids.count(spec.id) > 1:
            raise ValueError(f"env id {spec.id!r} is already registered; give a new version, e.g. -v1")
    for spec in batch:
        target = spec.eval_split.env_id
        if target is not None and target not in ids and target not in _SPECS and target not in gym.registry:
            raise ValueError(f"{spec.id}: eval_split names unknown env id {target!r}; register it first")
        layout = spec.kwargs.get("layout")
        if isinstance(layout, str):
            from tolman.layout import load_layout

            load_layout(layout)  # a bad layout fails here, naming its file and line, not in a worker later
    for spec in batch:
        gym.register(id=spec.id, entry_point=spec.entry_point, max_episode_steps=spec.max_episode_steps,
                     kwargs=dict(spec.kwargs))
        _SPECS[spec.id] = spec


def register(
    id: str,
    entry_point: str,
    *,
    max_episode_steps: int,
    eval_split: EvalSplit,
    kwargs: dict[str, Any] | None = None,
    family: str = "maze",
    budget: TransitionBudget | None = None,
    summary: str = "",
) -> MazeSpec:
    """Register one benchmark env with Gymnasium and with tolman (the fields are :class:`MazeSpec`'s).

    ``eval_split`` is required: a held-out split, or ``EvalSplit.training_env()`` to say explicitly that the env
    is evaluated on itself (the trainer records and warns about that).

    :raises ValueError: see :func:`register_specs`, and any invalid field.
    """
    spec = MazeSpec(id, entry_point, max_episode_steps, eval_split, kwargs=dict(kwargs or {}), family=family,
                    budget=budget, summary=summary)
    register_specs([spec])
    return spec


def register_envs() -> None:
    """Register the built-in envs; idempotent so re-imports and spawned workers are safe."""
    if not all(spec.id in _SPECS for spec in BUILTIN_SPECS):
        register_specs(s for s in BUILTIN_SPECS if s.id not in _SPECS)


def resolve_env_id(env_id: str) -> str:
    """The bare id of ``env_id``, importing ``module`` first for Gymnasium's ``module:Id`` form.

    :raises ValueError: the module does not import.
    """
    module, sep, bare = env_id.rpartition(":")
    if not sep:
        return env_id
    try:
        importlib.import_module(module)
    except ImportError as exc:
        raise ValueError(f"env {env_id!r}: cannot import module {module!r} ({exc})") from None
    return bare


def get_spec(env_id: str) -> MazeSpec | None:
    """The :class:`MazeSpec` of ``env_id`` (``module:Id`` accepted), or None for ids registered only with
    Gymnasium (e.g. test fakes)."""
    return _SPECS.get(resolve_env_id(env_id))


def env_constructor(env_id: str) -> Any:
    """What Gymnasium calls to build ``env_id`` (any registered id, tolman's or not): its entry point, imported
    where it is a ``"module:attr"`` string. Reading it does not build an env.

    :raises ValueError: the id is not registered with Gymnasium.
    """
    bare = resolve_env_id(env_id)
    if bare not in gym.registry:
        raise ValueError(f"env {env_id!r} is not registered with Gymnasium")
    entry = gym.spec(bare).entry_point
    if isinstance(entry, str):
        entry = import_reference(entry, f"entry point of {bare!r}")
    return entry


def _constructor_parameters(env_id: str) -> Mapping[str, inspect.Parameter] | None:
    """The env constructor's parameters, or None where they cannot be read.

    :raises ValueError: the id is not registered (only the signature's own failures mean None).
    """
    constructor = env_constructor(env_id)
    try:
        return inspect.signature(constructor).parameters
    except (TypeError, ValueError):
        return None


def env_accepts(env_id: str, kwarg: str) -> bool:
    """Whether the env's constructor takes ``kwarg`` (test fakes have no ``shaping_gamma``)."""
    params = _constructor_parameters(env_id)
    if params is None:
        return False
    return kwarg in params or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())


def default_env_kwargs(env_id: str) -> dict[str, Any]:
    """The kwargs an env id is made with when none are given: its constructor's defaults under the id's
    registered kwargs (so a CrossMaze run that names no ``held_out_goal`` reads as holding out goal 2)."""
    params = _constructor_parameters(env_id) or {}
    defaults = {name: p.default for name, p in params.items() if p.default is not inspect.Parameter.empty}
    return {**defaults, **(gym.spec(resolve_env_id(env_id)).kwargs or {})}


def variant_kwargs(env_id: str, kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``kwargs`` resolved against ``env_id``'s defaults: what makes this env differ from the id as registered.

    A kwarg equal to its default is dropped (it names the same env), except the spec's
    :attr:`~tolman.spec.MazeSpec.variant_keys`, which are always present with the default filled in. So
    ``{}`` and ``{"held_out_goal": 2}`` both resolve to ``{"held_out_goal": 2}`` for the cross maze: one
    leaderboard cell, one paper row. An id this process has not registered is returned unchanged (sorted).
    """
    env_id = resolve_env_id(env_id)
    if env_id not in _SPECS:
        return dict(sorted(kwargs.items()))
    defaults = default_env_kwargs(env_id)
    keys = _SPECS[env_id].variant_keys
    resolved = {k: v for k, v in kwargs.items() if k in keys or k not in defaults or defaults[k] != v}
    resolved.update({k: defaults[k] for k in keys if k not in resolved and k in defaults})
    return dict(sorted(resolved.items()))


def specs() -> list[MazeSpec]:
    """Every registered spec: the built-ins first, then user specs in registration order."""
    return list(_SPECS.values())


def env_ids() -> list[str]:
    """Every registered tolman id, in registry order."""
    return list(_SPECS)


def check_ids(ids: Iterable[str], flag: str = "--ids") -> list[str]:
    """Bare ids of ``ids`` (``module:Id`` imports the module first), each registered with tolman.

    :raises ValueError: naming ``flag`` and the unknown ids, listing the known ones.
    """
    resolved = [resolve_env_id(i) for i in ids]
    bad = [i for i in resolved if i not in _SPECS]
    if bad:
        raise ValueError(f"{flag}: unknown env id(s) {', '.join(bad)}; known: {', '.join(_SPECS)} (an id from "
                         "your own module is written module:Id)")
    return resolved
