"""``evaluate_agent()``: an agent ``tolman train`` did not train, under the trainer's own evaluation protocol, into a
RUN_DIR that ``tolman leaderboard`` reads like a trained run's.

The episodes are the trainer's: :class:`~tolman.agents.train.evaluation.HeldOutEvaluator` (one implementation for
both) builds the spec's held-out split, the run's episode limit and tight limit, and runs the per-goal seeded
episodes of :func:`~tolman.agents.train.evaluation.eval_seed` of ``--seed``, recording unfinished ones. RUN_DIR
layout::

    manifest.json   what was evaluated (trainer "external", the policy, env, protocol, versions), status complete
    eval.csv        the trainer's columns (EVAL_COLUMNS); one row group per evaluated step

**The manifest of an external run** has a trained run's fields (:func:`tolman.agents.train.manifest.initial_manifest`)
where they mean the same, and says what differs:

* ``trainer: "external"``; ``policy``: one line on what ``--policy`` named; ``config`` = the run's identity: the
  five a trained run has (``env_id``, ``schedule``, ``seed``, ``steps``, ``recipe``) plus ``policy``,
  ``checkpoints``, ``env_kwargs``, ``episodes``, ``deterministic``. Re-running the same identity into its RUN_DIR
  evaluates again and replaces the files; anything else in a non-empty RUN_DIR is refused;
* ``recipe``: ``external:<label>`` in ``config`` (its own leaderboard cell; the same label pools seeds of one
  agent) and, in full, ``{"name", "external": true, "policy", "env_kwargs"}``, where ``env_kwargs`` is the frame
  read off a model's observation space (the leaderboard's ``kwargs`` column leaves a recipe's frame out, as for
  a trained run);
* ``schedule``: ``spec`` ``external`` (or ``external:<anything>``) with ``stages: []`` and no switches: the
  leaderboard lists it beside the tolman schedules and never counts it as S2D. A tolman schedule spec
  (``--schedule s2d-c1 --steps 250k``, for an agent trained under it elsewhere) is resolved as the trainer would;
* ``steps`` and ``num_timesteps``: the training steps the user declares (``--steps``; 0 for a fixed policy), a
  single model's own ``num_timesteps``, or the last step of a ``--checkpoints`` series;
* no ``sessions``: an evaluation's wall time is not a training time, so the leaderboard's ``wall_s`` is empty.
"""

from __future__ import annotations

import glob
import json
import re
import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tolman.agents.evaluate.policies import load_policy, load_sb3_model
from tolman.agents.rundir.files import atomic_write_csv, atomic_write_json, canonical_json
from tolman.agents.rundir.lock import LOCK_NAME, run_dir_lock
from tolman.validation import positive_int

__all__ = ["EXTERNAL_SCHEDULE", "EvaluateResult", "checkpoint_series", "evaluate_agent"]

#: The schedule label of an agent whose training schedule tolman does not know.
EXTERNAL_SCHEDULE = "external"

_STEP_IN_NAME = re.compile(r"step_(\d+)")
_SIDECAR = "steps.json"


@dataclass
class EvaluateResult:
    """What :func:`evaluate_agent` returns."""

    run_dir: Path
    steps: list[int]
    rows: list[dict[str, Any]]
    manifest: dict[str, Any]


def checkpoint_series(pattern: str) -> list[tuple[int, Path]]:
    """``(step, file)`` of every file ``pattern`` (a glob) matches, by step: the step from a ``steps.json``
    next to the file (``{file name: step}``) where it names the file, else ``step_<N>`` in the file name.

    :raises ValueError: naming ``--checkpoints``: no match, a file without a step, or two files of one step.
    """
    files = sorted(Path(p) for p in glob.glob(pattern) if Path(p).is_file() and Path(p).name != _SIDECAR)
    if not files:
        raise ValueError(f"--checkpoints {pattern}: no files match")
    sidecars: dict[Path, dict[str, Any]] = {}
    series: dict[int, Path] = {}
    for path in files:
        folder = path.parent
        if folder not in sidecars:
            sidecar = folder / _SIDECAR
            try:
                sidecars[folder] = json.loads(sidecar.read_text()) if sidecar.is_file() else {}
            except (OSError, ValueError) as exc:
                raise ValueError(f"--checkpoints: cannot read {sidecar}: {exc}") from None
            if not isinstance(sidecars[folder], dict):
                raise ValueError(f"--checkpoints: {sidecar} must be a JSON object {{file name: step}}")
        named = sidecars[folder].get(path.name)
        match = _STEP_IN_NAME.search(path.stem)
        if named is not None:
            step = positive_int(f"--checkpoints: {folder / _SIDECAR}[{path.name!r}]", named, allow_zero=True)
        elif match:
            step = int(match.group(1))
        else:
            raise ValueError(f"--checkpoints: {path} has no step: name it step_<N>.zip or list it in "
                             f"{folder / _SIDECAR}")
        if step in series:
            raise ValueError(f"--checkpoints: {series[step]} and {path} are both step {step}")
        series[step] = path
    return sorted(series.items())


