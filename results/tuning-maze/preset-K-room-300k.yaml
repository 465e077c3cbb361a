description: 'The control for K-room-aux-long: K-room (the default room section, no auxiliary task) on RoomSeen (eval RoomUnseen) at 300k, Only Sparse seed 3 and Only Dense seed 0, the same seeds and evaluations. K-room-aux-long''s Only Dense seed 0 uses its goal at 300k (goal_use 0.91); is that the auxiliary task or the budget?'
wall_time: 'about 17 min per trial on one core'
recipe: recipes/K-room.yaml
cpus_per_trial: 1
probes: [goal-use]
grid:
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - sparse
  seeds:
  - 3
  steps: 300k
  train:
    eval_every: 20k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - dense
  seeds:
  - 0
  steps: 300k
  train:
    eval_every: 20k
