description: 'K-room-auxr (K-room-aux with the outcome task replayed) on RoomSeen (eval RoomUnseen) at 300k, Only Sparse seed 3 and Only Dense seed 0: at 150k its critic tells a coming target touch from a coming wrong one from 120k on (value_gap 8.1-10.1 at sparse 0; K-room-aux only at 150k) but its policy does not use the goal yet (goal_use 0.03-0.09). Does the policy follow the critic given more steps? `tolman probe goal-use RUN_DIR` over every checkpoint gives the curve'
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
