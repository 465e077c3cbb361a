description: 'K-room (the default''s room section) on RoomSeen (eval RoomUnseen) at 400k, Only Sparse and Only Dense, seed 3 and 0: when, if ever, does a room policy start to use its goal? At 150k none does (results/tuning-maze/README.md, "Why the rooms stop near 0.5"); after the run, `tolman probe goal-use RUN_DIR` over every checkpoint gives the curve'
wall_time: 'about 25 min per trial on one core (the 150k trials: 8-10 min)'
recipe: recipes/K-room.yaml
cpus_per_trial: 1
probes: [goal-use]
grid:
- envs:
  - Tolman/RoomSeen-v0
  schedules:
  - sparse
  - dense
  seeds:
  - 3
  - 0
  steps: 400k
  train:
    eval_every: 20k
