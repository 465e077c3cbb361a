description: "tuning-maze candidate I (H + ent_coef 0.01 paid only below entropy_floor 0.5 nats): the toddler Playroom, Only Dense, 250k; seeds 1 and 2 first (seed 0 collapsed by 100k and was stopped at 119k), then seed 0 resumed"
wall_time: "about 20-30 min per trial on one core"
recipe: recipes/I.yaml
cpus_per_trial: 1
grid:
  - envs: [Tolman/Playroom-v0]
    schedules: [dense]
    seeds: [1]
    steps: 250k
    train: {eval_every: 25k}
  - envs: [Tolman/Playroom-v0]
    schedules: [dense]
    seeds: [2]
    steps: 250k
    train: {eval_every: 25k}
  - envs: [Tolman/Playroom-v0]
    schedules: [dense]
    seeds: [0]
    steps: 250k
    train: {eval_every: 25k}
