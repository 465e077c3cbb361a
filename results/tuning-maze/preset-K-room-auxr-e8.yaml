# K-room-auxr-e8 at the issue's ten-seed protocol (RoomSeen, evaluated on RoomUnseen, 150k): n_epochs 8 in the room
# section (recipes/K-room-auxr-e8.yaml). Straight to ten seeds: the four-seed screen of sw50k (+0.05 to +0.15 at
# every seed) was single-run noise at ten. Only Dense, the schedule below the goal, runs first
# (`--schedules dense`); Only Sparse's ten follow only if Only Dense reaches 0.55.
description: "K-room-auxr-e8, the ten-seed protocol: Only Dense and Only Sparse at seeds 0-9, 150k"
wall_time: "about 10-12 min per trial on one core (n64: 8-10 min; eight epochs double the update's share); 20 trials"
probes: [goal-use]
recipe: recipes/K-room-auxr-e8.yaml
cpus_per_trial: 1
grid:
  - envs: [Tolman/RoomSeen-v0]
    schedules: [dense, sparse]
    seeds: 0-9
    steps: 150k
    train: {eval_every: 15k}
