# laptop: the paper's schedule grid at budgets a 2-core machine runs in under 10 hours, in chunks: running the same
# `tolman sweep --preset laptop --out DIR` again continues it (complete trials are skipped).
#
# The committed results/laptop ran the default before issue 23 (maze: gae_lambda 0.95, entropy 0.005, no action prior;
# rooms: no action prior, no prior_kl): results/tuning-maze/recipes/default-before.yaml. Budgets, measured with the re-tuned default recipe (README, "Re-tuning the default"), one trial per core:
# * RoomSeen 150k: held-out (RoomUnseen) success 0.2-0.47 at 150k over the tuning runs (random 0.06), about
#   7.5 min per trial. 100k was still near random for some seeds.
# * CrossMaze, goal 2 held out, 250k: Only Dense and Only Sparse (seed 0) both reach every training goal within
#   5,000 steps (the evaluation's cap) and most within 500 by 200-250k (training episode length 450-470), 16 and
#   21 min per trial including the evaluations. At 100k neither had.
# Whole preset, estimated from those per-trial times on 2 cores: 45 x 7.5 + 30 x 19 core-minutes / 2 = about 7.6 h;
# measured in the laptop sweep itself (74 trials): 8.7 and 19.2 min per trial on average, so about 8.1 h. A cross-maze
# run that fails takes longest (up to 28 min): each of its 12 evaluation episodes runs to the evaluation's 5,000-step
# cap (an episode cut there counts as a failure at the 20,000-step limit). The FourObjects section (12 x 25 min / 2)
# adds about 2.5 h; it came after the committed laptop grid and has not run as part of it yet.
description: "RoomSeen (eval RoomUnseen) x 9 schedules x 5 seeds at 150k; CrossMaze goal 2 held out x 6 schedules x 5 seeds at 250k; FourObjects Level 1 x 4 schedules x 3 seeds at 300k"
wall_time: "about 12 hours on 2 CPU cores, from measured per-trial wall times (13 min per room trial on the eight-epoch room section, results/tuning-maze; 19.2 min per cross-maze trial on average; 25 min per FourObjects trial measured on the four-epoch section, more on eight; one per core)"
recipe: default
cpus_per_trial: 1
probes: [sharpness]                      # SAM sharpness of the final checkpoint, about 20 s per trial
grid:
  - envs: [Tolman/RoomSeen-v0]
    schedules: [sparse, dense, s2d-c1, s2d-c2, s2d-c3, d2s-c1, d2s-c2, d2s-c3, rnd]
    seeds: 0-4
    steps: 150k
    train: {eval_every: 15k}
  - envs:
      - {id: Tolman/CrossMaze-v0, kwargs: {held_out_goal: 2}}
    schedules: [sparse, dense, s2d-c1, s2d-c2, s2d-c3, d2s-c2]
    seeds: 0-4
    steps: 250k
    train: {eval_every: 25k}             # an evaluation of 20,000-step episodes costs up to 60k steps
  # FourObjects Level 1 (issue 25): the paper's Level-1 schedules (its C1/C2/C3 rows and Only Dense, C5), three-stage
  # S2D with the points scaled to 300k (stage 2 from 60k/120k/180k, stage 3 one unit later). 300k is the measured
  # budget: on the 64-step room section Only Dense leaves the goal-blind plateau (success ~ a quarter of touches)
  # at 175-200k and reaches 0.625-0.70 at 300k at seeds 0-2, goal_use 0.91-1.00 (results/fourobjects, "Level 1
  # against the paper's ordering"); 17-26 min per trial on one core. Level 2 has no measured budget yet.
  - envs: [Tolman/FourObjects-Level1-v0]
    schedules: [dense, s2d-c1, s2d-c2, s2d-c3]
    seeds: 0-2
    steps: 300k
    train: {eval_every: 25k}
