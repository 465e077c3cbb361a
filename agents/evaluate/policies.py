"""The agents ``tolman evaluate`` runs, named by ``--policy``, and the interface a policy of your own implements.

A policy is any object with two methods::

    class MyPolicy:
        def __init__(self, observation_space, action_space): ...   # optional arguments: a factory may take none
        def reset(self, seed: int) -> None: ...                    # a new episode starts; seed your randomness here
        def act(self, obs, info) -> action: ...                    # one env step: an element of action_space

``--policy`` is one of:

* ``random``: uniform random actions, the reference row every agent should beat;
* ``package.module:factory`` or ``path/to/file.py:factory``: ``factory(observation_space, action_space)`` (or
  ``factory()`` when it takes no arguments) builds a policy; the factory is usually the class itself;
* ``path/to/model.zip``: a stable-baselines3 or sb3-contrib model file (``RecurrentPPO`` where the zip holds an
  LSTM policy, else ``PPO``); recurrent state is carried and reset at episode starts, as ``RecurrentPPO.predict``
  expects, so a model needs no code.

**Lanes and seeds.** The protocol runs its episodes on ``lanes`` envs side by side
(:class:`~tolman.agents.train.evaluation.EvalProtocol`) with the trainer's episode seeding; ``tolman evaluate``
builds one policy object per lane, so a recurrent policy keeps its state in ``self``. ``reset(seed)`` is called
before each episode's first ``act``, with ``seed = eval_seed + lane + lanes * k`` for the lane's ``k``-th
episode (distinct for every episode of an evaluation, the same at every evaluation); from protocol version 2 on, a
lane's policy is called only while its lane has episodes to run (version 1 calls it to the end of the slowest lane,
with its last observation again, and drops its actions). ``obs`` is the env's own observation (an ``HxWx3`` uint8
frame in the mazes; a dict for dict spaces) and ``info`` the env's info: the reset's at an episode's first step,
else the previous step's. The info of the tolman envs holds privileged state (``agent_pos``, ``goal_pos``); a
policy that reads it is not solving the benchmark's task, so say so in its label.

Anything wrong with a policy (a module that does not import, no ``act``, an action outside the action space, an
exception inside ``act``) is a one-line ``ValueError`` that names ``--policy``.
"""

from __future__ import annotations

import copy
import inspect
import json
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from gymnasium import spaces

from tolman.references import import_reference, one_line

__all__ = ["LaneActor", "Policy", "PolicySource", "RandomPolicy", "load_policy", "load_sb3_model"]


class Policy(Protocol):
    """The interface of a policy of your own (see the module docstring)."""

    def reset(self, seed: int) -> None: ...

    def act(self, obs: Any, info: dict[str, Any]) -> Any: ...


def _fail(spec: str, what: str) -> ValueError:
    return ValueError(f"--policy {spec}: {what}")


class RandomPolicy:
    """Uniform random actions from ``action_space``, seeded by :meth:`reset`: the reference row."""

    label = "random"

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space) -> None:
        self.action_space = copy.deepcopy(action_space)
        self._rng = np.random.default_rng(0)

    def reset(self, seed: int) -> None:
        self._rng = np.random.default_rng(seed)
        self.action_space.seed(int(seed))

    def act(self, obs: Any, info: dict[str, Any]) -> Any:
        if isinstance(self.action_space, spaces.Discrete):
            return int(self.action_space.start + self._rng.integers(self.action_space.n))
        return self.action_space.sample()


def _lane(obs: Any, i: int) -> Any:
    return {k: v[i] for k, v in obs.items()} if isinstance(obs, dict) else obs[i]


def _valid_action(space: spaces.Space, action: Any) -> bool:
    if isinstance(action, bool | np.bool_):
        return False
    try:
        return bool(space.contains(action))
    except Exception:  # a contains() that chokes on a foreign type: not an action of this space
        return False


