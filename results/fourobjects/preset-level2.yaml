# FourObjects Level 2 against the paper's ordering (issue 25): at 5M the paper has S2D-C2 78 %, S2D-C1 57 %, S2D-C3
# and Only Dense 0 %. Budget from preset-level23.yaml: S2D-C2 seed 0 leaves the goal-blind plateau at 200k and ends
# at 0.625 at 600k, so this grid runs 600k, with the three-stage points scaled to it (C1: goal bonus from 120k,
# wrong objects from 240k; C2: 240k and 360k; C3: 360k and 480k). S2D-C2 seed 0 is runs-level23's trial (same
# env, schedule, seed, budget, evaluations and frozen install), so it is not repeated here. Seed-major order: a
# partial run holds every schedule at the first seeds. Frozen install of ae9e509 (room section K-room-auxr-n64,
# the one Levels 1-3 ran).
description: "FourObjects Level 2: Only Dense, S2D-C1, S2D-C3 at seeds 0-2 and S2D-C2 at seeds 1-2, 600k, the default recipe (room section K-room-auxr-n64)"
wall_time: "about 40 min per trial on one core, two at a time (preset-level23.yaml: 600k at 234-251 steps/s); 11 trials, about 4 h on 2 cores"
probes: [goal-use]
recipe: default
cpus_per_trial: 1
grid:
  - envs: [Tolman/FourObjects-Level2-v0]
    schedules: [dense, s2d-c1, s2d-c3]
    seeds: 0-2
    steps: 600k
    train: {eval_every: 50k}
  - envs: [Tolman/FourObjects-Level2-v0]
    schedules: [s2d-c2]
    seeds: [1, 2]
    steps: 600k
    train: {eval_every: 50k}
