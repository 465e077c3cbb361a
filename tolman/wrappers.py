"""Reward schedules for any Gymnasium env: :class:`RewardSchedule`, exactly potential-based shaping as a wrapper.

The tolman envs shape their own rewards (:mod:`tolman.potentials`, :class:`tolman.maze_env.TolmanEnv`); this
wrapper gives any other env the same contract, so ``tolman train --env LunarLander-v3 --potential MODULE:FN``
runs every schedule (``sparse``, ``dense``, ``s2d-c1``, ``sparse>dense@T``...) with the same manifest, switch
records, evaluation and leaderboard as a maze:

* ``reward="sparse"``: the env's own reward, unchanged;
* ``reward="dense"``: the env's own reward + ``F = γ·Φ(s') − Φ(s)``, exactly as the tolman envs' ``dense`` is
  their sparse reward + F (``Φ(s') := 0`` when the episode *terminates*, kept when it is *truncated*, so the
  discounted shaping of a terminated episode telescopes to ``−Φ(s₀)`` and the optimal policies are the env's own);
* ``reward="none"``: reward-free, the learner is paid 0 (:data:`tolman.potentials.REWARD_FREE`);
* ``set_reward(mode)`` takes effect at the next ``reset()``, never mid-episode;
* every ``reset`` and ``step`` info carries ``sparse_reward`` (the env's own reward; 0 at reset), ``shaping``
  (F, exactly 0 outside ``dense``), ``potential`` (Φ of the state just reached, 0 at a terminal state),
  ``reward_mode`` and ``is_success`` (the env's own ``info["is_success"]``, or the ``success`` predicate's).

``potential`` is a callable ``(obs, info) -> float`` (or its ``"module:function"`` name, which is what pickles
into subprocess workers and what the manifest records); it must return a finite real number, checked at every
call. ``success`` is an optional callable ``(obs, reward, terminated, truncated, info) -> bool`` (or its name).
Ready-made ones for the paper's testbeds are in :mod:`tolman.testbeds`.
"""

from __future__ import annotations

import inspect
import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym

from tolman.potentials import REWARD_FREE, check_reward_mode, shaping
from tolman.references import import_reference

__all__ = ["PotentialFn", "RewardSchedule", "RewardWrapperSpec", "SuccessFn", "load_callable", "load_potential",
           "load_success"]

PotentialFn = Callable[[Any, dict[str, Any]], float]
SuccessFn = Callable[[Any, float, bool, bool, dict[str, Any]], bool]


def load_callable(name: str, spec: str, n_args: int) -> Callable[..., Any]:
    """The function ``spec`` (``"package.module:function"`` or ``"path/to/file.py:function"``) names, checked to
    take ``n_args`` positional args.

    :param name: the argument's name for messages (``potential``, ``--potential``...).
    :raises ValueError: a malformed spec, a module that does not import, a missing attribute, something that is
        not callable or whose signature cannot take ``n_args`` positional arguments; the message names ``name``.
    """
    fn = import_reference(spec, name, example="package.module:function")
    attr = spec.rpartition(":")[2]
    if not callable(fn):
        raise ValueError(f"{name} {spec!r}: {attr!r} is not callable")
    try:
        inspect.signature(fn).bind(*range(n_args))
    except TypeError as exc:
        raise ValueError(f"{name} {spec!r}: must take {n_args} positional arguments ({exc})") from None
    except ValueError:  # no signature (some builtins): take it on trust, the first call checks it
        pass
    return fn


def load_potential(spec: str, name: str = "potential") -> PotentialFn:
    """The ``(obs, info) -> float`` function ``"module:function"`` names (:func:`load_callable`)."""
    return load_callable(name, spec, 2)


def load_success(spec: str, name: str = "success") -> SuccessFn:
    """The ``(obs, reward, terminated, truncated, info) -> bool`` function ``"module:function"`` names."""
    return load_callable(name, spec, 5)


def _label(fn: Any) -> str:
    if isinstance(fn, str):
        return fn
    return f"{getattr(fn, '__module__', '?')}:{getattr(fn, '__qualname__', repr(fn))}"


