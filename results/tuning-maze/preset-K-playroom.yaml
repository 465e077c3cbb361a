description: 'tuning-maze candidate K (I + prior_kl 0.03): the toddler Playroom, Only Dense, 250k, seeds 0-4 (I met the length goal at 0 and 2, J at 1; 3 and 4 are new)'
wall_time: about 20-30 min per trial on one core
recipe: recipes/K.yaml
cpus_per_trial: 1
grid:
- envs:
  - Tolman/Playroom-v0
  schedules:
  - dense
  seeds:
  - 0
  steps: 250k
  train:
    eval_every: 25k
- envs:
  - Tolman/Playroom-v0
  schedules:
  - dense
  seeds:
  - 1
  steps: 250k
  train:
    eval_every: 25k
- envs:
  - Tolman/Playroom-v0
  schedules:
  - dense
  seeds:
  - 2
  steps: 250k
  train:
    eval_every: 25k
- envs:
  - Tolman/Playroom-v0
  schedules:
  - dense
  seeds:
  - 3
  steps: 250k
  train:
    eval_every: 25k
- envs:
  - Tolman/Playroom-v0
  schedules:
  - dense
  seeds:
  - 4
  steps: 250k
  train:
    eval_every: 25k
