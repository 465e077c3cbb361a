"""Probes: analyses that replay fixed trajectories over training checkpoints (``tolman probe …``).

The public loader is :func:`load_run`: a RUN_DIR's manifest, its checkpoints in order, a model from any of them
and factories for the run's env and its held-out split::

    from tolman.probes import load_run
    run = load_run("runs/roomseen-s2d")
    model, env = run.load_model(run.steps[-1]), run.make_env()

Every probe uses nothing else. Probes never write to a checkpoint, and are deterministic for fixed seeds.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__all__ = ["Agent", "CheckpointError", "ProbeRun", "Transition", "load_run"]

if TYPE_CHECKING:
    from tolman.probes.loader import Agent, CheckpointError, ProbeRun, Transition, load_run


def __getattr__(name: str) -> Any:
    # Lazy: the loader imports torch and SB3, which the ``tolman`` command line must not pay for at start-up.
    if name in __all__:
        from tolman.probes import loader

        return getattr(loader, name)
    raise AttributeError(f"module 'tolman.probes' has no attribute {name!r}")
