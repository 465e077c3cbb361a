"""SB3 callbacks of the trainer: periodic actions (checkpoints, held-out evaluation), progress, and graceful stop.

Frequencies are in global env steps and read from ``model.num_timesteps``. Checkpoints and evaluations run
at a rollout's *start*: the previous update has just been applied and no collected data is pending, so a
checkpoint there resumes without losing or repeating any sample.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import KVWriter

from tolman.agents.rundir.files import atomic_write_csv
from tolman.agents.train.evaluation import evaluate  # re-exported: the episode runner now lives with evaluation

__all__ = ["AtomicCSVWriter", "EveryStepsCallback", "ProgressCallback", "StopAtRolloutBoundary", "StopRequested",
           "TrainingDiagnostics", "evaluate"]


class AtomicCSVWriter(KVWriter):
    """SB3 logger output that rewrites the whole ``progress.csv`` atomically on every dump.

    SB3's own CSV writer appends (a kill can leave half a row) and rewrites the file in place when a new key
    appears; here the file on disk is always a complete table.

    :param rows: rows kept from an earlier part of the run (resume), continued in place.
    """

    def __init__(self, path: Any, rows: list[dict[str, Any]] | None = None) -> None:
        self.path = path
        self.rows: list[dict[str, Any]] = list(rows or [])

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0) -> None:
        row: dict[str, Any] = {}
        for key, value in key_values.items():
            excluded = key_excluded.get(key) or ()
            if "csv" in excluded:
                continue
            if isinstance(value, (int, float, np.integer, np.floating, str, bool)):
                row[key] = value.item() if hasattr(value, "item") else value
        self.rows.append(row)
        atomic_write_csv(self.path, self.rows)

    def close(self) -> None:
        pass


class EveryStepsCallback(BaseCallback):
    """Call ``action(model)`` at the first rollout start at or after each multiple of ``every`` steps.

    :param every: period in global env steps.
    :param action: what to do (save, evaluate...).
    :param at_start: also run at the first rollout start (e.g. evaluate the untrained policy at step 0).
    """

    def __init__(self, every: int, action: Callable[[Any], None], *, at_start: bool = False) -> None:
        super().__init__()
        if every <= 0:
            raise ValueError(f"period must be > 0 steps, got {every}")
        self.every = int(every)
        self.action = action
        self.at_start = at_start
        self.last_step: int | None = None
        self._next = 0

    def _on_training_start(self) -> None:
        now = self.model.num_timesteps
        self._next = now if self.at_start else (now // self.every + 1) * self.every

    def _on_rollout_start(self) -> None:
        now = self.model.num_timesteps
        if now >= self._next and self.last_step != now:
            self.action(self.model)
            self.last_step = now
            self._next = (now // self.every + 1) * self.every

    def _on_step(self) -> bool:
        return True


class StopRequested(Exception):
    """Raised at a rollout start once a stop was requested: ends ``learn()`` on the rollout grid."""


class StopAtRolloutBoundary(BaseCallback):
    """Once ``flag()`` is true (the SIGTERM/SIGINT handler sets it), end ``learn()`` at the next rollout start,
    before any env step of it, by raising :class:`StopRequested`.

    A stop mid-rollout (SB3's ``on_step`` returning False) would leave ``num_timesteps`` off the rollout grid and
    drop the partial rollout's samples untrained; a run resumed from there would end ``start % rollout`` steps past
    (or short of) the step an uninterrupted run ends at. First among the hooks, so that no periodic evaluation or
    checkpoint starts after the request (a resume runs an evaluation that fell due here).
    """

    def __init__(self, flag: Callable[[], bool]) -> None:
        super().__init__()
        self.flag = flag

    def _on_rollout_start(self) -> None:
        if self.flag():
            raise StopRequested

    def _on_step(self) -> bool:
        return True


class ProgressCallback(BaseCallback):
    """tqdm bar (steps, steps/s, ETA, stage, recent success) and the measured steps/s of this session.

    :param total: the run's requested global steps.
    :param stage_label: ``num_timesteps -> "1:dense"``.
    :param enabled: ``None`` shows the bar only on a terminal (tqdm's rule); ``False`` never.
    """

    def __init__(self, total: int, stage_label: Callable[[int], str], *, enabled: bool | None = None) -> None:
        super().__init__()
        self.total = int(total)
        self.stage_label = stage_label
        self.enabled = enabled
        self.bar: Any = None
        self.start_step = 0
        self.start_time = 0.0
        self._shown = 0
        self._last_refresh = 0.0
        #: seconds spent outside training proper (evaluation, checkpoints); excluded from steps_per_s.
        self.paused_s = 0.0

    @property
    def steps_per_s(self) -> float:
        """Global env steps per second of training since it (re)started: rollouts and updates, not the time
        spent in evaluations and checkpoints (``paused_s``), which depends on their frequency."""
        elapsed = time.perf_counter() - self.start_time - self.paused_s
        done = self.model.num_timesteps - self.start_step if self.model is not None else 0
        return done / elapsed if elapsed > 0 and done > 0 else float("nan")

    def _on_training_start(self) -> None:
        self.start_step = self._shown = self.model.num_timesteps
        self.start_time = time.perf_counter()
        if self.enabled is not False:
            from tqdm.auto import tqdm

            self.bar = tqdm(
                total=self.total, initial=self.start_step, unit="step", unit_scale=True, dynamic_ncols=True,
                smoothing=0.05, disable=None if self.enabled is None else not self.enabled,
            )
            self._postfix()

    def _postfix(self) -> None:
        buffer = getattr(self.model, "ep_success_buffer", None)
        success = f"{np.mean(buffer):.2f}" if buffer else "-"
        self.bar.set_postfix_str(f"stage {self.stage_label(self.model.num_timesteps)} success {success}")

    def _on_step(self) -> bool:
        if self.bar is not None:
            now = time.perf_counter()
            if now - self._last_refresh > 0.5:  # a tqdm update per step would cost more than a small env step
                self.bar.update(self.model.num_timesteps - self._shown)
                self._shown = self.model.num_timesteps
                self._postfix()
                self._last_refresh = now
        return True

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.update(self.model.num_timesteps - self._shown)
            self._shown = self.model.num_timesteps
            self._postfix()
            self.bar.close()
            self.bar = None



class TrainingDiagnostics(BaseCallback):
    """What tells a reward-starved run from a learning one, in ``progress.csv`` at every log dump:

    * ``diagnostics/goal_arrivals``: training episodes that ended in success (``info["is_success"]`` at the
      episode's end) so far, over all envs, and ``diagnostics/goal_arrivals_env{i}`` per env; carried across
      resumes in the checkpoint (:meth:`state`);
    * ``diagnostics/shaping_nonzero``: the fraction of env steps whose shaping term ``info["shaping"]`` was
      non-zero, averaged over the rollouts since the last dump (0 throughout a sparse stage, and in a dense
      stage while the policy never comes near a goal: Φ is non-zero only close to one).

    * ``diagnostics/<key>`` for each of the env's ``episode_metrics`` (e.g. the latent maze's
      ``blind_alley_entries``): the mean of ``info[key]`` at the last step of the training episodes that ended
      since the last dump (absent when none ended).

    The critic's explained variance is SB3's own ``train/explained_variance``.

    :param n_envs: training envs.
    :param arrivals: per-env arrivals of the earlier sessions (a resumed checkpoint's :meth:`state`).
    :param episode_metrics: the env's per-episode ``info`` keys (:attr:`tolman.maze_env.TolmanEnv.episode_metrics`).
    """

    def __init__(self, n_envs: int, arrivals: list[int] | None = None,
                 episode_metrics: tuple[str, ...] = ()) -> None:
        super().__init__()
        self.episode_metrics = tuple(episode_metrics)
        self.arrivals = [int(a) for a in arrivals] if arrivals else [0] * int(n_envs)
        if len(self.arrivals) != n_envs:
            raise ValueError(f"arrivals: {len(self.arrivals)} counts for {n_envs} envs")
        self._steps = 0
        self._shaped = 0

    def _on_step(self) -> bool:
        for env, (info, done) in enumerate(zip(self.locals["infos"], self.locals["dones"], strict=True)):
            self._shaped += info.get("shaping", 0.0) != 0.0
            self.arrivals[env] += bool(done and info.get("is_success"))
            if done:
                for key in self.episode_metrics:
                    if key in info:
                        self.logger.record_mean(f"diagnostics/{key}", float(info[key]))
        self._steps += len(self.locals["infos"])
        return True

    def _on_rollout_end(self) -> None:
        if self._steps:
            self.logger.record_mean("diagnostics/shaping_nonzero", self._shaped / self._steps)
        self.logger.record("diagnostics/goal_arrivals", sum(self.arrivals))
        for env, count in enumerate(self.arrivals):
            self.logger.record(f"diagnostics/goal_arrivals_env{env}", count)
        self._steps = self._shaped = 0

    def state(self) -> dict[str, Any]:
        """For the checkpoint: ``{"goal_arrivals": [per env]}``."""
        return {"goal_arrivals": list(self.arrivals)}
