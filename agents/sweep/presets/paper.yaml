# paper: the paper's grid at its budgets (table "hyperparams"), for a cluster: CrossMaze with each of its three
# held-out goals and the Playroom at 10M frames (C1-C3 = 1M/2M/3M), the ViZDoom-like rooms at 1M (50k/100k/250k),
# every schedule, six seeds (the paper's tables report "at least six trials"), the `paper` recipe. And the appendix's
# ViZDoom-FourObjects Levels 1-3 at 5M with its three-stage S2D at C = 1M/2M/3M (the spec's budget, registry.py) and
# Only Dense, the rows its Level 1 and 2 results name (Level 2: C2 78 %, C1 57 %, C3 and Only Dense 0 %).
#
#   tolman sweep --preset paper --executor ray --address auto --out /shared/runs/paper
#
# n_envs is fixed (the paper recipe's default is the CPU count, which would make the run depend on the node).
description: "CrossMaze held-out 0/1/2 + Playroom at 10M, RoomSeen at 1M; 9 schedules x 6 seeds; FourObjects Levels 1-3 at 5M x 4 schedules x 6 seeds; paper recipe"
wall_time: "not measured: about 2.6e9 env steps; at bench train's 52 steps/s per 2 cores for the paper recipe, about 570 core-pair-days (roughly 4.5 days on 256 cores)"
recipe: paper
cpus_per_trial: 8
train: {n_envs: 8}
probes: [sharpness]                      # the paper's table pairs success with end-of-training SAM sharpness
grid:
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 0}}
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 1}}
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
      - Tolman/Playroom-v0
    schedules: all
    seeds: 0-5
    steps: 10M
  - envs: [Tolman/RoomSeen-v0]           # evaluated on RoomUnseen
    schedules: all
    seeds: 0-5
    steps: 1M
  - envs: [Tolman/FourObjects-Level1-v0, Tolman/FourObjects-Level2-v0, Tolman/FourObjects-Level3-v0]
    schedules: [dense, s2d-c1, s2d-c2, s2d-c3]
    seeds: 0-5
    steps: 5M
