description: 'candidate K (the default maze section since this session) on the issue''s other two goals: Only Dense, goal 0 and goal 1 held out, seeds 0-2, 250k (the goal: all six learn)'
wall_time: about 17 min per trial on one core
recipe: recipes/K.yaml
cpus_per_trial: 1
grid:
- envs:
  - id: Tolman/CrossMaze-v0
    kwargs:
      held_out_goal: 0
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
      held_out_goal: 1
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
      held_out_goal: 0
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
      held_out_goal: 1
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
      held_out_goal: 0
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
      held_out_goal: 1
  schedules:
  - dense
  seeds:
  - 2
  steps: 250k
  train:
    eval_every: 25k
