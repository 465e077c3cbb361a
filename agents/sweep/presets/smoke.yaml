# smoke: the README Quickstart's main job and CI's end-to-end check. Two envs x three schedules x two seeds at a tiny
# budget and a tiny frame: it checks that the whole pipeline (sweep -> RUN_DIRs -> leaderboard) runs, not that
# anything learns (2048 steps is two rollouts of the default recipe).
description: "2 envs x 3 schedules x 2 seeds, 2048 steps each, 24 px frames: the pipeline end to end in minutes"
wall_time: "about 2 minutes on 2 CPU cores: 2 min 5 s measured for the sweep with other jobs on the machine (load about 3), 2 trials at a time, plus about 5 s for the leaderboard"
recipe: default
cpus_per_trial: 1
train: {eval_episodes: 8}
grid:
  - envs: [Tolman/RoomSeen-v0]          # evaluated on RoomUnseen (its spec's held-out split)
    schedules: [sparse, dense, s2d-c1]
    seeds: 0-1
    steps: 2048
    env_kwargs: {obs_width: 24, obs_height: 24}
    train: {eval_every: 1024}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [sparse, dense, s2d-c1]
    seeds: 0-1
    steps: 2048
    # The cross maze's 20,000-step episodes would make even a smoke evaluation cost minutes; 250 steps is still
    # five times its shortest paths. Evaluated at the start and the end only.
    env_kwargs: {obs_width: 24, obs_height: 16, max_episode_steps: 250}
    train: {eval_every: 2048}