def _schedule(spec: str, env_id: str, steps: int) -> dict[str, Any]:
    """The manifest's ``schedule`` for ``--schedule`` (see the module docstring)."""
    if spec == EXTERNAL_SCHEDULE or spec.startswith(EXTERNAL_SCHEDULE + ":"):
        return {"spec": spec, "name": spec, "stages": [], "switch_steps": [], "intrinsic": None,
                "external": True}
    if steps <= 0:
        raise ValueError(f"--schedule {spec}: a tolman schedule needs the training budget (--steps); an unknown "
                         f"one is written {EXTERNAL_SCHEDULE}:<name>")
    from tolman.agents.train.transition_points import schedule_for_env

    try:
        schedule = schedule_for_env(spec, env_id, steps)
    except ValueError as exc:
        raise ValueError(f"--schedule {spec}: {exc} (an agent trained under a schedule tolman does not know: "
                         f"{EXTERNAL_SCHEDULE}:<name>)") from None
    return {"spec": spec, **schedule.to_dict(), "external": True}


def _image_space(space: Any) -> Any:
    """The first 3-D Box of an observation space (itself, or a value of a Dict space); None without one."""
    from gymnasium import spaces

    if isinstance(space, spaces.Dict):
        return next((s for s in (_image_space(v) for v in space.spaces.values()) if s is not None), None)
    return space if isinstance(space, spaces.Box) and len(space.shape) == 3 else None


def _model_view(space: Any) -> Any:
    """An env's observation space as an SB3 model stores it: image spaces channels-first (SB3 wraps image envs in
    VecTransposeImage while training, and ``predict`` transposes ``HxWxC`` frames back)."""
    from gymnasium import spaces
    from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
    from stable_baselines3.common.vec_env import VecTransposeImage

    if isinstance(space, spaces.Dict):
        return spaces.Dict({k: _model_view(v) for k, v in space.spaces.items()})
    if is_image_space(space) and not is_image_space_channels_first(space):
        return VecTransposeImage.transpose_space(space)
    return space


def _frame_for(model: Any, env_id: str, given: dict[str, Any]) -> dict[str, Any]:
    """The env kwargs that give the frame a model was trained on (the image in its observation space, ``CxHxW``
    as SB3 stores it or ``HxWxC``), where the env takes ``obs_width`` / ``obs_height`` and ``--env-kwargs``
    names neither."""
    from stable_baselines3.common.preprocessing import is_image_space_channels_first

    from tolman.agents.train.envs import env_accepts

    image = _image_space(model.observation_space)
    if "obs_width" in given or "obs_height" in given or image is None:
        return {}
    if not (env_accepts(env_id, "obs_width") and env_accepts(env_id, "obs_height")):
        return {}
    first = image.shape[0] in (1, 3, 4) and is_image_space_channels_first(image)
    height, width = image.shape[1:] if first else image.shape[:2]
    return {"obs_width": int(width), "obs_height": int(height)}


def _check_spaces(model: Any, venv: Any, spec: str) -> None:
    seen = model.observation_space
    if seen not in (venv.observation_space, _model_view(venv.observation_space)) or model.action_space != \
            venv.action_space:
        raise ValueError(f"--policy {spec}: the model was trained on other spaces than the env's (observations "
                         f"{model.observation_space} vs {venv.observation_space}, actions {model.action_space} vs "
                         f"{venv.action_space}); give the env's frame with --env-kwargs")


def _check_run_dir(out: Path, config: dict[str, Any]) -> bool:
    """Whether ``out`` already exists. A non-empty ``out`` must be an earlier ``tolman evaluate`` run of
    ``config``.

    :raises ValueError: it is a file, or a non-empty folder that is not such a run.
    """
    from tolman.agents.rundir.results import read_manifest

    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file, not a RUN_DIR")
    if not out.is_dir():
        return False
    if not [p for p in out.iterdir() if p.name != LOCK_NAME]:
        return True
    try:
        manifest = read_manifest(out / "manifest.json")
    except ValueError:
        manifest = None
    if manifest is None or manifest.get("trainer") != "external":
        raise ValueError(f"--out {out} is not empty and is not a tolman evaluate RUN_DIR; choose another --out")
    if canonical_json(manifest.get("config")) != canonical_json(config):
        old = manifest.get("config") or {}
        differ = sorted(k for k in set(old) | set(config)
                        if canonical_json(old.get(k)) != canonical_json(config.get(k)))
        raise ValueError(f"--out {out} holds a tolman evaluate run of another config (differs in "
                         f"{', '.join(differ)}); choose another --out")
    return True


