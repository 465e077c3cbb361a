"""The grid of a sweep: trials, their names, presets, and the expansion of a preset (or flags) into trials.

A **trial** is one env (with its variant kwargs such as ``held_out_goal``) × one reward schedule × one seed, at
one budget and recipe; it trains into its own RUN_DIR ``OUT/{env}__{kwargs}__{schedule}__s{seed}``.

A **preset** is a YAML file in ``agents/sweep/presets/`` (``smoke``, ``laptop``, ``paper``) or any path. Its schema::

    description: one line
    wall_time: what a run of the whole preset takes, measured (a string, shown by --dry-run)
    recipe: default                        # default for every group
    cpus_per_trial: 1                      # default for --cpus-per-trial
    env_kwargs: {obs_width: 24}            # every trial's env kwargs; not part of the trial name
    train: {eval_every: 1024}              # TrainConfig fields for every trial (see TRAIN_OPTIONS)
    probes: [sharpness]                    # probes run on each trial's final checkpoint (probes.py)
    analysis: {primary: [s2d-c2:dense]}    # the pre-registered analysis (analysis.py; tolman leaderboard --preset)
    grid:                                  # groups, each its own envs x schedules x seeds
      - envs: [Tolman/RoomSeen-v0, {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}]
        schedules: [sparse, dense, s2d-c1] # or "all"
        seeds: 0-4                         # or [0, 1, 2], "0,1,2", "0-2,7"
        steps: 150k
        recipe / env_kwargs / train / probes: ...   # per-group overrides (dicts merged over the top level)

Trials are ordered seed-major (every trial of seed 0, then seed 1, ...), so a sweep stopped half-way has every
schedule at a few seeds rather than a few schedules at every seed.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from tolman.agents.sweep.analysis import Analysis, parse_analysis
from tolman.agents.sweep.probes import parse_probes
from tolman.schedules import BUILTIN_SCHEDULES, Schedule, parse_steps
from tolman.validation import positive_int

if TYPE_CHECKING:
    from tolman.agents.train.recipes import Recipe

__all__ = ["PRESETS", "TRAIN_OPTIONS", "Group", "Preset", "Trial", "env_label", "expand", "load_preset", "override",
           "parse_env_list", "parse_schedules", "parse_seeds", "preset_path", "trial_name", "validate"]

#: Built-in presets: name -> file in ``agents/sweep/presets/``.
PRESETS: dict[str, str] = {"smoke": "smoke.yaml", "laptop": "laptop.yaml", "paper": "paper.yaml",
                           "decisive": "decisive.yaml"}

#: TrainConfig fields a preset's ``train:`` may set (the rest of TrainConfig is the trial itself or the executor's).
TRAIN_OPTIONS: dict[str, type | tuple[type, ...]] = {
    "eval_every": int, "eval_episodes": int, "eval_episode_limit": int, "checkpoint_every": int, "n_envs": int,
    "ent_before": (int, float), "ent_after": (int, float), "device": str,
    # Any Gymnasium env under tolman.wrappers.RewardSchedule (tolman train --potential / --success): part of the
    # run's identity, so a trial resumed under another potential is refused like any other change.
    "potential": str, "success": str,
}
_STEP_OPTIONS = ("eval_every", "checkpoint_every")  # accept "10k" like --steps

_TOP_KEYS = {"description", "wall_time", "recipe", "cpus_per_trial", "env_kwargs", "train", "grid", "steps", "probes",
             "analysis"}
_GROUP_KEYS = {"envs", "schedules", "seeds", "steps", "recipe", "env_kwargs", "train", "probes"}
# Characters kept in a RUN_DIR name; anything else (">" of multi-stage schedules, spaces, "/") becomes "_" or "-".
_UNSAFE = re.compile(r"[^A-Za-z0-9._=,@+-]")


def _compact(value: Any) -> str:
    """A kwarg value as it appears in a trial name: JSON scalars bare, anything else compact JSON."""
    if isinstance(value, str):
        return value
    return json.dumps(value, separators=(",", ":"), sort_keys=True)


def env_label(env_id: str, env_kwargs: Mapping[str, Any]) -> str:
    """``{env}__{kwargs}``, the env half of a trial name (see :func:`trial_name`)."""
    env = env_id.rpartition(":")[2].replace("/", "-")
    kwargs = ",".join(f"{k}={_compact(v)}" for k, v in sorted(env_kwargs.items())) or "default"
    return f"{_UNSAFE.sub('-', env)}__{_UNSAFE.sub('-', kwargs)}"


def trial_name(env_id: str, env_kwargs: Mapping[str, Any], schedule: str, seed: int) -> str:
    """``{env}__{kwargs}__{schedule}__s{seed}``: the bare env id with ``/`` as ``-``, the variant kwargs as sorted
    ``k=v`` pairs joined by ``,`` (``default`` when there are none), and the schedule spec."""
    return f"{env_label(env_id, env_kwargs)}__{_UNSAFE.sub('_', schedule)}__s{seed}"


@dataclass(frozen=True)
class Trial:
    """One run of a sweep.

    :ivar env_id: the env id as given (``module:Id`` imports ``module`` in the trial's process first).
    :ivar env_kwargs: the variant kwargs that are part of the trial's name (e.g. ``held_out_goal``).
    :ivar schedule: reward schedule spec.
    :ivar seed: seed.
    :ivar steps: budget in global env steps.
    :ivar recipe: ``default``, ``paper`` or a YAML path.
    :ivar common_env_kwargs: env kwargs every trial of the sweep shares (e.g. a small frame); recorded in the
        manifest like any kwarg, left out of the name.
    :ivar train_options: further :class:`~tolman.agents.train.config.TrainConfig` fields (:data:`TRAIN_OPTIONS`).
    :ivar probes: probes run on the final checkpoint (:mod:`tolman.agents.sweep.probes`); not part of the run's
        identity, so adding one to a finished grid probes its trials without training them again.
    """

    env_id: str
    env_kwargs: dict[str, Any]
    schedule: str
    seed: int
    steps: int
    recipe: str = "default"
    common_env_kwargs: dict[str, Any] = field(default_factory=dict)
    train_options: dict[str, Any] = field(default_factory=dict)
    probes: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        """The RUN_DIR's name: :func:`trial_name`."""
        return trial_name(self.env_id, self.env_kwargs, self.schedule, self.seed)

    @property
    def all_env_kwargs(self) -> dict[str, Any]:
        """The env kwargs the trainer gets: the common ones, then the variant ones on top."""
        return {**self.common_env_kwargs, **self.env_kwargs}

    def identity(self) -> dict[str, Any]:
        """The trainer's run identity (:data:`tolman.agents.train.resume.IDENTITY`) of this trial."""
        return {"env_id": self.env_id, "schedule": self.schedule, "seed": self.seed, "steps": self.steps,
                "recipe": self.recipe}

    def train_kwargs(self) -> dict[str, Any]:
        """:class:`~tolman.agents.train.config.TrainConfig` keyword arguments (without ``out`` and executor
        settings)."""
        return {**self.identity(), "env_kwargs": self.all_env_kwargs, **self.train_options}

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "env_id": self.env_id, "env_kwargs": dict(self.env_kwargs),
                "schedule": self.schedule, "seed": self.seed, "steps": self.steps, "recipe": self.recipe,
                "common_env_kwargs": dict(self.common_env_kwargs), "train_options": dict(self.train_options),
                "probes": list(self.probes)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Trial:
        return cls(str(data["env_id"]), dict(data["env_kwargs"]), str(data["schedule"]), int(data["seed"]),
                   int(data["steps"]), str(data.get("recipe", "default")), dict(data.get("common_env_kwargs", {})),
                   dict(data.get("train_options", {})), tuple(data.get("probes", ())))


# ------------------------------------------------------------------------------------------------ axis parsing


def parse_seeds(value: Any, name: str = "--seeds") -> tuple[int, ...]:
    """``0,1,2``, ``0-9``, ``0-2,7`` or a list of ints → the seeds in order, without repeats.

    :raises ValueError: anything else, naming ``name``.
    """
    if isinstance(value, bool):
        raise ValueError(f"{name}: expected seeds like 0,1,2 or 0-9, got {value!r}")
    if isinstance(value, int):
        parts: list[Any] = [value]
    elif isinstance(value, str):
        parts = [p.strip() for p in value.split(",")]
    elif isinstance(value, Sequence):
        parts = list(value)
    else:
        raise ValueError(f"{name}: expected seeds like 0,1,2 or 0-9, got {value!r}")
    seeds: list[int] = []
    for part in parts:
        if isinstance(part, int) and not isinstance(part, bool):
            seeds.append(positive_int(name, part, allow_zero=True))
            continue
        match = re.fullmatch(r"(\d+)(?:-(\d+))?", str(part).strip())
        if match is None or (match.group(2) is not None and int(match.group(2)) < int(match.group(1))):
            raise ValueError(f"{name}: {part!r} is not a seed or a range like 0-9 (non-negative, low-high)")
        low, high = int(match.group(1)), int(match.group(2) or match.group(1))
        seeds.extend(range(low, high + 1))
    if not seeds:
        raise ValueError(f"{name}: no seeds given")
    return tuple(dict.fromkeys(seeds))


def parse_schedules(value: Any, name: str = "--schedules") -> tuple[str, ...]:
    """``all`` (every built-in schedule), ``sparse,dense`` or a list → schedule specs in order, without repeats.

    Specs are checked when the grid is validated (they need the env's C points).
    """
    if isinstance(value, str):
        items = [s.strip() for s in value.split(",")]
    elif isinstance(value, Sequence):
        items = [str(s).strip() for s in value]
    else:
        raise ValueError(f"{name}: expected schedule names or 'all', got {value!r}")
    out: list[str] = []
    for item in items:
        if not item:
            raise ValueError(f"{name}: empty schedule name in {value!r}")
        out.extend(BUILTIN_SCHEDULES if item == "all" else [item])
    return tuple(dict.fromkeys(out))


def _split_outside_brackets(text: str) -> list[str]:
    parts, depth, current = [], 0, ""
    for ch in text:
        depth += ch == "["
        depth -= ch == "]"
        if ch == "," and depth == 0:
            parts.append(current)
            current = ""
        else:
            current += ch
    parts.append(current)
    return [p.strip() for p in parts]


def parse_env_list(text: str, name: str = "--envs") -> list[tuple[str, dict[str, Any]]]:
    """``ID,ID[k=v;k=v]`` → ``[(id, kwargs), ...]``; values are YAML scalars (``held_out_goal=2`` is an int).

    :raises ValueError: an empty id or a malformed ``[...]``, naming ``name``.
    """
    out = []
    for part in _split_outside_brackets(text):
        match = re.fullmatch(r"([^\[\]]+?)(?:\[(.*)\])?", part)
        if not part or match is None:
            raise ValueError(f"{name}: {part!r} is not ID or ID[key=value;...]")
        kwargs: dict[str, Any] = {}
        for pair in filter(None, (p.strip() for p in (match.group(2) or "").split(";"))):
            key, sep, raw = pair.partition("=")
            if not sep or not key.strip():
                raise ValueError(f"{name}: {pair!r} in {part!r} is not key=value")
            kwargs[key.strip()] = yaml.safe_load(raw.strip())
        out.append((match.group(1).strip(), kwargs))
    return out


def _steps(value: Any, name: str) -> int:
    """A budget: an int or a step count such as ``150k`` (:func:`~tolman.schedules.parse_steps`), > 0."""
    return positive_int(name, parse_steps(value) if isinstance(value, str) else value)


def _train_options(options: Any, where: str) -> dict[str, Any]:
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"{where}: train must be a mapping of TrainConfig fields, got {options!r}")
    out: dict[str, Any] = {}
    for key, value in options.items():
        if key not in TRAIN_OPTIONS:
            raise ValueError(f"{where}: train.{key} is not a sweep option; known: {', '.join(sorted(TRAIN_OPTIONS))}")
        if key in _STEP_OPTIONS and isinstance(value, str):
            value = parse_steps(value)
        if isinstance(value, bool) or not isinstance(value, TRAIN_OPTIONS[key]):
            raise ValueError(f"{where}: train.{key} must be {TRAIN_OPTIONS[key]}, got {value!r}")
        out[key] = value
    return out


