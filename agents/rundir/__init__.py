"""RUN_DIR files, the ground floor every other wing (and :mod:`tolman.probes`) imports: atomic result writers
(:mod:`~tolman.agents.rundir.files`), checkpoints (:mod:`~tolman.agents.rundir.checkpoints`), the one-writer lock
(:mod:`~tolman.agents.rundir.lock`), the code version (:mod:`~tolman.agents.rundir.git_state`) and reading a run
back (:mod:`~tolman.agents.rundir.results`). Nothing here imports torch."""