def _run_manifest(model_file: Path) -> dict[str, Any] | None:
    """The manifest of the tolman RUN_DIR that holds ``model_file`` (in ``RUN_DIR/checkpoints/`` or ``RUN_DIR/``);
    None outside one."""
    from tolman.agents.rundir.results import read_manifest

    for folder in (model_file.parent, model_file.parent.parent):
        try:
            manifest = read_manifest(folder / "manifest.json")
        except ValueError:  # unreadable: not a run this can follow
            continue
        if manifest is not None and "format" in manifest:  # every tolman manifest has one
            return manifest
    return None


def _protocol_version(model_files: Sequence[Path]) -> int:
    """The evaluation protocol version of the tolman run that wrote ``model_files`` (its manifest's), so that its
    checkpoints evaluate as the trainer evaluated them; the newest version for files outside a RUN_DIR, or none.

    :raises ValueError: the files come from runs of different versions.
    """
    from tolman.agents.train.evaluation import run_protocol_version

    versions = {path: run_protocol_version(_run_manifest(path)) for path in model_files}
    if len(set(versions.values())) > 1:
        raise ValueError(f"--checkpoints: the files come from runs evaluated under different protocol versions "
                         f"({', '.join(f'{p}: {v}' for p, v in versions.items())}); evaluate each run alone")
    return next(iter(versions.values()), run_protocol_version(None))


def _remove_if_ours(out: Path, existed: bool) -> None:
    """Undo a RUN_DIR this call created but wrote nothing into (only its lock file)."""
    if existed or not out.is_dir():
        return
    if [p for p in out.iterdir() if p.name != LOCK_NAME]:
        return
    shutil.rmtree(out, ignore_errors=True)