def _mapping(value: Any, what: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ValueError(f"{what} must be a mapping, got {value!r}")
    return dict(value)


# ------------------------------------------------------------------------------------------------ groups, presets


@dataclass(frozen=True)
class Group:
    """One block of a grid: every env × schedule × seed at one budget and recipe."""

    envs: tuple[tuple[str, dict[str, Any]], ...]
    schedules: tuple[str, ...]
    seeds: tuple[int, ...]
    steps: int | None
    recipe: str = "default"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    train: dict[str, Any] = field(default_factory=dict)
    probes: tuple[str, ...] = ()


@dataclass(frozen=True)
class Preset:
    """A loaded preset: its groups and defaults (see the module docstring)."""

    name: str
    path: Path | None
    groups: tuple[Group, ...]
    description: str = ""
    wall_time: str = ""
    cpus_per_trial: int = 1
    analysis: Analysis | None = None
    """The pre-registered analysis (preset key ``analysis``), None where the preset declares none."""


def preset_path(name_or_path: str) -> Path:
    """The YAML behind a built-in preset name or a path.

    :raises ValueError: neither a built-in name nor an existing file (the message lists the names).
    """
    if name_or_path in PRESETS:
        return Path(__file__).with_name("presets") / PRESETS[name_or_path]
    path = Path(name_or_path)
    if not path.is_file():
        raise ValueError(f"--preset: {name_or_path!r} is neither a preset ({', '.join(PRESETS)}) nor a YAML file")
    return path


def _env_entries(value: Any, where: str) -> tuple[tuple[str, dict[str, Any]], ...]:
    if isinstance(value, str):
        return tuple(parse_env_list(value, f"{where}: envs"))
    if not isinstance(value, Sequence) or not value:
        raise ValueError(f"{where}: envs must be a non-empty list of ids or {{id, kwargs}} mappings")
    out = []
    for entry in value:
        if isinstance(entry, str):
            out.extend(parse_env_list(entry, f"{where}: envs"))
        elif isinstance(entry, Mapping) and isinstance(entry.get("id"), str) and set(entry) <= {"id", "kwargs"}:
            out.append((entry["id"], _mapping(entry.get("kwargs"), f"{where}: kwargs of {entry['id']}")))
        else:
            raise ValueError(f"{where}: env entry {entry!r} must be an id or a mapping with 'id' and 'kwargs'")
    return tuple(out)


def _resolve_recipe(recipe: Any, base: Path | None, where: str) -> str:
    from tolman.agents.train.recipes import BUILTIN_RECIPES

    if not isinstance(recipe, str) or not recipe:
        raise ValueError(f"{where}: recipe must be a name ({', '.join(BUILTIN_RECIPES)}) or a YAML path")
    if recipe in BUILTIN_RECIPES or base is None or Path(recipe).is_absolute():
        return recipe
    return str((base.parent / recipe).resolve())  # a relative recipe path is relative to its preset


def load_preset(name_or_path: str) -> Preset:
    """Load and check a preset's structure (env ids, schedules and recipes are checked by :func:`validate`).

    :raises ValueError: unreadable YAML, unknown keys, or a malformed axis; the message names the file.
    """
    path = preset_path(name_or_path)
    where = f"preset {str(path)!r}"
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"cannot read {where}: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, Mapping) or not isinstance(data.get("grid"), list) or not data["grid"]:
        raise ValueError(f"{where} must be a mapping with a non-empty 'grid' list")
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown}; known: {sorted(_TOP_KEYS)}")
    top_kwargs = _mapping(data.get("env_kwargs"), f"{where}: env_kwargs")
    top_train = _train_options(data.get("train"), where)
    top_recipe = data.get("recipe", "default")
    top_probes = parse_probes(data.get("probes"), f"{where}: probes")
    groups = []
    for i, raw in enumerate(data["grid"]):
        gwhere = f"{where} grid[{i}]"
        if not isinstance(raw, Mapping):
            raise ValueError(f"{gwhere} must be a mapping")
        unknown = sorted(set(raw) - _GROUP_KEYS)
        if unknown:
            raise ValueError(f"{gwhere}: unknown keys {unknown}; known: {sorted(_GROUP_KEYS)}")
        for key in ("envs", "schedules", "seeds"):
            if key not in raw:
                raise ValueError(f"{gwhere}: missing {key!r}")
        steps = raw.get("steps", data.get("steps"))
        groups.append(Group(
            envs=_env_entries(raw["envs"], gwhere),
            schedules=parse_schedules(raw["schedules"], f"{gwhere}: schedules"),
            seeds=parse_seeds(raw["seeds"], f"{gwhere}: seeds"),
            steps=None if steps is None else _steps(steps, f"{gwhere}: steps"),
            recipe=_resolve_recipe(raw.get("recipe", top_recipe), path, gwhere),
            env_kwargs={**top_kwargs, **_mapping(raw.get("env_kwargs"), f"{gwhere}: env_kwargs")},
            train={**top_train, **_train_options(raw.get("train"), gwhere)},
            probes=parse_probes(raw["probes"], f"{gwhere}: probes") if "probes" in raw else top_probes,
        ))
    cpus = positive_int(f"{where}: cpus_per_trial", data.get("cpus_per_trial", 1))
    analysis = parse_analysis(data.get("analysis"), f"{where}: analysis",
                              schedules=[s for g in groups for s in g.schedules])
    name = next((k for k, v in PRESETS.items() if name_or_path in (k, v)), path.stem)
    return Preset(name, path, tuple(groups), str(data.get("description", "")), str(data.get("wall_time", "")), cpus,
                  analysis)


