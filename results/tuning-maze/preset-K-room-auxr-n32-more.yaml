description: K-room-auxr-n32 (32-step rollouts) towards the issue's 10 seeds of Only Sparse and Only Dense on RoomSeen (eval RoomUnseen), 150k; preset-K-room-auxr-n32.yaml runs sparse 0, 3 and
  dense 0, 3
wall_time: about 11-13 min per trial on one core alone, two at a time (n32 four-seed preset measured)
probes: [goal-use]
recipe: recipes/K-room-auxr-n32.yaml
cpus_per_trial: 1
grid:
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - sparse
  seeds:
  - 1
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - dense
  seeds:
  - 1
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - sparse
  seeds:
  - 2
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - dense
  seeds:
  - 2
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - sparse
  seeds:
  - 4
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - dense
  seeds:
  - 4
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - sparse
  seeds:
  - 5
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - dense
  seeds:
  - 5
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - sparse
  seeds:
  - 6
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - dense
  seeds:
  - 6
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - sparse
  seeds:
  - 7
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - dense
  seeds:
  - 7
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - sparse
  seeds:
  - 8
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - dense
  seeds:
  - 8
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - sparse
  seeds:
  - 9
  steps: 150k
  train:
    eval_every: 15k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - dense
  seeds:
  - 9
  steps: 150k
  train:
    eval_every: 15k
