# K-room-auxr-sw50k: the room section with 64-step rollouts until 50k and 32-step rollouts after
# (recipes/K-room-auxr-sw50k.yaml). A screen at the four seeds K-room-auxr-n32 ran beyond the first four
# (sparse 1 and 2, dense 1 and 2: n32 collapsed sparse 1 and nearly collapsed sparse 2), so each seed pairs with
# both n64 (runs-K-room-auxr-n64-more) and n32 (runs-K-room-auxr-n32-more). If it keeps both Only Sparse seeds
# alive and Only Dense gains, the ten-seed protocol follows; if not, it is rejected here.
description: "K-room-auxr-sw50k screen: RoomSeen (eval RoomUnseen), sparse 1-2 and dense 1-2, 150k"
wall_time: "about 11-13 min per trial on one core, two at a time (n32 and n64 presets measured)"
probes: [goal-use]
recipe: recipes/K-room-auxr-sw50k.yaml
cpus_per_trial: 1
grid:
  - envs: [Tolman/RoomSeen-v0]
    schedules: [sparse, dense]
    seeds: [1, 2]
    steps: 150k
    train: {eval_every: 15k}