class LaneActor:
    """Policies, one per lane, as the protocol's :class:`~tolman.agents.train.evaluation.Actor`.

    :param policies: one policy object per lane of the eval venv.
    :param action_space: where every action must lie.
    :param seed: the evaluation's seed; lane ``i``'s ``k``-th episode gets ``seed + i + lanes * k``.
    :param spec: the ``--policy`` value, for error messages.
    """

    def __init__(self, policies: Sequence[Any], action_space: spaces.Space, seed: int, spec: str) -> None:
        self.policies = list(policies)
        self.action_space = action_space
        self.seed = int(seed)
        self.spec = spec
        self._episodes = [0] * len(self.policies)

    def act(self, obs: Any, episode_start: np.ndarray, infos: Sequence[dict[str, Any]],
            lanes: np.ndarray | None = None) -> np.ndarray:
        """One action per row of ``obs``; row ``r`` is lane ``lanes[r]``'s (None: row ``i`` is lane ``i``), so each
        lane's episodes go to its own policy object and get the lane's seeds, whichever lanes are still running."""
        n = len(self.policies)
        ids = range(n) if lanes is None else [int(i) for i in lanes]
        actions = []
        for row, i in enumerate(ids):
            policy = self.policies[i]
            if episode_start[row]:
                seed = self.seed + i + n * self._episodes[i]
                self._episodes[i] += 1
                try:
                    policy.reset(seed)
                except Exception as exc:
                    raise _fail(self.spec, f"reset({seed}) raised {one_line(exc)}") from exc
            try:
                action = policy.act(_lane(obs, row), dict(infos[row]))
            except Exception as exc:
                raise _fail(self.spec, f"act() raised {one_line(exc)}") from exc
            if not _valid_action(self.action_space, action):
                raise _fail(self.spec, f"act() returned {action!r} ({type(action).__name__}), not an action of "
                                       f"{self.action_space}")
            actions.append(action)
        return np.array(actions)


@dataclass
class PolicySource:
    """What ``--policy`` named, ready to build actors.

    :ivar spec: the ``--policy`` value as given.
    :ivar kind: ``random``, ``callable`` or ``sb3``.
    :ivar label: the short name of the agent (the leaderboard's recipe is ``external:<label>``).
    :ivar description: one line for the manifest's ``policy``.
    :ivar factory: builds one policy object per lane (``random`` and ``callable``).
    :ivar algo: the SB3 class that loads the model files (``sb3``).
    """

    spec: str
    kind: str
    label: str
    description: str
    factory: Callable[..., Any] | None = None
    algo: Any = None
    _takes_spaces: bool = field(default=True, repr=False)

    def policies(self, n: int, observation_space: spaces.Space, action_space: spaces.Space) -> list[Any]:
        """``n`` fresh policy objects (``random`` and ``callable``).

        :raises ValueError: the factory raised, or built an object without ``reset`` and ``act``.
        """
        assert self.factory is not None
        built = []
        for _ in range(n):
            try:
                policy = self.factory(observation_space, action_space) if self._takes_spaces else self.factory()
            except Exception as exc:
                raise _fail(self.spec, f"building the policy raised {one_line(exc)}") from exc
            for method in ("reset", "act"):
                if not callable(getattr(policy, method, None)):
                    raise _fail(self.spec, f"{type(policy).__name__} has no {method}() method (a policy needs "
                                           "reset(seed) and act(obs, info))")
            built.append(policy)
        return built

    def actor(self, lanes: int, observation_space: spaces.Space, action_space: spaces.Space, seed: int,
              model: Any = None, deterministic: bool = False) -> Any:
        """The protocol's actor: :class:`LaneActor` over fresh policies, or an SB3 ``model``'s ``predict``."""
        if self.kind == "sb3":
            import torch

            from tolman.agents.train.evaluation import ModelActor

            torch.manual_seed(int(seed))  # sampled actions: the same at every evaluation of this RUN_DIR
            return ModelActor(model, deterministic)
        return LaneActor(self.policies(lanes, observation_space, action_space), action_space, seed, self.spec)


# ------------------------------------------------------------------------------------------------ loading


