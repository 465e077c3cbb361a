"""Training, sweeps and results: sb3-contrib RecurrentPPO under the reward schedules, and what reads its runs.

One subpackage per concern, each importing only the ones listed before it:

* :mod:`tolman.agents.rundir` — the ground floor: RUN_DIR files (atomic CSV/JSON/figures), checkpoints, the
  writer lock, git state, and reading a run back. Everything else, ``tolman.probes`` included, builds on it.
* :mod:`tolman.agents.learners` — the learners: CompactCNN, SequencePPO and its sequence buffer, RND.
* :mod:`tolman.agents.train` — ``train()``: config, recipes (``default.yaml``, ``paper.yaml``), vec envs,
  schedule and evaluation callbacks, manifest, resume, the ``tolman train`` CLI.
* :mod:`tolman.agents.sweep` — grids of trials, presets, the local and Ray executors, ``tolman sweep``.
* :mod:`tolman.agents.leaderboard` — tables, rliable statistics, the report, the paper table, ``tolman curves``.
* :mod:`tolman.agents.bench` — ``tolman bench train|sweep|leaderboard``.
"""
