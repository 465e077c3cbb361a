description: "tuning-maze candidate H (gae_lambda 0.99, ent_coef 0, action_prior forward 0.7): the toddler Playroom, Only Dense, 250k"
wall_time: "about 20-30 min per trial on one core"
recipe: recipes/H.yaml
cpus_per_trial: 1
grid:
  - envs: [Tolman/Playroom-v0]
    schedules: [dense]
    seeds: [0, 1, 2]
    steps: 250k
    train: {eval_every: 25k}
