"""SB3 callback that applies a reward :class:`~tolman.schedules.Schedule` to the training envs.

Semantics (the paper code's and our spec's):

* **The stage in force comes from the learner's ``model.num_timesteps``** (global env steps), never from
  a private counter, so a learner resumed with ``reset_num_timesteps=False`` continues exactly.
* **Every episode runs in a single reward mode.** An episode that starts at global step ``b`` (its
  *boundary*: ``num_timesteps`` right after the vec step in which the previous episode of that env
  ended, or the step count at training start) runs in ``schedule.mode_at(b)``. So each env switches to
  stage ``k`` at its first episode boundary at or after ``T_k``, and an episode running across ``T_k``
  finishes in the old mode.
* The envs own the switch: the callback calls ``set_reward(mode)`` (which takes effect at the env's next
  ``reset()``) and then *checks* each episode's ``info["reward_mode"]`` against what it expects,
  raising ``RuntimeError`` for envs that ignore ``set_reward``.

SB3 ordering detail that makes the boundary exact: a VecEnv auto-resets an env *inside* the ``step``
that returns ``done=True``, and SB3 increments ``num_timesteps`` by ``n_envs`` and only then calls the
callback. A request issued in the callback for "``num_timesteps >= T``" would therefore miss a boundary
landing exactly at ``T`` (that reset already happened). So after each step, at ``num_timesteps = n``,
the callback requests the stage for ``n + n_envs``, the value ``num_timesteps`` will have when the next
step's resets happen. A reset can never happen at a step the request has not covered, and no request
takes effect before ``T_k``.

**Trainer contract (first episode).** SB3 resets the VecEnv inside ``learn()`` *before* any callback
hook runs, so the first episode of each env uses the mode the env was *built* with. Build the envs with
``reward=callback.initial_mode(model.num_timesteps)`` (``= schedule.mode_at(num_timesteps)``; ``0`` for a
fresh run, the checkpoint's step count on resume). If that was not done and the envs were just reset,
``_on_training_start`` notices (from the reset infos), re-resets the VecEnv after ``set_reward`` and
rebinds ``model._last_obs``, at the cost of one wasted reset and a warning; if the envs are
mid-episode (consecutive ``learn`` calls) the running episodes finish in their mode and switch at their
next boundary, as any episode running across a ``T_k`` would.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from tolman.schedules import Schedule

__all__ = ["RewardScheduleCallback"]


def _base_vec_env(venv: VecEnv) -> VecEnv:
    """Innermost VecEnv: wrappers (VecNormalize, VecFrameStack...) keep their own, never-updated
    ``reset_infos``, so the per-env reset infos must be read from the base one."""
    while isinstance(venv, VecEnvWrapper):
        venv = venv.venv
    return venv


class RewardScheduleCallback(BaseCallback):
    """Switch each training env's reward mode at its first episode boundary at or after each ``T_k``.

    :param schedule: the schedule to apply.
    :param stage_switches: switches recorded by an earlier part of the same run (from its checkpoint), to
        be continued when resuming. Entries whose ``step`` is after the resumed ``num_timesteps`` are
        dropped at training start (the resumed run will re-cross and re-record them); an entry for a
        ``(stage, env)`` pair that is already present is never added twice. When training starts on freshly
        reset envs (a resume), an env whose entries stop short of the stage in force switches right there
        and is recorded at the resume step, so a run killed and resumed anywhere records the same
        ``(stage, env)`` pairs as an uninterrupted one, each within one episode of its step there.
    :param ent_before: if given, ``model.ent_coef`` while ``num_timesteps < T_1``.
    :param ent_after: if given, ``model.ent_coef`` from ``T_1`` on (never applied by a one-stage
        schedule). The value in force when a rollout ends is the one that rollout's update uses.
    :param verify: check every step's ``info["reward_mode"]`` (and each new episode's reset info, where
        the VecEnv exposes it) against the expected mode; raise ``RuntimeError`` on a mismatch.
    :param verbose: SB3 verbosity; at 1 every recorded switch is printed.

    ``stage_switches`` (attribute) lists ``{"stage": k, "mode": str, "step": b, "env": i}`` in the order
    observed, ``b`` being ``num_timesteps`` at the episode boundary where env ``i`` entered stage ``k``.
    Only stages an env actually entered are recorded: if two ``T_k`` fall inside one episode, the env
    goes straight to the later stage and only that one is recorded.
    """

    def __init__(
        self,
        schedule: Schedule,
        *,
        stage_switches: Sequence[dict[str, Any]] | None = None,
        ent_before: float | None = None,
        ent_after: float | None = None,
        verify: bool = True,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose=verbose)
        for label, value in (("ent_before", ent_before), ("ent_after", ent_after)):
            if value is not None and not value >= 0:
                raise ValueError(f"{label} must be >= 0, got {value!r}")
        self.schedule = schedule
        self.stage_switches: list[dict[str, Any]] = [dict(entry) for entry in (stage_switches or [])]
        self.ent_before = ent_before
        self.ent_after = ent_after
        self.verify = verify
        #: how many times training start had to re-reset the VecEnv because envs were built in the wrong
        #: mode (0 when the trainer honours the contract in the module docstring).
        self.forced_resets = 0
        self._n_envs = 0
        self._env_stage: list[int] = []  # stage of each env's running episode
        self._requested: list[int] = []  # stage each env will start at its next reset

    # ------------------------------------------------------------------ public helpers

    def initial_mode(self, num_timesteps: int = 0) -> str:
        """The ``reward=`` to build training envs with for a learner at ``num_timesteps``."""
        return self.schedule.mode_at(num_timesteps)

    @property
    def current_stage(self) -> int:
        """Stage in force for the learner's current ``num_timesteps`` (0 before ``init_callback``)."""
        model = getattr(self, "model", None)  # BaseCallback only sets it in init_callback
        return self.schedule.stage_at(model.num_timesteps) if model is not None else 0

    # ------------------------------------------------------------------ SB3 hooks

    def _init_callback(self) -> None:
        if self.ent_before is not None or self.ent_after is not None:
            # SAC-style "auto" entropy lives elsewhere; failing here beats a silently ignored schedule.
            if not isinstance(getattr(self.model, "ent_coef", None), (int, float)):
                raise ValueError(
                    f"entropy schedule needs a model with a float ent_coef (PPO, A2C, RecurrentPPO); "
                    f"{type(self.model).__name__}.ent_coef is {getattr(self.model, 'ent_coef', None)!r}"
                )

    def _on_training_start(self) -> None:
        n_envs = self.training_env.num_envs
        start = self.model.num_timesteps
        stage0 = self.schedule.stage_at(start)
        mode0 = self.schedule.stages[stage0]
        self._n_envs = n_envs
        # Switches from beyond a resumed checkpoint did not happen in this timeline.
        self.stage_switches = [e for e in self.stage_switches if int(e["step"]) <= start]

        # Future resets first: whatever happens below, the next episode of every env is in mode0.
        self._requested = [-1] * n_envs
        self._request(range(n_envs), stage0)

        current = self._episode_modes()
        stale = [i for i in range(n_envs) if current[i] != mode0]
        episode_starts = getattr(self.model, "_last_episode_starts", None)
        # All episode starts set means no env has taken a step in its running episode (learn() just
        # reset them, or they all just ended), so re-resetting discards nothing. (Off-policy learners
        # never update _last_episode_starts after learn()'s reset, so for them a stale env in a
        # consecutive learn() call is re-reset too: one truncated episode, never a mixed one.)
        fresh = episode_starts is None or bool(np.all(episode_starts))
        self._env_stage = [stage0] * n_envs

        if stale and fresh:
            known_wrong = [i for i in stale if current[i] is not None]
            if known_wrong:
                warnings.warn(
                    f"RewardScheduleCallback: envs {known_wrong} started in mode "
                    f"{[current[i] for i in known_wrong]} but the schedule {self.schedule.name!r} is in "
                    f"stage {stage0} ({mode0!r}) at num_timesteps={start}; re-resetting the VecEnv. "
                    f"Build the envs with reward=callback.initial_mode({start}) to avoid this.",
                    stacklevel=2,
                )
            self._force_reset()
            if self.verify:
                after = self._episode_modes()
                still = [i for i in range(n_envs) if after[i] is not None and after[i] != mode0]
                if still:
                    raise RuntimeError(
                        f"envs {still} still report reward_mode {[after[i] for i in still]} after "
                        f"set_reward({mode0!r}) and a reset; they do not honour the set_reward contract"
                    )
        else:
            # Mid-episode (consecutive learn() calls on the same envs): an episode that started before a
            # T_k legitimately runs in the earlier mode and switches at its next boundary, as usual.
            for i in stale:
                if current[i] is None:
                    continue  # unknowable here; the per-step info check catches a wrong mode
                self._env_stage[i] = self._stage_for_running_episode(i, current[i], stage0)

        if fresh:
            self._record_switches_at_start(stage0, start)
        self._request(range(n_envs), self.schedule.stage_at(start + n_envs))
        self._apply_entropy()
        self._log()

    def _on_step(self) -> bool:
        try:
            dones = self.locals["dones"]
            infos = self.locals["infos"]
        except KeyError as exc:
            raise RuntimeError(
                f"RewardScheduleCallback needs 'dones' and 'infos' in the learner's locals ({exc})"
            ) from exc
        now = self.model.num_timesteps
        reset_modes: list[str | None] | None = None
        for i in range(self._n_envs):
            expected = self.schedule.stages[self._env_stage[i]]
            if self.verify:
                # The step info belongs to the episode that was running before this step, even when
                # done=True (the new episode's info is the reset info).
                self._check_mode(i, infos[i].get("reward_mode", _MISSING), expected, now, "step")
            if not dones[i]:
                continue
            new_stage = self._requested[i]
            new_mode = self.schedule.stages[new_stage]
            if self.verify:
                if reset_modes is None:
                    reset_modes = self._episode_modes()
                if reset_modes[i] is not None:
                    self._check_mode(i, reset_modes[i], new_mode, now, "reset")
            if new_stage != self._env_stage[i]:
                self._record(new_stage, now, i)
            self._env_stage[i] = new_stage

        self._request(range(self._n_envs), self.schedule.stage_at(now + self._n_envs))
        self._apply_entropy()
        self._log()
        return True

    # ------------------------------------------------------------------ internals

    def _request(self, indices: Iterable[int], stage: int) -> None:
        """Ask the envs in ``indices`` not already asked for ``stage`` to start it at their next reset."""
        targets = [i for i in indices if self._requested[i] != stage]
        if not targets:
            return
        # One env_method call for all targets: for SubprocVecEnv each call is a pipe round trip.
        self.training_env.env_method("set_reward", self.schedule.stages[stage], indices=targets)
        for i in targets:
            self._requested[i] = stage

    def _episode_modes(self) -> list[str | None]:
        """``reward_mode`` of each env's running episode from the VecEnv's reset infos (None if unknown)."""
        base = _base_vec_env(self.training_env)
        reset_infos = getattr(base, "reset_infos", None)
        if reset_infos is None or len(reset_infos) != self._n_envs:
            return [None] * self._n_envs
        return [info.get("reward_mode") if isinstance(info, dict) else None for info in reset_infos]

    def _force_reset(self) -> None:
        """Reset the VecEnv (set_reward already requested) and hand the new observations to the model."""
        self.forced_resets += 1
        model = self.model
        model._last_obs = self.training_env.reset()  # type: ignore[assignment]
        # Episode starts also make recurrent policies (RecurrentPPO) zero their LSTM state.
        model._last_episode_starts = np.ones((self._n_envs,), dtype=bool)
        vec_normalize = getattr(model, "_vec_normalize_env", None)
        if vec_normalize is not None:
            model._last_original_obs = vec_normalize.get_original_obs()

    def _stage_for_running_episode(self, env: int, mode: str, stage0: int) -> int:
        # The latest stage up to stage0 with the reported mode is the one that episode was started in.
        for stage in range(stage0, -1, -1):
            if self.schedule.stages[stage] == mode:
                return stage
        raise RuntimeError(
            f"env {env} runs an episode in reward_mode {mode!r}, which schedule {self.schedule.name!r} "
            f"never uses up to stage {stage0}; build the envs with reward=callback.initial_mode(...)"
        )

    def _check_mode(self, env: int, reported: Any, expected: str, step: int, where: str) -> None:
        if reported is _MISSING:
            raise RuntimeError(
                f"env {env}'s {where} info has no 'reward_mode' at num_timesteps={step}; tolman envs must "
                "report it (or construct RewardScheduleCallback with verify=False)"
            )
        if reported != expected:
            raise RuntimeError(
                f"env {env} reports reward_mode {reported!r} in its {where} info at num_timesteps={step}, "
                f"but schedule {self.schedule.name!r} expects {expected!r} for that episode; the env "
                "ignored set_reward or was built with the wrong reward= "
                "(build envs with reward=callback.initial_mode(model.num_timesteps))"
            )

    def _record_switches_at_start(self, stage0: int, start: int) -> None:
        """Every env begins an episode at ``start`` in ``stage0``; record it where that is a switch.

        It is one for an env whose records stop short of ``stage0``: a resume from a checkpoint written after
        some ``T_k`` but before that env's boundary past it. In the interrupted session the env would have
        switched a little later; in this timeline it switches here, and nothing else would record it.
        """
        for env in range(self._n_envs):
            entered = [int(e["stage"]) for e in self.stage_switches if int(e["env"]) == env]
            if max(entered, default=0) != stage0:
                self._record(stage0, start, env)

    def _record(self, stage: int, step: int, env: int) -> None:
        if any(int(e["stage"]) == stage and int(e["env"]) == env for e in self.stage_switches):
            return
        entry = {"stage": stage, "mode": self.schedule.stages[stage], "step": step, "env": env}
        self.stage_switches.append(entry)
        if self.verbose >= 1:
            print(f"[schedule] env {env} entered stage {stage} ({entry['mode']}) at step {step}")

    def _apply_entropy(self) -> None:
        if self.ent_before is None and self.ent_after is None:
            return
        before = not self.schedule.switch_steps or self.model.num_timesteps < self.schedule.switch_steps[0]
        value = self.ent_before if before else self.ent_after
        if value is not None:
            self.model.ent_coef = float(value)

    def _log(self) -> None:
        stage = self.schedule.stage_at(self.model.num_timesteps)
        self.logger.record("schedule/stage", stage)
        self.logger.record(
            "schedule/envs_in_stage", sum(s == stage for s in self._env_stage) / max(self._n_envs, 1)
        )
        if self.ent_before is not None or self.ent_after is not None:
            self.logger.record("schedule/ent_coef", float(self.model.ent_coef))


_MISSING: Any = object()
