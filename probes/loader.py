"""The public loader: everything a probe (or a notebook) needs from a RUN_DIR, and nothing else.

::

    from tolman.probes import load_run
    run = load_run("runs/roomseen-s2d")                  # manifest, checkpoints in order
    agent = run.load(run.steps[-1]); env = run.make_env()  # a model and the run's env, recorded kwargs

Envs are built only from what the manifest records (``env.id``/``env.kwargs``, ``eval_env.id``/``eval_env.kwargs``);
an id may be Gymnasium's ``module:Id`` form, which ``gym.make`` imports. Loading never writes: a checkpoint is read
into memory and the file is left as it was.

**External runs** (``tolman evaluate``, manifest ``trainer: "external"``) open as an :class:`ExternalRun`: no
``checkpoints/`` folder, and one "checkpoint" per model the run evaluated. A policy (``random``, ``module:Factory``,
``file.py:Factory``) is one entry at the run's ``num_timesteps`` (0 for a fixed policy), loaded as an
:class:`ExternalAgent` that the behaviour probes roll out through its ``reset(seed)``/``act(obs, info)``; an SB3
zip (``config.policy``) or a series of them (``config.checkpoints``) is loaded as a trained checkpoint is, so a
recurrent one is probed like a trained run. Paths in the manifest are as ``tolman evaluate`` was given them
(relative to the directory it ran in). Probes that need hidden states or the PPO loss
(:meth:`ProbeRun.require_hidden_states`) refuse an external run without a recurrent SB3 checkpoint.
"""

from __future__ import annotations

import json
import sys
import zipfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from sb3_contrib import RecurrentPPO
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
from stable_baselines3.common.vec_env import VecTransposeImage
from tqdm import tqdm

import tolman  # noqa: F401  (registers the Tolman/* ids)
from tolman.agents.rundir.checkpoints import (
    MODEL_MEMBERS,
    check_archive,
    list_checkpoints,
    read_vecnormalize,
    step_in_name,
)

__all__ = ["Agent", "CheckpointError", "ExternalAgent", "ExternalRun", "ProbeRun", "Transition", "as_run",
           "learner_observation_space", "load_run"]


class CheckpointError(ValueError):
    """A checkpoint that cannot be probed: unreadable, not a RecurrentPPO zip, or trained on other spaces."""


@dataclass(frozen=True)
class Transition:
    """One reward switch of a run: the schedule's step ``nominal`` and the steps at which the first and the
    last env actually switched (``first``/``last``; equal to ``nominal`` when the manifest records none)."""

    stage: int
    mode: str
    nominal: int
    first: int
    last: int


@dataclass
class Agent:
    """A loaded checkpoint: the model, its step, and the observation normaliser it was trained with."""

    step: int
    path: Path
    model: RecurrentPPO
    vecnormalize: Any | None = None

    def prepare_obs(self, obs: Any) -> Any:
        """Raw env observations (one or a batch) as the learner saw them (VecNormalize applied if it was used)."""
        if self.vecnormalize is not None and getattr(self.vecnormalize, "norm_obs", False):
            return self.vecnormalize.normalize_obs(obs)
        return obs

    def obs_tensor(self, obs: Any) -> Any:
        """Raw env observations (one or a batch) as the policy's input tensor: :meth:`prepare_obs`, then
        ``policy.obs_to_tensor`` (channel-first images, batch dimension)."""
        return self.model.policy.obs_to_tensor(self.prepare_obs(obs))[0]

    def zero_state(self) -> tuple[torch.Tensor, torch.Tensor]:
        """A zero ``(h, c)`` LSTM state for one env, ``(layers, 1, hidden)`` each: the state before a rollout."""
        zeros = torch.zeros(self.model.policy.lstm_hidden_state_shape, dtype=torch.float32)
        return zeros, zeros.clone()

    def normalize_reward(self, reward: np.ndarray) -> np.ndarray:
        """Rewards scaled as the learner saw them (VecNormalize's ``norm_reward``), else unchanged."""
        if self.vecnormalize is not None and getattr(self.vecnormalize, "norm_reward", False):
            return np.asarray(self.vecnormalize.normalize_reward(reward))
        return reward


