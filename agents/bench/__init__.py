"""``tolman bench train`` (:mod:`~tolman.agents.bench.train`) and ``tolman bench sweep|leaderboard``
(:mod:`~tolman.agents.bench.sweep`), registered with :mod:`tolman.bench`."""
