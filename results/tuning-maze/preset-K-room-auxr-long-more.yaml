description: 'K-room-auxr at 300k on RoomSeen (eval RoomUnseen), two more seeds: Only Sparse 0 and Only Dense 3, the other two of the 150k candidates; preset-K-room-auxr-long.yaml ran Only Sparse 3 and Only Dense 0'
wall_time: 'about 18 min per trial on one core (the 150k trials: 9 min)'
recipe: recipes/K-room-auxr.yaml
cpus_per_trial: 1
probes: [goal-use]
grid:
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - sparse
  seeds:
  - 0
  steps: 300k
  train:
    eval_every: 20k
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - dense
  seeds:
  - 3
  steps: 300k
  train:
    eval_every: 20k
