"""Torch intra-op threads per phase: one while env workers step, more while they idle in ``train()``.

Why: during rollouts the :class:`~stable_baselines3.common.vec_env.SubprocVecEnv` workers render on the other
cores, and intra-op threads would spin against them (the trainer's ``TrainConfig.torch_threads`` note: 105 ->
9 steps/s on 2 cores). During ``model.train()`` the workers wait on their pipes, so the update can use every core:
issue 12 measured one 8 x 128 CrossMaze update at 1.6 s on 1 thread and 1.1 s on 2, on the idle reference machine.

But only when those cores are really free. Each of the thousands of small ops in an update is a parallel region
that waits for its slowest thread, so when another process holds a core, every region waits for the scheduler to
run the descheduled thread: on this project's shared 2-core machine (load 2-8 from other jobs) a RoomSeen update
took 23 s on 2 threads against 2.1 s on 1 (``tolman bench train --variants threads:1``). Hence ``"auto"``, the
default: it times updates on 1 thread and on all cores, runs the faster, and re-checks the other now and then.
"""

from __future__ import annotations

import statistics
import time
from collections import Counter, deque
from collections.abc import Callable
from typing import Any

import torch
from stable_baselines3.common.callbacks import BaseCallback

from tolman.agents.train.envs import cpu_count

__all__ = ["ALL_CORES", "AUTO", "ThreadSwitch", "resolve_threads"]

#: Thread value meaning "every core this process may use" (the affinity mask).
ALL_CORES = "all"
#: ``update_threads`` value meaning "1 or all cores, whichever updates faster on this machine now".
AUTO = "auto"


def resolve_threads(value: Any, name: str = "threads", *, allow_auto: bool = False) -> int | str:
    """``"all"`` -> :func:`~tolman.agents.train.envs.cpu_count`; a positive int -> itself; ``"auto"`` -> itself where
    ``allow_auto``.

    :raises ValueError: anything else, naming ``name``.
    """
    if value == ALL_CORES:
        return cpu_count()
    if allow_auto and value == AUTO:
        return AUTO
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        known = f"{ALL_CORES!r} or {AUTO!r}" if allow_auto else repr(ALL_CORES)
        raise ValueError(f"{name} must be a positive int, {known}, got {value!r}")
    return value


class ThreadSwitch(BaseCallback):
    """Set torch's intra-op threads to ``rollout_threads`` at each rollout's start and to the update's count at its
    end (``train()`` follows); restore the previous count when ``learn()`` ends.

    With ``update_threads="auto"`` the candidates are 1 and :func:`~tolman.agents.train.envs.cpu_count`. After one
    warm-up update (on 1 thread, not timed) each candidate is timed once; then every update runs the candidate
    with the lower median of its last 3 times, except that every ``probe_every``-th update re-times the other one.
    A probe faster than that median wins: its older times are dropped, so it takes over, and the gap to the next
    probe resets. A probe that loses doubles the gap (up to 16 x ``probe_every``), so a machine whose cores are
    busy pays for a slow probe rarely. Update times are comparable because every update of a run has the same
    rollout size and epochs (and the current choice keeps being timed, so a machine that gets busy shows).

    :param rollout_threads: threads while collecting rollouts (and evaluating from rollout callbacks).
    :param update_threads: threads in ``train()``: a positive int, ``"all"``, or ``"auto"``.
    :param clock: seconds clock (tests pass a fake one).
    :param probe_every: updates between re-checks of the slower candidate, at first.
    """

    def __init__(self, rollout_threads: int | str = 1, update_threads: int | str = AUTO, *,
                 clock: Callable[[], float] = time.perf_counter, probe_every: int = 16) -> None:
        super().__init__()
        self.rollout_threads = int(resolve_threads(rollout_threads, "rollout_threads"))
        update = resolve_threads(update_threads, "update_threads", allow_auto=True)
        self.auto = update == AUTO
        self.candidates: tuple[int, ...] = tuple(sorted({1, cpu_count()})) if self.auto else (int(update),)
        self._clock = clock
        self._probe_base = self._probe_gap = int(resolve_threads(probe_every, "probe_every"))
        self._since_probe = 0
        self._probing: int | None = None  # during a probe: the count it is compared against
        self._times: dict[int, deque[float]] = {n: deque(maxlen=3) for n in self.candidates}
        self._updates: Counter[int] = Counter()
        self._update: tuple[int, float] | None = None  # (threads, start time) of the update in progress
        self._before: int | None = None
        self._seen_rollout = self.rollout_threads

    @property
    def used(self) -> dict[str, Any]:
        """For the run manifest: ``{"rollout_threads": R, "update_threads": U}``, as torch reported them after each
        switch; ``U`` is the count most updates ran with (before any update: the first candidate). ``"auto"``
        adds ``"update_threads_auto": {"1": {"updates": k, "median_s": s}, ...}`` per candidate."""
        most = self._updates.most_common(1)
        out: dict[str, Any] = {"rollout_threads": self._seen_rollout,
                               "update_threads": most[0][0] if most else self.candidates[0]}
        if self.auto:
            out["update_threads_auto"] = {
                str(n): {"updates": self._updates[n],
                         "median_s": round(statistics.median(t), 4) if (t := self._times[n]) else None}
                for n in self.candidates}
        return out

    def _best(self) -> int:
        return min(self.candidates, key=lambda n: statistics.median(self._times[n]))

    def _next_update_threads(self) -> int:
        if len(self.candidates) == 1 or not self._updates:
            return self.candidates[0]  # fixed, or the untimed warm-up update
        untimed = [n for n in self.candidates if not self._times[n]]
        if untimed:
            return untimed[0]
        best = self._best()
        self._since_probe += 1
        if self._since_probe < self._probe_gap:
            return best
        self._since_probe, self._probing = 0, best
        return next(n for n in self.candidates if n != best)

    def _finish_update(self) -> None:
        if self._update is None:
            return
        threads, t0 = self._update
        if self.auto and self._updates:  # the first update (allocations, first touch) is not timed
            seconds = self._clock() - t0
            if self._probing is not None:
                won = seconds < statistics.median(self._times[self._probing])
                if won:  # its older times are from a busier machine: this one alone decides from now on
                    self._times[threads].clear()
                self._probe_gap = self._probe_base if won else min(2 * self._probe_gap, 16 * self._probe_base)
            self._times[threads].append(seconds)
        self._probing = None
        self._updates[threads] += 1
        self._update = None

    def _switch(self, n: int) -> int:
        torch.set_num_threads(n)
        return torch.get_num_threads()

    def _on_training_start(self) -> None:
        self._before = torch.get_num_threads()
        self._seen_rollout = self._switch(self.rollout_threads)

    def _on_rollout_start(self) -> None:
        self._finish_update()
        self._seen_rollout = self._switch(self.rollout_threads)

    def _on_rollout_end(self) -> None:
        threads = self._switch(self._next_update_threads())
        self._update = (threads, self._clock())

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self._finish_update()
        if self._before is not None:
            torch.set_num_threads(self._before)