class RewardSchedule(gym.Wrapper):
    """Exactly potential-based reward shaping and a switchable reward mode for any Gymnasium env.

    :param env: the env to wrap; put it outside the ``TimeLimit`` (``gym.make`` does), so truncation reaches it.
    :param potential: Φ, ``(obs, info) -> float``, or its ``"module:function"`` name.
    :param gamma: γ of the shaping term; the learner's discount, for the policy invariance to hold.
    :param reward: the first episode's mode (:data:`tolman.potentials.REWARD_MODES`).
    :param success: ``(obs, reward, terminated, truncated, info) -> bool`` (or its name) for ``info["is_success"]``;
        None: the env's own ``info["is_success"]``, else False.
    :raises ValueError: a bad ``potential``, ``success``, ``gamma`` or ``reward`` (the message names it).
    """

    def __init__(
        self,
        env: gym.Env,
        potential: PotentialFn | str,
        *,
        gamma: float = 0.99,
        reward: str = "sparse",
        success: SuccessFn | str | None = None,
    ) -> None:
        super().__init__(env)
        if (isinstance(gamma, bool) or not isinstance(gamma, numbers.Real) or not 0.0 < float(gamma) <= 1.0):
            raise ValueError(f"gamma must be in (0, 1], got {gamma!r}")
        check_reward_mode(reward)
        self.potential_name = _label(potential)
        self.potential_fn: PotentialFn = load_potential(potential) if isinstance(potential, str) else potential
        if not callable(self.potential_fn):
            raise ValueError(f"potential must be a callable or a 'module:function' name, got {potential!r}")
        self.success_name = None if success is None else _label(success)
        self.success_fn: SuccessFn | None = load_success(success) if isinstance(success, str) else success
        self.gamma = float(gamma)
        self.reward_mode = reward
        self._next_reward_mode = reward
        self._phi = 0.0

    def set_reward(self, mode: str) -> None:
        """Switch the reward mode from the next ``reset()`` on, so no episode is shaped half one way."""
        check_reward_mode(mode)
        self._next_reward_mode = mode

    def _potential(self, obs: Any, info: dict[str, Any]) -> float:
        value = self.potential_fn(obs, info)
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(float(value)):
            raise ValueError(f"potential {self.potential_name} returned {value!r}; it must return a finite float")
        return float(value)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        self.reward_mode = self._next_reward_mode
        obs, info = self.env.reset(seed=seed, options=options)
        info = dict(info)
        self._phi = self._potential(obs, info)
        info.update(sparse_reward=0.0, shaping=0.0, potential=self._phi, reward_mode=self.reward_mode,
                    is_success=bool(info.get("is_success", False)))
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        sparse = float(reward)
        # Φ(s') := 0 on termination; kept on truncation (the state is not absorbing), as TolmanEnv.step does.
        phi_next = 0.0 if terminated else self._potential(obs, info)
        shaped = shaping(self.gamma, self._phi, phi_next, bool(terminated)) if self.reward_mode == "dense" else 0.0
        self._phi = phi_next
        if self.success_fn is not None:
            success = bool(self.success_fn(obs, sparse, bool(terminated), bool(truncated), info))
        else:
            success = bool(info.get("is_success", False))
        info.update(sparse_reward=sparse, shaping=shaped, potential=phi_next, reward_mode=self.reward_mode,
                    is_success=success)
        paid = 0.0 if self.reward_mode == REWARD_FREE else sparse + shaped
        return obs, paid, terminated, truncated, info


@dataclass(frozen=True)
class RewardWrapperSpec:
    """How the trainer wraps an env that does not shape its own rewards: names only, so it pickles into workers
    and reads back from a manifest.

    :ivar potential: ``"module:function"`` of Φ.
    :ivar gamma: γ of the shaping term (the learner's).
    :ivar success: ``"module:function"`` of the success predicate, or None.
    """

    potential: str
    gamma: float
    success: str | None = None

    def check(self) -> None:
        """:raises ValueError: ``potential`` or ``success`` does not load (the message names the flag)."""
        load_potential(self.potential, "--potential")
        if self.success is not None:
            load_success(self.success, "--success")

    def wrap(self, env: gym.Env, reward: str) -> RewardSchedule:
        return RewardSchedule(env, self.potential, gamma=self.gamma, reward=reward, success=self.success)

    @classmethod
    def from_dict(cls, record: dict[str, Any] | None) -> RewardWrapperSpec | None:
        """The spec a manifest's ``reward_wrapper`` (:meth:`to_dict`) records; None for none (a tolman env)."""
        if not record:
            return None
        return cls(str(record["potential"]), float(record["gamma"]), record.get("success"))

    def to_dict(self) -> dict[str, Any]:
        return {"class": "tolman.wrappers:RewardSchedule", "potential": self.potential, "gamma": self.gamma,
                "success": self.success}
