description: "tuning-maze candidate H (F with ent_coef 0): CrossMaze goal 2 held out, Only Dense, 250k"
wall_time: "about 20 min per trial on one core"
recipe: recipes/H.yaml
cpus_per_trial: 1
grid:
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [dense]
    seeds: [3, 4, 5]
    steps: 250k
    train: {eval_every: 25k}
