description: 'candidate K (the default maze section since this session) towards the issue''s 10 seeds per schedule, CrossMaze goal 2 held out, 250k: preset-K.yaml ran dense 1, 2 and sparse 0, 1, preset-walltime-K.yaml dense 5; this holds
  the other 15, alternating schedules'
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
  - 0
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
  - 2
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
  - 3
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
  - 3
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
  - 4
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
  - 4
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
  - 6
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
  - 5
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
  - 7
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
  - 6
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
  - 8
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
  - 7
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
  - 9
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
  - 8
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
  - 9
  steps: 250k
  train:
    eval_every: 25k