def evaluate_agent(
    env_id: str,
    out: Path,
    *,
    policy: str | None = None,
    checkpoints: str | None = None,
    episodes: int = 12,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    steps: int | None = None,
    schedule: str = EXTERNAL_SCHEDULE,
    label: str | None = None,
    deterministic: bool = False,
    progress: bool = False,
) -> EvaluateResult:
    """Evaluate ``policy`` (or each model of the ``checkpoints`` glob) on ``env_id``'s held-out split into ``out``.

    :param policy: ``--policy`` (:mod:`tolman.agents.evaluate.policies`); exclusive with ``checkpoints``.
    :param checkpoints: a glob of SB3 model zips, one evaluation each (:func:`checkpoint_series`). Model files
        in a tolman RUN_DIR are evaluated under that run's protocol version, so they give the trainer's rows.
    :param episodes: episodes per evaluation, rounded as the trainer rounds them
        (:func:`~tolman.agents.train.evaluation.eval_protocol`).
    :param seed: the run's seed; the episodes are :func:`~tolman.agents.train.evaluation.eval_seed`'s of it, as
        for a trained run of this seed.
    :param env_kwargs: env kwargs (the variant, e.g. ``held_out_goal``; ``max_episode_steps``).
    :param steps: training steps behind the agent (default: 0 for a fixed policy, a model's ``num_timesteps``,
        a series' last step).
    :param schedule: the training schedule's label (see the module docstring).
    :param label: the agent's name in the leaderboard (``external:<label>``).
    :param deterministic: greedy actions of a model (default: sampled, as the default recipe evaluates).
    :raises ValueError: bad input, a bad policy (naming ``--policy``), or a RUN_DIR it must not write into.
    """
    from tolman.agents.rundir.git_state import git_info
    from tolman.agents.train.envs import check_env_id
    from tolman.agents.train.evaluation import EVAL_COLUMNS, HeldOutEvaluator
    from tolman.agents.train.manifest import MANIFEST_FORMAT, eval_env_record, hardware_info, now_iso, package_versions

    if (policy is None) == (checkpoints is None):
        raise ValueError("give one of --policy or --checkpoints")
    bare = check_env_id(env_id)
    episodes = positive_int("--episodes", episodes)
    seed = positive_int("--seed", seed, allow_zero=True)
    if steps is not None:
        steps = positive_int("--steps", steps, allow_zero=True)
    user_kwargs = dict(env_kwargs or {})
    out = Path(out)

    series: list[tuple[int, Path]] = []
    if checkpoints is not None:
        series = checkpoint_series(checkpoints)
        source = load_policy(str(series[0][1]), label=label)
        if source.kind != "sb3":
            raise ValueError(f"--checkpoints {checkpoints}: files must be stable-baselines3 model zips")
        first_model = load_sb3_model(series[0][1], str(series[0][1]))
    else:
        assert policy is not None
        source = load_policy(policy, label=label)
        first_model = load_sb3_model(Path(policy), policy) if source.kind == "sb3" else None
    if deterministic and source.kind != "sb3":
        raise ValueError(f"--deterministic applies to model files; --policy {source.spec} chooses its own actions")
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._+@=-]*", source.label):
        raise ValueError(f"--label {source.label!r}: use letters, digits and . _ + @ = - only (it names a "
                         "leaderboard cell)")

    frame = _frame_for(first_model, bare, user_kwargs) if first_model is not None else {}
    run_kwargs = {**frame, **user_kwargs}
    if series:
        plan: list[tuple[int, Path | None]] = list(series)
        declared = series[-1][0] if steps is None else steps
    elif first_model is not None:
        plan = [(int(first_model.num_timesteps) if steps is None else steps, Path(str(policy)))]
        declared = plan[0][0]
    else:
        plan = [(0 if steps is None else steps, None)]
        declared = plan[0][0]
    recipe_name = f"external:{source.label}"
    config = {"env_id": env_id, "schedule": schedule, "seed": seed, "steps": declared, "recipe": recipe_name,
              "policy": policy, "checkpoints": checkpoints, "env_kwargs": user_kwargs, "episodes": episodes,
              "deterministic": bool(deterministic)}
    schedule_info = _schedule(schedule, bare, declared)
    existed = _check_run_dir(out, config)

    models = [p for _, p in series] if series else [Path(policy)] if first_model is not None else []
    evaluator = HeldOutEvaluator.for_run(bare, run_kwargs, episodes=episodes, deterministic=deterministic,
                                         run_seed=seed, csv_path=out / "eval.csv", version=_protocol_version(models))
    started = now_iso()
    manifest: dict[str, Any] = {
        "format": MANIFEST_FORMAT,
        "run_name": out.name,
        "trainer": "external",
        "policy": source.description,
        "config": config,
        "env": {"id": bare, "kwargs": run_kwargs, "max_episode_steps": evaluator.max_episode_steps},
        "eval_env": eval_env_record(evaluator.split, run_kwargs),
        "evaluation": evaluator.protocol.to_dict(),
        "schedule": schedule_info,
        "seed": seed,
        "steps": declared,
        "num_timesteps": declared,
        "recipe": {"name": recipe_name, "external": True, "policy": source.description, "env_kwargs": frame},
        "checkpoints": [p.name for _, p in series],
        "versions": package_versions(),
        "git": git_info(),
        "hardware": hardware_info("cpu"),
        "status": "running",
        "resumable": False,
        "created_at": started,
    }
    rows: list[dict[str, Any]] = []
    evaluated: list[int] = []
    try:
        with run_dir_lock(out):
            try:
                venv = evaluator.venv
                for step, path in plan:
                    if first_model is not None:
                        model = first_model if path == plan[0][1] else load_sb3_model(path, str(path))
                        _check_spaces(model, venv, source.spec if not series else str(path))
                    else:
                        model = None
                    actor = source.actor(evaluator.protocol.lanes, venv.observation_space, venv.action_space,
                                         evaluator.seed, model=model, deterministic=deterministic)
                    rows.extend(evaluator.measure(step, actor))
                    evaluated.append(step)
                    if progress:
                        print(f"evaluated step {step} ({len(evaluated)} of {len(plan)})", file=sys.stderr)
                    if len(evaluated) < len(plan):  # a series: its curve so far, in case it is stopped
                        atomic_write_csv(out / "eval.csv", rows, EVAL_COLUMNS)
                        atomic_write_json(out / "manifest.json", {**manifest, "updated_at": now_iso()})
            finally:
                evaluator.close()
            atomic_write_csv(out / "eval.csv", rows, EVAL_COLUMNS)
            finished = now_iso()
            manifest.update(status="complete", updated_at=finished, finished_at=finished)
            atomic_write_json(out / "manifest.json", manifest)
    except BaseException as exc:
        if not evaluated:
            _remove_if_ours(out, existed)
        elif out.is_dir() and (out / "manifest.json").is_file():
            atomic_write_json(out / "manifest.json", {**manifest, "status": "failed", "updated_at": now_iso(),
                                                      "error": " ".join(str(exc).split())[:500]})
        raise
    return EvaluateResult(out, evaluated, rows, manifest)


def describe(result: EvaluateResult, goals: Sequence[str] = ("held_out", "all")) -> str:
    """One line per evaluated step: success of the goal groups ``goals`` it has."""
    lines = []
    for step in result.steps:
        mine = {r["goal"]: r for r in result.rows if r["step"] == step}
        parts = [f"{g} success {mine[g]['success_rate']:.3f} (within {mine[g]['tight_limit']}: "
                 f"{mine[g]['success_tight']:.3f}, {mine[g]['n_unfinished']} unfinished)"
                 for g in goals if g in mine]
        lines.append(f"step {step}: " + "; ".join(parts))
    return "\n".join(lines)
