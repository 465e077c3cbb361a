"""``tolman leaderboard`` and ``tolman curves``: per-run rows and per-cell aggregates
(:mod:`~tolman.agents.leaderboard.tables`),
IQM / probability-of-improvement CIs (:mod:`~tolman.agents.leaderboard.stats`),
the Markdown report and its plots (:mod:`~tolman.agents.leaderboard.report`), the paper's table beside ours
(:mod:`~tolman.agents.leaderboard.paper_table`) and success curves (:mod:`~tolman.agents.leaderboard.curves`)."""
