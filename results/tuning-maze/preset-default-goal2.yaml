description: "issue 23's goal: the default recipe (candidate H), CrossMaze goal 2 held out, Only Dense and Only Sparse, 10 seeds each, 250k"
wall_time: "about 20 min per trial on one core; 20 trials"
recipe: default
cpus_per_trial: 1
grid:
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [dense, sparse]
    seeds: 0-9
    steps: 250k
    train: {eval_every: 25k}