def override(
    groups: Iterable[Group],
    *,
    envs: Sequence[tuple[str, dict[str, Any]]] | None = None,
    schedules: Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    steps: int | None = None,
    recipe: str | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    probes: Sequence[str] | None = None,
) -> tuple[Group, ...]:
    """Command-line overrides of a preset's groups.

    ``envs`` keeps only the env entries whose id is listed (with kwargs in ``[...]``: only entries with exactly
    those kwargs); the other arguments replace that axis in every group (``env_kwargs`` is merged on top).

    :raises ValueError: an ``envs`` entry that matches nothing in the preset (the message lists what it has).
    """
    groups = list(groups)
    if envs is not None:
        available = [e for g in groups for e in g.envs]
        for env_id, kwargs in envs:
            if not any(i == env_id and (not kwargs or k == kwargs) for i, k in available):
                have = ", ".join(dict.fromkeys(env_label(i, k) for i, k in available))
                raise ValueError(f"--envs: {env_id}{kwargs or ''} is not in the preset (it has: {have})")

        def wanted(entry: tuple[str, dict[str, Any]]) -> bool:
            return any(entry[0] == i and (not k or entry[1] == k) for i, k in envs)

        groups = [replace(g, envs=tuple(e for e in g.envs if wanted(e))) for g in groups]
        groups = [g for g in groups if g.envs]
    out = []
    for g in groups:
        out.append(replace(
            g,
            schedules=tuple(schedules) if schedules is not None else g.schedules,
            seeds=tuple(seeds) if seeds is not None else g.seeds,
            steps=steps if steps is not None else g.steps,
            recipe=recipe if recipe is not None else g.recipe,
            env_kwargs={**g.env_kwargs, **(env_kwargs or {})},
            probes=tuple(probes) if probes is not None else g.probes,
        ))
    return tuple(out)


