# K-room-auxr-aug at the issue's ten-seed protocol (RoomSeen, evaluated on RoomUnseen, 150k): colour jitter,
# augment {channel_gain: 0.4, brightness: 0.1}, in the room section (recipes/K-room-auxr-aug.yaml). Straight to
# ten seeds: the four-seed screen of sw50k (+0.05 to +0.15 at every seed) was single-run noise at ten. Only Dense,
# the schedule below the goal, runs first (`--schedules dense`); Only Sparse's ten follow only if Only Dense
# reaches 0.55.
description: "K-room-auxr-aug, the ten-seed protocol: Only Dense and Only Sparse at seeds 0-9, 150k"
wall_time: "about 9-10 min per trial on one core (n64: 8-10 min; the jitter is a few array operations per step); 20 trials"
probes: [goal-use]
recipe: recipes/K-room-auxr-aug.yaml
cpus_per_trial: 1
grid:
  - envs: [Tolman/RoomSeen-v0]
    schedules: [dense, sparse]
    seeds: 0-9
    steps: 150k
    train: {eval_every: 15k}
