# The FourObjects budget, continued (issue 25): Level 1 Only Dense at 1M steps, since 300k did not learn it
# (runs-budget: success 0.075-0.325, no trend). Same recipe (the default from b2c9032 on, room section K-room-auxr),
# evaluated every 50k on 40 episodes, with the goal-use probe on the final checkpoint.
description: "FourObjects Level 1, Only Dense, seed 0, 1M: is Level 1 learned at all within a laptop-sized budget?"
wall_time: "about 1.5 h on one core (300k took 26 min beside one other trial)"
probes: [goal-use]
recipe: default
cpus_per_trial: 1
grid:
  - envs: [Tolman/FourObjects-Level1-v0]
    schedules: [dense]
    seeds: [0]
    steps: 1M
    train: {eval_every: 50k}