@dataclass
class ExternalAgent:
    """An external run's policy (``random``, ``module:Factory``, ``file.py:Factory``): no model, no hidden states;
    :func:`tolman.probes.trajectory.play_episodes` rolls it out through ``reset(seed)``/``act(obs, info)``.

    :ivar source: the resolved ``--policy`` (:func:`tolman.agents.evaluate.policies.load_policy`).
    """

    step: int
    source: Any
    path: Path | None = None


def learner_observation_space(space: gym.Space) -> gym.Space:
    """The observation space a SB3 learner stores for an env with ``space``: channel-last images become
    channel-first, as ``VecTransposeImage`` does when SB3 wraps the env."""
    if isinstance(space, spaces.Dict):
        needs = any(is_image_space(s) and not is_image_space_channels_first(s) for s in space.spaces.values())
        if not needs:
            return space
        return spaces.Dict({k: (VecTransposeImage.transpose_space(s, k) if is_image_space(s) else s)
                            for k, s in space.spaces.items()})
    if is_image_space(space) and not is_image_space_channels_first(space):
        return VecTransposeImage.transpose_space(space)
    return space


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def warn(message: str) -> None:
    """A one-line warning on stderr (a skipped checkpoint, a fallback trajectory)."""
    print(f"tolman: warning: {message}", file=sys.stderr, flush=True)


