# paper: the paper's grid at its budgets (table "hyperparams"), for a cluster: CrossMaze with each of its three
# held-out goals and the Playroom at 10M frames (C1-C3 = 1M/2M/3M), the ViZDoom-like rooms at 1M (50k/100k/250k),
# every schedule, six seeds (the paper's tables report "at least six trials"), the `paper` recipe.
#
#   tolman sweep --preset paper --executor ray --address auto --out /shared/runs/paper
#
# n_envs is fixed (the paper recipe's default is the CPU count, which would make the run depend on the node).
description: "CrossMaze held-out 0/1/2 + Playroom at 10M, RoomSeen at 1M; 9 schedules x 6 seeds; paper recipe"
wall_time: "not measured: about 2.2e9 env steps; at bench train's 52 steps/s per 2 cores for the paper recipe, about 480 core-pair-days (roughly 4 days on 256 cores)"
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
