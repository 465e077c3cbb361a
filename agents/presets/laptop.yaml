# laptop: the paper's schedule grid at budgets a 2-core machine runs in about 10 hours, in chunks: running the same
# `tolman sweep --preset laptop --out DIR` again continues it (complete trials are skipped).
#
# PROVISIONAL BUDGETS. The steps below are placeholders until the learner-efficiency issue measures the smallest
# budgets at which Only Dense and S2D reach clearly non-trivial held-out success (RoomSeen: 0.34 training success at
# 150k with the default recipe, README "Learning per step"; the cross maze: not measured yet). Results of a sweep
# with these budgets are not comparable with a sweep at the final ones (the leaderboard refuses to pool them).
description: "RoomSeen (eval RoomUnseen) x 9 schedules x 5 seeds; CrossMaze goal 2 held out x 6 schedules x 3 seeds"
wall_time: "not measured yet (provisional budgets; goal: at most about 10 hours on 2 CPU cores)"
recipe: default
cpus_per_trial: 1
grid:
  - envs: [Tolman/RoomSeen-v0]
    schedules: [sparse, dense, s2d-c1, s2d-c2, s2d-c3, d2s-c1, d2s-c2, d2s-c3, rnd]
    seeds: 0-4
    steps: 150k                          # provisional
    train: {eval_every: 15k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [sparse, dense, s2d-c1, s2d-c2, s2d-c3, d2s-c2]
    seeds: 0-2
    steps: 100k                          # provisional
    train: {eval_every: 20k}             # an evaluation of 20,000-step episodes costs up to 60k steps