class ProbeRun:
    """A RUN_DIR written by ``tolman train``, opened read-only.

    :ivar run_dir: the directory.
    :ivar manifest: ``manifest.json`` as a dict.
    :ivar checkpoints: ``(step, path)`` of every ``checkpoints/step_<N>.zip``, oldest first.
    """

    def __init__(self, run_dir: Path, manifest: dict[str, Any], checkpoints: list[tuple[int, Path]]) -> None:
        self.run_dir = Path(run_dir)
        self.manifest = manifest
        self.checkpoints = checkpoints

    # ------------------------------------------------------------------------------------------ facts
    @property
    def name(self) -> str:
        return str(self.manifest.get("run_name") or self.run_dir.name)

    @property
    def label(self) -> str:
        """``run name (schedule)``, for legends."""
        schedule = (self.manifest.get("schedule") or {}).get("spec") or (self.manifest.get("config") or {}).get(
            "schedule")
        return f"{self.name} ({schedule})" if schedule else self.name

    @property
    def steps(self) -> list[int]:
        return [step for step, _ in self.checkpoints]

    @property
    def env_id(self) -> str:
        return str(self.manifest["env"]["id"])

    @property
    def seed(self) -> int:
        return int(self.manifest.get("seed", 0))

    @property
    def probe_dir(self) -> Path:
        """Where probes write their files: ``RUN_DIR/probes``."""
        return self.run_dir / "probes"

    def env_spec(self, split: str = "train") -> tuple[str, dict[str, Any]]:
        """``(id, kwargs)`` of the training env (``split="train"``) or its held-out split (``"eval"``)."""
        if split == "train":
            entry = self.manifest["env"]
        elif split == "eval":
            entry = self.manifest.get("eval_env") or self.manifest["env"]
        else:
            raise ValueError(f"split must be 'train' or 'eval', got {split!r}")
        return str(entry["id"]), dict(entry.get("kwargs") or {})

    def make_env(self, split: str = "train", **overrides: Any) -> gym.Env:
        """The run's env (or its held-out split) with the recorded kwargs, ``overrides`` on top
        (e.g. ``reward="dense"``)."""
        env_id, kwargs = self.env_spec(split)
        return gym.make(env_id, **{**kwargs, **overrides})

    def make_eval_env(self, **overrides: Any) -> gym.Env:
        return self.make_env("eval", **overrides)

    @cached_property
    def spaces(self) -> tuple[gym.Space, gym.Space]:
        """``(observation, action)`` spaces a learner on this run's env has (images channel-first)."""
        env = self.make_env()
        try:
            return learner_observation_space(env.observation_space), env.action_space
        finally:
            env.close()

    def transitions(self) -> list[Transition]:
        """Reward switches from the manifest: the schedule's ``switch_steps`` and the recorded ``stage_switches``."""
        schedule = self.manifest.get("schedule") or {}
        stages = list(schedule.get("stages") or [])
        switches = self.manifest.get("stage_switches") or []
        out = []
        for k, nominal in enumerate(schedule.get("switch_steps") or [], start=1):
            actual = [int(e["step"]) for e in switches if int(e.get("stage", -1)) == k]
            mode = stages[k] if k < len(stages) else "?"
            out.append(Transition(k, mode, int(nominal), min(actual, default=int(nominal)),
                                  max(actual, default=int(nominal))))
        return out

    @property
    def is_external(self) -> bool:
        """Whether this is a ``tolman evaluate`` RUN_DIR (an :class:`ExternalRun`)."""
        return False

    def require_hidden_states(self, probe: str) -> None:
        """Check that ``probe`` (one that needs LSTM hidden states or the PPO loss) can run on this run: always for
        a trained run; see :class:`ExternalRun`.

        :raises ValueError: one line naming the probe, before anything is written.
        """

    # ------------------------------------------------------------------------------------------ loading
    def checkpoint_path(self, step: int) -> Path:
        for s, path in self.checkpoints:
            if s == step:
                return path
        raise ValueError(f"{self.run_dir} has no checkpoint at step {step}; it has {self.steps}")

    def load(self, checkpoint: int | Path) -> Agent:
        """Load a checkpoint (a step of this run, or a path) for probing.

        :raises CheckpointError: the zip is unreadable or corrupt, is not a RecurrentPPO model, or was trained
            on observation/action spaces other than this run's env.
        """
        path = self.checkpoint_path(checkpoint) if isinstance(checkpoint, int) else Path(checkpoint)
        step = step_in_name(path)
        step = -1 if step is None else step
        try:
            # The checkpoint format's own validation (agents/rundir/checkpoints.py), with the members a model needs:
            # a probe loads the model, so a zip without tolman's training state (a bare SB3 save) is probed too.
            with zipfile.ZipFile(path) as archive:
                vecnormalize = read_vecnormalize(archive, check_archive(archive, MODEL_MEMBERS))
            model = RecurrentPPO.load(path, device="cpu", print_system_info=False)
        except Exception as exc:  # any failure to read means "not a usable checkpoint"
            raise CheckpointError(f"checkpoint {path} is unreadable ({_one_line(exc)})") from None
        obs_space, action_space = self.spaces
        if model.observation_space != obs_space or model.action_space != action_space:
            raise CheckpointError(
                f"checkpoint {path} was trained on other spaces than {self.env_id} "
                f"(observations {model.observation_space} vs {obs_space}, actions {model.action_space} vs "
                f"{action_space})"
            )
        return Agent(step=step, path=path, model=model, vecnormalize=vecnormalize)

    def load_model(self, checkpoint: int | Path) -> RecurrentPPO:
        """Just the model of :meth:`load`."""
        return self.load(checkpoint).model

    def load_newest(self) -> Agent:
        """The newest checkpoint that loads; each newer bad one is reported (once one loads) and skipped.

        :raises CheckpointError: none loads (the message names the newest one's problem).
        """
        errors: list[tuple[int, str]] = []
        for step in reversed(self.steps):
            try:
                agent = self.load(step)
            except CheckpointError as exc:
                errors.append((step, str(exc)))
                continue
            for bad, message in errors:
                warn(f"skipping checkpoint step {bad}: {message}")
            return agent
        raise CheckpointError(f"no usable checkpoint in {self.run_dir}: {errors[0][1]}")

    def iter_load(self, steps: Sequence[int], desc: str, progress: bool = True) -> Iterator[Agent]:
        """Load each of ``steps`` in turn under a progress bar; a bad checkpoint is reported and skipped.

        :raises CheckpointError: none of them loads (then the error is the only message, no warnings before it).
        """
        if not steps:
            raise ValueError(f"--checkpoints: no checkpoint of {self.run_dir} chosen")
        pending: list[tuple[int, str]] = []  # warnings held back until one checkpoint loads
        loaded = False
        for step in tqdm(steps, desc=f"{desc} {self.name}", unit="ckpt", disable=not progress, leave=False):
            try:
                agent = self.load(step)
            except CheckpointError as exc:
                pending.append((step, str(exc)))
                if loaded:
                    warn("skipping checkpoint step {}: {}".format(*pending.pop()))
                continue
            for bad, message in pending:
                warn(f"skipping checkpoint step {bad}: {message}")
            pending, loaded = [], True
            yield agent
        if not loaded:
            raise CheckpointError(f"no usable checkpoint among steps {list(steps)} of {self.run_dir}: {pending[0][1]}")

    def select(self, spec: str = "all") -> list[int]:
        """Steps chosen by ``--checkpoints``: ``all``, ``last``, ``first,last``, ``every:K`` (every K-th, and the
        last) or a comma list of steps."""
        steps = self.steps
        spec = spec.strip()
        if spec == "all":
            return steps
        if spec.startswith("every:"):
            k = spec.removeprefix("every:")
            if not k.isdigit() or int(k) < 1:
                raise ValueError(f"--checkpoints every:K needs a positive int K, got {spec!r}")
            chosen = steps[:: int(k)]
            return chosen + ([steps[-1]] if steps[-1] not in chosen else [])
        chosen: list[int] = []
        for part in spec.split(","):
            part = part.strip()
            if part == "first":
                value = steps[0]
            elif part == "last":
                value = steps[-1]
            elif part.isdigit():
                value = int(part)
                if value not in steps:
                    raise ValueError(f"--checkpoints: {self.run_dir} has no checkpoint at step {value}; it has "
                                     f"{steps}")
            else:
                raise ValueError(f"--checkpoints must be all, last, first, every:K or comma-separated steps, "
                                 f"got {spec!r}")
            if value not in chosen:
                chosen.append(value)
        return sorted(chosen)


