# The FourObjects budget on the room section from 2026-12-18 (issue 25): Level 1, Only Dense, seed 0, 300k, as
# preset-budget.yaml ran it on the previous section (K-room-auxr: success 0.075-0.325, no trend). The new section
# (K-room-auxr-n64, 64-step rollouts) is the first whose two-object room policies use their goal by 150k, at every
# seed (results/tuning-maze, "Shorter rollouts"); this run asks whether that carries over to four objects.
description: "FourObjects Level 1, Only Dense, seed 0, 300k, on the default from 2026-12-18 (room section K-room-auxr-n64)"
wall_time: "about 20-26 min on one core"
probes: [goal-use]
recipe: default
cpus_per_trial: 1
grid:
  - envs: [Tolman/FourObjects-Level1-v0]
    schedules: [dense]
    seeds: [0]
    steps: 300k
    train: {eval_every: 25k}
