# FourObjects Level 1 against the paper's ordering (issue 25): its Level-1 result is S2D at C1 and C2 reaching
# 100 % while Only Dense stays below 90.7 %. Here at the measured 300k budget (preset-n64.yaml: Only Dense seed 0
# leaves the goal-blind plateau after 200k, 0.70 at 300k, goal_use 1.00), on the 64-step room section, with the
# three-stage S2D points scaled to 300k: S2D-C1 pays the goal object's bonus from 60k and the wrong objects'
# (stage 3) from 120k, S2D-C2 from 120k and 180k. Only Dense at seeds 1 and 2 joins preset-n64.yaml's seed 0 (same
# trial, same recipe). The laptop preset's fourobjects section is this grid plus S2D-C3.
description: "FourObjects Level 1: Only Dense seeds 1-2, S2D-C1 and S2D-C2 seeds 0-2, 300k, the default recipe (room section K-room-auxr-n64)"
wall_time: "about 25 min per trial on one core, two at a time (preset-n64.yaml: 24m55s); 8 trials, about 100 min on 2 cores"
probes: [goal-use]
recipe: default
cpus_per_trial: 1
grid:
  - envs: [Tolman/FourObjects-Level1-v0]
    schedules: [dense]
    seeds: [1, 2]
    steps: 300k
    train: {eval_every: 25k}
  - envs: [Tolman/FourObjects-Level1-v0]
    schedules: [s2d-c1, s2d-c2]
    seeds: 0-2
    steps: 300k
    train: {eval_every: 25k}
