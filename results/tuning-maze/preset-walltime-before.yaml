description: 'the laptop grid''s default (before issue 23), CrossMaze goal 2 held out, Only Dense seed 5, 250k: the wall-time baseline, run at the same time as preset-walltime-K.yaml (one trial per core,
  nothing else running)'
wall_time: about 17-25 min on one core
recipe: recipes/default-before.yaml
cpus_per_trial: 1
grid:
- envs:
  - id: Tolman/CrossMaze-v0
    kwargs:
      held_out_goal: 2
  schedules:
  - dense
  seeds:
  - 5
  steps: 250k
  train:
    eval_every: 25k
