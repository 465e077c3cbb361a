# Tolman's classic tests (issue 24) at a laptop budget: each task under Only Sparse, Only Dense and S2D-C1, 3 seeds;
# the latent maze also under Blodgett's groups (no reward until T = 50k, then sparse; never rewarded). The latent
# maze's Only Dense (the last grid entry) was added after the first 30 trials, which it does not change.
# 150k steps: the cross maze's dense runs learn its trained goals by 75-100k at 0.25 m steps (results/tuning-maze),
# and these mazes take 0.5 m steps (docs/classic.md, "Episode limits"). The choice probe runs on each final
# checkpoint of the detour and shortcut trials (probes/choice.csv -> map_choice_rate in the leaderboard). The
# periodic evaluations are capped at the tight limit, 500 steps (7-19x these mazes' shortest paths of 26-71 steps,
# docs/classic.md): an evaluation costs at most 6,000 steps instead of 60,000, and success_tight is the same.
description: "Detour, Shortcut x {sparse, dense, s2d-c1}; LatentMaze x {sparse, none>sparse@50k, none, s2d-c1, dense}; seeds 0-2, 150k"
wall_time: "4-7 min per trial on one core, two at a time (30 trials measured); 33 trials, about 1.7 h on 2 cores"
recipe: default
cpus_per_trial: 1
grid:
  - envs: [Tolman/Detour-v0, Tolman/Shortcut-v0]
    schedules: [sparse, dense, s2d-c1]
    seeds: 0-2
    steps: 150k
    train: {eval_every: 25000, eval_episode_limit: 500}
    probes: [choice]
  - envs: [Tolman/LatentMaze-v0]
    schedules: [sparse, "none>sparse@50k", none, s2d-c1]
    seeds: 0-2
    steps: 150k
    train: {eval_every: 25000, eval_episode_limit: 500}
  - envs: [Tolman/LatentMaze-v0]
    schedules: [dense]
    seeds: 0-2
    steps: 150k
    train: {eval_every: 25000, eval_episode_limit: 500}
