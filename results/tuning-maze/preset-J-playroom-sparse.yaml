description: "tuning-maze candidate J (H + action_floor 0.1: a uniform share of 0.1 mixed into the policy): the toddler Playroom, Only Sparse, 250k"
wall_time: "about 20-30 min per trial on one core"
recipe: recipes/J.yaml
cpus_per_trial: 1
grid:
  - envs: [Tolman/Playroom-v0]
    schedules: [sparse]
    seeds: [0, 1, 2]
    steps: 250k
    train: {eval_every: 25k}
