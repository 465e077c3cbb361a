"""Legacy import path of :class:`~tolman.agents.learners.networks.CompactCNN`.

Checkpoints and recipe YAMLs written before the ``agents/`` split name ``tolman.agents.networks:CompactCNN`` (SB3
pickles the feature extractor's class by reference), so this module keeps them loadable. New code imports
:mod:`tolman.agents.learners.networks`."""

from tolman.agents.learners.networks import CompactCNN

__all__ = ["CompactCNN"]
