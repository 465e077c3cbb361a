description: "issue 23's goal: the default recipe (candidate H), CrossMaze goals 0 and 1 held out, Only Dense, 3 seeds each, 250k"
wall_time: "about 20 min per trial on one core"
recipe: default
cpus_per_trial: 1
grid:
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 0}}
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 1}}
    schedules: [dense]
    seeds: [0, 1, 2]
    steps: 250k
    train: {eval_every: 25k}