#: What each probe that cannot run on a policy without a recurrent model needs.
_NEEDS = {"rnn-distance": "LSTM hidden states", "map-decoding": "LSTM hidden states",
          "sharpness": "a recurrent policy's PPO loss", "landscape": "a recurrent policy's PPO loss"}


class ExternalRun(ProbeRun):
    """A RUN_DIR written by ``tolman evaluate`` (see the module docstring), opened read-only.

    :ivar checkpoints: ``(step, path)`` of each evaluated SB3 zip, or ``[(num_timesteps, None)]`` for a policy.
    :ivar policy_spec: what ``tolman evaluate`` was given (``config.policy``, else ``config.checkpoints``).
    """

    def __init__(self, run_dir: Path, manifest: dict[str, Any], checkpoints: list[tuple[int, Path | None]],
                 policy_spec: str) -> None:
        super().__init__(run_dir, manifest, checkpoints)  # type: ignore[arg-type]
        self.policy_spec = policy_spec
        self._source: Any = None
        self._recurrent: dict[Path, bool] = {}

    @property
    def is_external(self) -> bool:
        return True

    @cached_property
    def _env_observation_space(self) -> gym.Space:
        """The env's own observation space (``tolman evaluate`` accepts a model that stores it as is, too)."""
        env = self.make_env()
        try:
            return env.observation_space
        finally:
            env.close()

    def _is_recurrent(self, path: Path | None) -> bool:
        if path is None:
            return False
        if path not in self._recurrent:
            from tolman.agents.evaluate.policies import load_policy

            try:
                self._recurrent[path] = load_policy(str(path)).algo == "RecurrentPPO"
            except ValueError:
                self._recurrent[path] = False
        return self._recurrent[path]

    def require_hidden_states(self, probe: str) -> None:
        """:raises ValueError: the run evaluated a policy, or an SB3 zip that is not there or holds no LSTM policy."""
        if all(self._is_recurrent(path) for _, path in self.checkpoints):
            return
        raise ValueError(f"probe {probe}: {self.run_dir} is an external run (policy {self.policy_spec}) without a "
                         f"recurrent SB3 checkpoint; this probe needs {_NEEDS.get(probe, 'hidden states / a loss')}")

    def _policy_source(self) -> Any:
        if self._source is None:
            from tolman.agents.evaluate.policies import load_policy

            try:
                self._source = load_policy(self.policy_spec)
            except ValueError as exc:
                raise ValueError(f"RUN_DIR {self.run_dir}: cannot load the policy it evaluated ({exc}; paths are "
                                 "relative to the directory tolman evaluate ran in)") from None
        return self._source

    def checkpoint_path(self, step: int) -> Path:
        for s, path in self.checkpoints:
            if s == step:
                return path if path is not None else Path(self.policy_spec)
        raise ValueError(f"{self.run_dir} has no checkpoint at step {step}; it has {self.steps}")

    def load(self, checkpoint: int | Path) -> Any:
        """An SB3 zip as a trained checkpoint (an :class:`Agent`, RecurrentPPO or PPO), a policy as an
        :class:`ExternalAgent`."""
        if isinstance(checkpoint, int):
            self.checkpoint_path(checkpoint)  # raises for a step the run does not have
            step, path = checkpoint, dict(self.checkpoints)[checkpoint]
        else:
            path = Path(checkpoint)
            step = next((s for s, p in self.checkpoints if p == path), -1)
        if path is None:
            return ExternalAgent(step=step, source=self._policy_source())
        if not path.is_file():
            raise ValueError(f"RUN_DIR {self.run_dir}: its model {path} is not there (paths are relative to the "
                             "directory tolman evaluate ran in)")
        from tolman.agents.evaluate.policies import load_sb3_model

        try:
            with zipfile.ZipFile(path) as archive:
                vecnormalize = read_vecnormalize(archive, check_archive(archive, MODEL_MEMBERS))
            model = load_sb3_model(path, str(path))
        except Exception as exc:
            raise CheckpointError(f"checkpoint {path} is unreadable ({_one_line(exc)})") from None
        obs_space, action_space = self.spaces
        seen = model.observation_space
        if seen not in (obs_space, self._env_observation_space) or model.action_space != action_space:
            raise CheckpointError(
                f"checkpoint {path} was trained on other spaces than {self.env_id} "
                f"(observations {model.observation_space} vs {obs_space}, actions {model.action_space} vs "
                f"{action_space})"
            )
        return Agent(step=step, path=path, model=model, vecnormalize=vecnormalize)


