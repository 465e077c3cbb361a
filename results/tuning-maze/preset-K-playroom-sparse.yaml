description: candidate K on the toddler Playroom, Only Sparse, 250k, seeds 0-4 (the issue asks for Only Dense and Only Sparse)
wall_time: about 20-25 min per trial on one core
recipe: recipes/K.yaml
cpus_per_trial: 1
grid:
- envs:
  - Tolman/Playroom-v0
  schedules:
  - sparse
  seeds:
  - 0
  steps: 250k
  train:
    eval_every: 25k
- envs:
  - Tolman/Playroom-v0
  schedules:
  - sparse
  seeds:
  - 1
  steps: 250k
  train:
    eval_every: 25k
- envs:
  - Tolman/Playroom-v0
  schedules:
  - sparse
  seeds:
  - 2
  steps: 250k
  train:
    eval_every: 25k
- envs:
  - Tolman/Playroom-v0
  schedules:
  - sparse
  seeds:
  - 3
  steps: 250k
  train:
    eval_every: 25k
- envs:
  - Tolman/Playroom-v0
  schedules:
  - sparse
  seeds:
  - 4
  steps: 250k
  train:
    eval_every: 25k