def _import_target(spec: str) -> Any:
    module_name, _, attr = spec.rpartition(":")
    if not module_name or not attr:
        raise _fail(spec, "expected random, a model .zip, or module:callable (a file is path/to/file.py:callable)")
    target = import_reference(spec, "--policy", example="package.module:callable")
    if not callable(target):
        raise _fail(spec, f"{attr} is a {type(target).__name__}, not a class or function that builds a policy")
    return target


def _takes_spaces(factory: Callable[..., Any]) -> bool:
    """Whether ``factory`` is to be called with ``(observation_space, action_space)``: it takes two positional
    arguments (or ``*args``); a factory that takes none is called without."""
    try:
        params = list(inspect.signature(factory).parameters.values())
    except (TypeError, ValueError):
        return True
    if any(p.kind is inspect.Parameter.VAR_POSITIONAL for p in params):
        return True
    positional = [p for p in params if p.kind in (inspect.Parameter.POSITIONAL_ONLY,
                                                   inspect.Parameter.POSITIONAL_OR_KEYWORD)]
    return len(positional) >= 2 or any(p.default is inspect.Parameter.empty for p in positional)


def _is_recurrent(path: Path) -> bool:
    """Whether the SB3 zip holds a recurrent (sb3-contrib LSTM) policy: its ``data`` names the policy class."""
    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data"))
    policy = data.get("policy_class")
    module = str(policy.get("__module__", "")) if isinstance(policy, dict) else ""
    return "_last_lstm_states" in data or ".recurrent." in f".{module}."


def load_sb3_model(path: Path, spec: str) -> Any:
    """The SB3 model in the zip at ``path`` (on the CPU), RecurrentPPO or PPO by the policy it holds.

    :raises ValueError: naming ``--policy`` (``spec``): not a file, not an SB3 model zip, or it does not load.
    """
    from tolman.agents.rundir.checkpoints import MODEL_MEMBERS, check_archive

    path = Path(path)
    if not path.is_file():
        raise _fail(spec, f"no such model file {path}")
    try:
        with zipfile.ZipFile(path) as archive:
            check_archive(archive, MODEL_MEMBERS)
        recurrent = _is_recurrent(path)
        if recurrent:
            from sb3_contrib import RecurrentPPO as algo
        else:
            from stable_baselines3 import PPO as algo
        return algo.load(path, device="cpu", print_system_info=False)
    except ValueError:
        raise
    except Exception as exc:
        raise _fail(spec, f"{path} is not a loadable stable-baselines3 model ({one_line(exc)})") from exc


def load_policy(spec: str, *, label: str | None = None) -> PolicySource:
    """Resolve ``--policy`` (see the module docstring); ``label`` overrides the default label.

    The default label: ``random``; a callable's ``label`` attribute, else its name; a model's algorithm
    (``RecurrentPPO``, ``PPO``), which names no particular agent, so pass ``--label`` for models.

    :raises ValueError: naming ``--policy``.
    """
    spec = str(spec).strip()
    if not spec:
        raise _fail("''", "empty")
    if spec == "random":
        return PolicySource(spec, "random", label or "random", "random: uniform random actions (tolman)",
                            factory=RandomPolicy)
    if spec.endswith(".zip"):
        path = Path(spec)
        if not path.is_file():
            raise _fail(spec, f"no such model file {path}")
        try:
            recurrent = _is_recurrent(path)
        except Exception as exc:
            raise _fail(spec, f"{path} is not a stable-baselines3 model zip ({one_line(exc)})") from exc
        algo = "RecurrentPPO" if recurrent else "PPO"
        return PolicySource(spec, "sb3", label or algo, f"sb3: {algo} model {spec}", algo=algo)
    factory = _import_target(spec)
    name = getattr(factory, "label", None)
    name = name if isinstance(name, str) and name else getattr(factory, "__name__", type(factory).__name__)
    doc = (inspect.getdoc(factory) or "").strip().splitlines()
    description = f"{spec}" + (f": {doc[0]}" if doc else "")
    return PolicySource(spec, "callable", label or name, description, factory=factory,
                        _takes_spaces=_takes_spaces(factory))
