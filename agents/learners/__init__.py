"""The learners: :class:`~tolman.agents.learners.networks.CompactCNN`,
:class:`~tolman.agents.learners.sequence_ppo.SequencePPO` (RecurrentPPO with shuffled whole-sequence minibatches,
:mod:`~tolman.agents.learners.sequence_buffer`) and Random Network Distillation (:mod:`~tolman.agents.learners.rnd`)."""
