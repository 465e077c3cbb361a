"""``tolman sweep``: the grid of trials and its presets (:mod:`~tolman.agents.sweep.grid`, ``presets/*.yaml``), the
scheduling loop (:mod:`~tolman.agents.sweep.runner`), trial and CPU claims (:mod:`~tolman.agents.sweep.claims`),
the local and Ray executors (:mod:`~tolman.agents.sweep.executors`) with their per-trial process
(:mod:`~tolman.agents.sweep.worker`), per-trial probes and the export of finished trials."""