def expand(groups: Iterable[Group]) -> list[Trial]:
    """The trials of ``groups``, seed-major (see the module docstring); identical repeats are dropped.

    :raises ValueError: a group without a budget, or two different trials with the same name.
    """
    indexed = []
    for gi, group in enumerate(groups):
        if group.steps is None:
            raise ValueError("steps: no budget given (set steps in the preset or pass --steps)")
        for si, seed in enumerate(group.seeds):
            for ei, (env_id, kwargs) in enumerate(group.envs):
                for ci, schedule in enumerate(group.schedules):
                    trial = Trial(env_id, dict(kwargs), schedule, seed, group.steps, group.recipe,
                                  dict(group.env_kwargs), dict(group.train), group.probes)
                    indexed.append(((si, gi, ei, ci), trial))
    trials: dict[str, Trial] = {}
    for _, trial in sorted(indexed, key=lambda item: item[0]):
        seen = trials.get(trial.name)
        if seen is not None and seen != trial:
            raise ValueError(f"two different trials are both named {trial.name!r} (same env, kwargs, schedule and "
                             "seed but another budget, recipe or option); give them separate sweeps")
        trials.setdefault(trial.name, trial)
    if not trials:
        raise ValueError("the grid is empty")
    return list(trials.values())


def validate(trials: Sequence[Trial]) -> dict[str, Schedule]:
    """Check every env id, schedule and recipe of ``trials`` before anything runs (each distinct value once), and
    return each trial's resolved schedule by trial name: the spec parsed for the trial's env and budget, C points
    scaled (:func:`~tolman.agents.train.transition_points.schedule_for_env`).

    This is the one place a sweep resolves its specs; :func:`~tolman.agents.sweep.runner.run_sweep` records the
    result in ``.sweep/plan.json``. (Each trial's ``train()`` still resolves its own from the spec string, since
    :class:`~tolman.agents.train.config.TrainConfig` takes one; the manifest records what it trained.)

    :raises ValueError: the first bad one, named.
    """
    from tolman.agents.train.envs import check_env_id, spec_less_observation_space
    from tolman.agents.train.recipes import load_recipe
    from tolman.agents.train.transition_points import schedule_for_env

    bare: dict[str, str] = {}
    parsed: dict[tuple[str, str, int, bool], Schedule] = {}
    recipes: dict[tuple[str, str], Recipe] = {}
    resolved: dict[str, Schedule] = {}
    for trial in trials:
        if trial.env_id not in bare:
            bare[trial.env_id] = check_env_id(trial.env_id)
        env = bare[trial.env_id]
        try:
            # A trial under --potential gets the C points `tolman train` gives it (the testbeds' paper budgets).
            wrapped = trial.train_options.get("potential") is not None
            key = (env, trial.schedule, trial.steps, wrapped)
            if key not in parsed:
                parsed[key] = schedule_for_env(trial.schedule, env, trial.steps, wrapped=wrapped)
            if (env, trial.recipe) not in recipes:  # the section `tolman train` picks (`vector` for a flat Box)
                space = spec_less_observation_space(env, trial.all_env_kwargs)
                recipes[(env, trial.recipe)] = load_recipe(trial.recipe, env, observation_space=space)
        except ValueError as exc:
            raise ValueError(f"trial {trial.name}: {exc}") from None
        resolved[trial.name] = parsed[key]
    _check_env_kwargs(trials, bare, resolved, recipes)
    return resolved