def _external_checkpoints(run_dir: Path, manifest: dict[str, Any]) -> tuple[list[tuple[int, Path | None]], str]:
    """An external run's ``(step, SB3 zip or None)`` entries and the policy spec it was evaluated with."""
    config = manifest.get("config") or {}
    policy, pattern = config.get("policy"), config.get("checkpoints")
    step = int(manifest.get("num_timesteps") or config.get("steps") or 0)
    if pattern:
        from tolman.agents.evaluate.runner import checkpoint_series

        try:
            series = checkpoint_series(str(pattern))
        except ValueError as exc:
            raise ValueError(f"RUN_DIR {run_dir} is an external run of the models {pattern}, which cannot be read "
                             f"now ({exc}; paths are relative to the directory tolman evaluate ran in)") from None
        evaluated = set(manifest.get("checkpoints") or [])  # files the glob matched when the run was evaluated
        return [(s, p) for s, p in series if not evaluated or p.name in evaluated], str(pattern)
    if not policy:
        raise ValueError(f"RUN_DIR {run_dir}: its manifest (trainer external) names neither config.policy nor "
                         "config.checkpoints")
    policy = str(policy)
    return [(step, Path(policy) if policy.endswith(".zip") else None)], policy


def load_run(run_dir: str | Path) -> ProbeRun:
    """Open a RUN_DIR: its manifest and its checkpoints in step order (nothing is loaded yet); a ``tolman
    evaluate`` RUN_DIR opens as an :class:`ExternalRun`.

    :raises ValueError: no ``manifest.json``, an unreadable one, or no ``checkpoints/step_<N>.zip``.
    """
    run_dir = Path(run_dir)
    path = run_dir / "manifest.json"
    if not run_dir.is_dir():
        raise ValueError(f"RUN_DIR {run_dir} {'is not a directory' if run_dir.exists() else 'does not exist'}")
    if not path.is_file():
        raise ValueError(f"RUN_DIR {run_dir} has no manifest.json (not a tolman train RUN_DIR)")
    try:
        manifest = json.loads(path.read_text())
        manifest["env"]["id"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"RUN_DIR {run_dir}: cannot read manifest.json ({_one_line(exc)})") from None
    if manifest.get("trainer") == "external":
        entries, spec = _external_checkpoints(run_dir, manifest)
        return ExternalRun(run_dir, manifest, entries, spec)
    found = list_checkpoints(run_dir)
    if not found:
        raise ValueError(f"RUN_DIR {run_dir} has no checkpoints (checkpoints/step_<N>.zip)")
    return ProbeRun(run_dir, manifest, sorted(found))


def as_run(run: ProbeRun | str | Path) -> ProbeRun:
    """``run`` itself, or :func:`load_run` of the RUN_DIR it names (what each probe's ``probe()`` takes)."""
    return run if isinstance(run, ProbeRun) else load_run(run)
