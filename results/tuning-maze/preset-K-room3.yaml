description: 'tuning-maze K-room3 (K-room2 + gae_lambda 0.99: every maze K exploration setting) on RoomSeen (eval RoomUnseen), 150k, at K-room''s seeds: sparse 3, sparse 0, dense 0, dense 3'
wall_time: 'about 9 min per trial on one core (laptop room trials: 8.7)'
recipe: recipes/K-room3.yaml
cpus_per_trial: 1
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