def _check_env_kwargs(trials: Sequence[Trial], bare: Mapping[str, str], resolved: Mapping[str, Schedule],
                      recipes: Mapping[tuple[str, str], Recipe]) -> None:
    """Build each distinct env of ``trials`` (id, recipe and kwargs) once in this process, as ``tolman train`` does
    before its first file: a kwarg the env refuses fails here, not in every trial's worker.

    :raises ValueError: the env's own error (an unknown key: gym.make's TypeError), naming ``--env-kwargs`` and
        the trial.
    """
    from tolman.agents.rundir.files import canonical_json
    from tolman.agents.train.trainer import check_env_builds, training_env_kwargs
    from tolman.wrappers import RewardWrapperSpec

    seen: set[tuple[str, str, str, str | None, str | None]] = set()
    for trial in trials:
        env, kwargs = bare[trial.env_id], trial.all_env_kwargs
        potential, success = trial.train_options.get("potential"), trial.train_options.get("success")
        key = (env, trial.recipe, canonical_json(kwargs), potential, success)
        if key in seen:
            continue
        seen.add(key)
        recipe = recipes[(env, trial.recipe)]  # loaded once by validate()
        wrapper = None if potential is None else RewardWrapperSpec(potential, recipe.gamma, success)
        final = training_env_kwargs(env, recipe, kwargs, wrapper)
        stages = resolved[trial.name].stages
        try:
            if wrapper is not None:
                wrapper.check()  # a potential that does not load fails the sweep, naming --potential
            check_env_builds(env, {**final, "reward": stages[0]}, wrapper=wrapper, modes=stages[1:])
        except ValueError as exc:
            raise ValueError(f"--env-kwargs: trial {trial.name}: {exc}") from None
