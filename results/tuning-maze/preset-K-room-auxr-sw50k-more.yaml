# K-room-auxr-sw50k towards the issue's 10 seeds of Only Sparse and Only Dense (RoomSeen, evaluated on RoomUnseen,
# 150k): the seeds the screen (preset-K-room-auxr-sw50k.yaml: sparse and dense 1-2) did not run, one seed's pair
# at a time, so a partial sweep still pairs every schedule by seed.
description: "K-room-auxr-sw50k, the ten-seed protocol: sparse and dense at seeds 0 and 3-9, 150k"
wall_time: "about 10-11 min per trial on one core, two at a time (the screen: 9m50s-10m24s); 16 trials, about 85 min on 2 cores"
probes: [goal-use]
recipe: recipes/K-room-auxr-sw50k.yaml
cpus_per_trial: 1
grid:
  - envs: [Tolman/RoomSeen-v0]
    schedules: [sparse]
    seeds: [0]
    steps: 150k
    train: {eval_every: 15k}
  - envs: [Tolman/RoomSeen-v0]
    schedules: [dense]
    seeds: [0]
    steps: 150k
    train: {eval_every: 15k}
  - envs: [Tolman/RoomSeen-v0]
    schedules: [sparse]
    seeds: [3]
    steps: 150k
    train: {eval_every: 15k}
  - envs: [Tolman/RoomSeen-v0]
    schedules: [dense]
    seeds: [3]
    steps: 150k
    train: {eval_every: 15k}
  - envs: [Tolman/RoomSeen-v0]
    schedules: [sparse]
    seeds: [4]
    steps: 150k
    train: {eval_every: 15k}
  - envs: [Tolman/RoomSeen-v0]
    schedules: [dense]
    seeds: [4]
    steps: 150k
    train: {eval_every: 15k}
  - envs: [Tolman/RoomSeen-v0]
    schedules: [sparse]
    seeds: [5]
    steps: 150k
    train: {eval_every: 15k}
  - envs: [Tolman/RoomSeen-v0]
    schedules: [dense]
    seeds: [5]
    steps: 150k
    train: {eval_every: 15k}
  - envs: [Tolman/RoomSeen-v0]
    schedules: [sparse]
    seeds: [6]
    steps: 150k
    train: {eval_every: 15k}
  - envs: [Tolman/RoomSeen-v0]
    schedules: [dense]
    seeds: [6]
    steps: 150k
    train: {eval_every: 15k}
  - envs: [Tolman/RoomSeen-v0]
    schedules: [sparse]
    seeds: [7]
    steps: 150k
    train: {eval_every: 15k}
  - envs: [Tolman/RoomSeen-v0]
    schedules: [dense]
    seeds: [7]
    steps: 150k
    train: {eval_every: 15k}
  - envs: [Tolman/RoomSeen-v0]
    schedules: [sparse]
    seeds: [8]
    steps: 150k
    train: {eval_every: 15k}
  - envs: [Tolman/RoomSeen-v0]
    schedules: [dense]
    seeds: [8]
    steps: 150k
    train: {eval_every: 15k}
  - envs: [Tolman/RoomSeen-v0]
    schedules: [sparse]
    seeds: [9]
    steps: 150k
    train: {eval_every: 15k}
  - envs: [Tolman/RoomSeen-v0]
    schedules: [dense]
    seeds: [9]
    steps: 150k
    train: {eval_every: 15k}
