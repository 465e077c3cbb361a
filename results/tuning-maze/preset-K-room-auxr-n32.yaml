description: 'tuning-maze K-room-auxr-n32 (32-step rollouts) on RoomSeen (eval RoomUnseen), 150k, at the four seeds of the other room candidates: sparse 3, sparse 0, dense 0, dense 3'
wall_time: 'about 11-13 min per trial on one core alone (0.81x K-room-auxr per env step, idle); 19 min with 3-4 processes on 2 cores'
recipe: recipes/K-room-auxr-n32.yaml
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
  - dense
  seeds:
  - 0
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
  - 3
  steps: 150k
  train:
    eval_every: 15k
