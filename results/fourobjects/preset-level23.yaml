# FourObjects Levels 2 and 3 (issue 25): a first budget run of each, under the schedule the paper finds best on
# Level 2 (S2D-C2: 78 %, against C1 57 %, C3 and Only Dense 0 %, at 5M). Level 2 places the four objects at random;
# Level 3 adds the inner walls and a 37-step limit. Level 1 learned by 300k on this recipe (level1/: Only Dense
# 0.667 IQM over three seeds, leaving the goal-blind plateau after 200k), so the harder levels get twice that. The
# paper's three-stage points scaled to 600k: S2D-C2 pays the goal object's bonus from 240k and the wrong objects'
# (stage 3) from 360k. One seed each: a budget for the three-seed comparison, not a result about schedules.
# Runs on the default recipe from ae9e509 (room section K-room-auxr-n64, the one level1/ ran).
description: "FourObjects Level 2 and Level 3, S2D-C2, seed 0, 600k: the curves the Level-2/3 comparison's budget is read from"
wall_time: "about 50 min per trial on one core, two at a time (Level 1: 17-26 min per 300k)"
probes: [goal-use]
recipe: default
cpus_per_trial: 1
grid:
  - envs: [Tolman/FourObjects-Level2-v0, Tolman/FourObjects-Level3-v0]
    schedules: [s2d-c2]
    seeds: [0]
    steps: 600k
    train: {eval_every: 50k}
