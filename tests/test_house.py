"""The layout of ``agents/``: one subpackage per concern, and the paths that must keep working across the move."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

WINGS = ("rundir", "learners", "train", "sweep", "leaderboard", "bench")


@pytest.mark.parametrize("wing", WINGS)
def test_every_wing_is_a_documented_package(wing: str) -> None:
    module = importlib.import_module(f"tolman.agents.{wing}")
    assert module.__file__ is not None and module.__file__.endswith("__init__.py")
    assert module.__doc__ and len(module.__doc__.strip()) > 40  # a newcomer reads what the wing holds


def test_the_legacy_network_path_old_checkpoints_pickle_still_resolves() -> None:
    """SB3 pickles the feature extractor's class by reference (``tolman.agents.networks.CompactCNN`` in every
    checkpoint written before the split), so that path must name the same class."""
    from tolman.agents.learners.networks import CompactCNN
    from tolman.agents.networks import CompactCNN as Legacy

    assert Legacy is CompactCNN


def test_the_public_train_entry_point_is_lazy() -> None:
    """``from tolman.agents.train import TrainConfig`` costs no torch; ``train`` is the trainer's function."""
    code = ("import sys; from tolman.agents.train import TrainConfig; import tolman.agents.train.cli; "
            "assert 'torch' not in sys.modules, 'torch imported'; "
            "from tolman.agents.train import train; from tolman.agents.train.trainer import train as t; "
            "assert train is t")
    subprocess.run([sys.executable, "-c", code], check=True)
