# The FourObjects rooms' budget (issue 25): how far Only Dense gets on Level 1 (fixed object places) and Level 2
# (random places) in 300k steps, with the default recipe's room section, evaluated every 25k on 40 episodes.
# A first 60k run of Level 1 (Only Dense, seed 0, tolman train --steps 60k --eval-every 10k, beside two training
# runs) rose from success 0.075 untrained to 0.225 at 50k: still climbing, so the laptop section's budget is read
# off these longer curves.
# Runs on the default recipe from b2c9032 on (its room section carries the replayed outcome task, K-room-auxr), the
# recipe the laptop section will train.
description: "FourObjects Level 1 and 2, Only Dense, seed 0, 300k: the curve the laptop section's budget is chosen from"
wall_time: "not measured yet; the 60k probe ran at about 105 steps/s beside two training runs (3 processes on 2 cores)"
recipe: default
cpus_per_trial: 1
grid:
  - envs: [Tolman/FourObjects-Level1-v0, Tolman/FourObjects-Level2-v0]
    schedules: [dense]
    seeds: [0]
    steps: 300k
    train: {eval_every: 25k}
