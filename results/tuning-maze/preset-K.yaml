description: 'candidate K (I + prior_kl 0.03) on CrossMaze goal 2 held out, 250k, at seeds where I has run: dense 1 (I failed, starved from 124k), sparse 1, dense 2, sparse 0'
wall_time: about 17 min per trial on one core
recipe: recipes/K.yaml
cpus_per_trial: 1
grid:
- envs:
  - id: Tolman/CrossMaze-v0
    kwargs:
      held_out_goal: 2
  schedules:
  - dense
  seeds:
  - 1
  steps: 250k
  train:
    eval_every: 25k
- envs:
  - id: Tolman/CrossMaze-v0
    kwargs:
      held_out_goal: 2
  schedules:
  - sparse
  seeds:
  - 1
  steps: 250k
  train:
    eval_every: 25k
- envs:
  - id: Tolman/CrossMaze-v0
    kwargs:
      held_out_goal: 2
  schedules:
  - dense
  seeds:
  - 2
  steps: 250k
  train:
    eval_every: 25k
- envs:
  - id: Tolman/CrossMaze-v0
    kwargs:
      held_out_goal: 2
  schedules:
  - sparse
  seeds:
  - 0
  steps: 250k
  train:
    eval_every: 25k
