description: 'tuning-maze K-room-auxr-n64 (K-room-auxr, 64-step rollouts) on RoomSeen (eval RoomUnseen), 150k, at the four seeds of the other room candidates: sparse 3, sparse 0, dense 0, dense 3'
wall_time: 'about 10-12 min per trial on one core, two at a time (0.86x K-room-auxr per env step, idle)'
recipe: recipes/K-room-auxr-n64.yaml
cpus_per_trial: 1
probes: [goal-use]
grid:
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - sparse
  seeds:
  - 3
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - sparse
  seeds:
  - 0
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - dense
  seeds:
  - 0
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - dense
  seeds:
  - 3
  steps: 150k
  train:
    eval_every: 15k
