description: 'K-room-aux (K-room + the auxiliary outcome task) on RoomSeen (eval RoomUnseen) at 300k, Only Sparse seed 3 and Only Dense seed 0: at 150k its critic tells a coming target touch from a coming wrong one (value_gap 7-9; every earlier candidate about 0) but its policy does not use the goal yet (goal_use 0.04-0.05). Does the policy follow the critic given more steps? `tolman probe goal-use RUN_DIR` over every checkpoint gives the curve'
wall_time: 'about 18 min per trial on one core (the 150k trials: 9 min)'
recipe: recipes/K-room-aux.yaml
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
