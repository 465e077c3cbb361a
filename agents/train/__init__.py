"""``train()``: one run of one env under one reward schedule into a self-describing RUN_DIR.

``from tolman.agents.train import TrainConfig, train`` is the public entry point (:mod:`~tolman.agents.train.trainer`
has the outline, :mod:`~tolman.agents.train.config` the fields). The rest of this package is what a run is made of:
recipes and their YAMLs, vec envs, the schedule and evaluation callbacks, the manifest, resume, signals, threads and
the ``tolman train`` command line.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__all__ = ["TrainConfig", "TrainResult", "train"]

if TYPE_CHECKING:
    from tolman.agents.train.config import TrainConfig
    from tolman.agents.train.trainer import TrainResult, train


def __getattr__(name: str) -> Any:
    # Lazy: the trainer imports torch and SB3, which `tolman --help` (it imports train.cli) must not pay for.
    if name == "TrainConfig":
        from tolman.agents.train.config import TrainConfig

        return TrainConfig
    if name in ("TrainResult", "train"):
        from tolman.agents.train import trainer

        return getattr(trainer, name)
    raise AttributeError(f"module 'tolman.agents.train' has no attribute {name!r}")
